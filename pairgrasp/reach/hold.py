"""Beyond the paper: whether a reachable grasp will hold (the ``robust`` strategy).

The paper scores a pair by its two outline points. Here the whole pads are looked at, in 3D:

1. ``pad_contact``: the object's points inside the region the fingers close over (|y| within
   half the pad's width, z along the fingers' inner faces from their tips to the palm, gripper
   frame) tell where each finger first touches, the true closing width, and the
   surface normals over each contact patch. A grasp fails when nothing lies between the pads,
   when the true width is narrower than the minimum or wider than the pair limit, or when a
   patch's normals (where the camera saw that side) lean farther from the closing line than the
   contact-angle limit: the pad would press on a slope or an edge and squeeze the object out.
   This is GPD's closing-region test (ten Pas et al. 2017) with normals.
2. ``robustness``: the share of the grasp's 12 perturbed neighbours (+-3 mm along each gripper
   axis, +-5 degrees about the approach and the closing axes, the opening +-3 mm) that still
   pass the collision check and the pad test: Dex-Net 2.0's robust quality (Mahler et al. 2017)
   with a deterministic set of perturbations.
3. ``gravity_factor``: how far the object's estimated centre of mass lies from the closing
   line: horizontally (gravity turns the object about the line on the lift) and vertically (the
   turn of a shake about the closing axis). 1 / (1 + arm / ARM_SCALE).

``robust score = C x robustness x gravity_factor``, C the paper's combined score.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .._common import median, plane_columns, plane_up
from .collision import free_poses

PATCH_DEPTH = 0.003       # m: points this close to a pad's first touch belong to its patch
SEEN_SIDE = math.cos(math.radians(70))   # a patch normal facing its pad at least this much
MIN_SEEN = 3              # patch points with such normals before their direction is trusted
ARM_SCALE = 0.05          # m: the moment arm that halves the gravity factor
SHIFT = 0.003             # m: the perturbations' translations and opening change
TURN = math.radians(5.0)  # rad: the perturbations' rotations


@dataclass(frozen=True)
class PadContact:
    """What the pads of one pose touch. ok : the grasp passes; reason : why not ('' when ok);
    width : the true closing width (m, nan when nothing is between the pads); patch : points in
    each pad's patch (-x pad, +x pad); angle : each patch's mean normal to the closing line
    (rad, nan where that side was not seen)."""

    ok: bool
    reason: str
    width: float
    patch: tuple
    angle: tuple


def _between_pads(points: np.ndarray, T: np.ndarray, gripper, opening: float | None,
                  shorter: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(inside (N,) bool, q (M, 3)): which ``points`` lie in the region the pads of pose T close
    over (the fingers ``shorter`` m shorter at the tip than described), and those points in the
    gripper frame (x along the closing axis, z along the approach)."""
    o = gripper.max_opening if opening is None else opening
    q = (points - T[:3, 3]) @ T[:3, :3]
    inside = ((np.abs(q[:, 0]) <= o / 2) & (np.abs(q[:, 1]) <= gripper.finger_thickness / 2)
              & (q[:, 2] <= gripper.tip_depth - shorter)
              & (q[:, 2] >= gripper.tip_depth - gripper.finger_length))
    return inside, q[inside]


def _patches(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each pad's patch (-x pad, +x pad) as masks over x: the points within PATCH_DEPTH of where
    that pad first touches."""
    lo, hi = float(x.min()), float(x.max())
    return x <= lo + PATCH_DEPTH, x >= hi - PATCH_DEPTH


def pad_touch(points: np.ndarray, T: np.ndarray, gripper, *, spacing: float,
              shorter: float = 0.0) -> tuple[float, float]:
    """Where the pads of pose T first touch the object's ``points``, with the fingers ``shorter``
    m shorter at the tip than described: (area, inset).

    area : the smaller of the two pads' contact patches (m^2), estimated as its seen points
        times ``spacing`` squared (the cloud's point spacing): how much seen surface each pad will
        press on; 0 when nothing lies between the pads.
    inset : the smaller, over the two pads, of how far the middle of its patch (the median of
        its points along the approach) lies inside the fingertips (m); -inf when nothing lies
        between the pads. An object that widens towards the table is first touched at the pads'
        lower edge: on fingers shorter than described, that edge meets the slope above and the
        squeeze pushes the object out (config.CollisionParams.min_touch_inset)."""
    inside, q = _between_pads(points, T, gripper, None, shorter)
    if not inside.any():
        return 0.0, -math.inf
    tip = gripper.tip_depth - shorter
    patches = _patches(q[:, 0])
    area = min(m.sum() for m in patches) * spacing * spacing
    return float(area), float(min(tip - median(q[m, 2]) for m in patches))


def pad_contact(points: np.ndarray, normals: np.ndarray, T: np.ndarray, gripper, *,
                max_angle: float, min_width: float, max_width: float,
                opening: float | None = None) -> PadContact:
    """The pads' contact for the gripper pose T (4, 4) on the object's ``points`` (N, 3) with
    outward unit ``normals`` (N, 3), scene frame; see the module's step 1."""
    inside, q = _between_pads(points, T, gripper, opening)
    x = q[:, 0]
    if not inside.any():
        return PadContact(False, "nothing between the pads", math.nan, (0, 0), (math.nan, math.nan))
    n = normals[inside] @ T[:3, :3]
    width = float(x.max() - x.min())
    patches, angles = [], []
    for side, patch in zip((-1.0, 1.0), _patches(x)):
        facing = side * n[patch, 0]                 # how much each normal faces this pad
        seen = facing >= SEEN_SIDE
        patches.append(int(patch.sum()))
        if seen.sum() >= MIN_SEEN:
            mean = n[patch][seen].mean(axis=0)
            angles.append(float(np.arccos(np.clip(side * mean[0] / np.linalg.norm(mean), -1, 1))))
        else:
            angles.append(math.nan)
    reason = ""
    if width < min_width:
        reason = "narrower than the minimum width"
    elif width > max_width:
        reason = "wider than the pair limit"
    elif any(a > max_angle for a in angles if not math.isnan(a)):
        reason = "a pad on a slope or an edge"
    return PadContact(not reason, reason, width, tuple(patches), tuple(angles))


def neighbours(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 12 perturbed neighbours of pose T: (12, 4, 4) poses and (12,) opening changes (m):
    +-SHIFT along x, y, z of T's frame, +-TURN about its approach (z) and closing (x) axes, and
    T itself with the opening +-SHIFT."""
    R, c = T[:3, :3], T[:3, 3]
    poses, opens = [], []
    for axis in range(3):
        for s in (1.0, -1.0):
            P = T.copy()
            P[:3, 3] = c + s * SHIFT * R[:, axis]
            poses.append(P)
            opens.append(0.0)
    for axis in (2, 0):
        for s in (1.0, -1.0):
            P = T.copy()
            P[:3, :3] = Rotation.from_rotvec(s * TURN * R[:, axis]).as_matrix() @ R
            poses.append(P)
            opens.append(0.0)
    for s in (1.0, -1.0):
        poses.append(T.copy())
        opens.append(s * SHIFT)
    return np.stack(poses), np.array(opens)


def robustness(T: np.ndarray, contacts: np.ndarray, contact_normals: np.ndarray, points, normals,
               gripper, pad_kw: dict, search=None) -> float:
    """The share of T's neighbours (``neighbours``) that pass ``pad_contact`` (``pad_kw``) on
    ``points``/``normals`` and, given ``search`` (collision.PoseSearch), its collision check."""
    poses, opens = neighbours(T)
    ok = np.zeros(len(poses), dtype=bool)
    local = None if search is None else search.local(T[:3, 3], SHIFT * 2)
    for d in np.unique(opens):
        sel = np.flatnonzero(opens == d)
        g = gripper if d == 0 else dataclasses.replace(gripper, max_opening=gripper.max_opening + d)
        free = np.ones(len(sel), dtype=bool) if local is None else \
            free_poses(local, poses[sel], contacts, g, search.check(contact_normals))
        for k, f in zip(sel, free):
            ok[k] = f and pad_contact(points, normals, poses[k], g, **pad_kw).ok
    return float(ok.mean())


@dataclass(frozen=True)
class Holding:
    """What the hold test of one object's grasps shares: its ``points`` (N, 3) and outward unit
    ``normals``, their k-d tree, the estimated centre of mass ``com``, the support plane's unit
    normal ``up`` (or None), the gripper, pad_contact's limits ``pad_kw`` and the pose search
    (collision.PoseSearch, or None: no collision check)."""

    points: np.ndarray
    normals: np.ndarray
    tree: object
    com: np.ndarray
    up: np.ndarray | None
    gripper: object
    pad_kw: dict
    search: object = None

    def _near(self, T: np.ndarray):
        g = self.gripper
        reach = math.hypot(g.max_opening / 2 + 3 * SHIFT, g.finger_thickness,
                           max(g.tip_depth, g.finger_length - g.tip_depth) + 3 * SHIFT)
        idx = np.asarray(self.tree.query_ball_point(T[:3, 3], reach), dtype=np.int64)
        return self.points[idx], self.normals[idx]

    def pads_ok(self, T: np.ndarray) -> bool:
        """Whether the pads' contact at pose T passes (the pose search's acceptance test)."""
        pts, nrm = self._near(T)
        return pad_contact(pts, nrm, T, self.gripper, **self.pad_kw).ok

    def evaluate(self, T: np.ndarray, contacts: np.ndarray, contact_normals: np.ndarray):
        """(PadContact at T, robustness, gravity factor, moment arm); robustness is 0 when the
        pads fail at T itself."""
        g = self.gripper
        pts, nrm = self._near(T)
        pads = pad_contact(pts, nrm, T, g, **self.pad_kw)
        factor, arm = gravity_factor(T, self.com, self.up)
        if not pads.ok:
            return pads, 0.0, factor, arm
        r = robustness(T, contacts, contact_normals, pts, nrm, g, self.pad_kw, self.search)
        return pads, r, factor, arm


COLUMN_CELL = 0.004      # m: the grid on the support plane of centre_of_mass's columns


def centre_of_mass(points: np.ndarray, plane: np.ndarray | None) -> np.ndarray:
    """The object's centre of mass, estimated from its seen points, as uniformly dense.

    With a support plane (a, b, c, d; its normal up) the unseen space below the seen
    surface is taken as solid down to the plane: the points are binned on a COLUMN_CELL grid of
    the plane, each cell becomes a column from the plane up to its highest point, and the
    columns' volume centroid is returned. A single view sees the top and one side of an object,
    not its far side or bottom; the points' own mean leans towards the camera and lies too high
    (median error 20 mm against 12 mm for the columns on the scanned YCB objects, docs/results.md).
    Without a plane: the points' mean."""
    com = points.mean(axis=0)
    if plane is None or len(points) == 0:
        return com
    _, foot, height = plane_columns(points, plane, COLUMN_CELL)
    if not height.sum() > 0:
        return com
    w = height / height.sum()
    up = plane_up(plane)
    return w @ foot + float(w @ (height / 2)) * up


def gravity_factor(T: np.ndarray, com: np.ndarray, up: np.ndarray | None) -> tuple[float, float]:
    """(factor, arm): the moment arm (m) of gravity about the closing line of pose T, from the
    centre of mass ``com``: the horizontal distance, and half the vertical one (a shake tilts
    the line by up to 30 degrees); factor = 1 / (1 + arm / ARM_SCALE)."""
    x = T[:3, 0]
    r = com - T[:3, 3]
    perp = r - (r @ x) * x
    if up is None:
        arm = float(np.linalg.norm(perp))
    else:
        v = float(perp @ up)
        h = float(np.linalg.norm(perp - v * up))
        arm = math.hypot(h, 0.5 * v)
    return 1.0 / (1.0 + arm / ARM_SCALE), arm

