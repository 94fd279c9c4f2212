"""Reachability beyond the paper: the open gripper, at the grasp pose and along its straight
approach from the pre-grasp pose, against the scene (points and the support plane).

The gripper is three boxes (gripper.py), swept back along the approach and grown by a clearance.
A grasp collides when a scene point other than the object's contact regions lies in a box, or
a box corner lies below the support plane (so no approach ever comes from under the table).
"""
from __future__ import annotations

import dataclasses
import functools
import itertools
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .._common import cross, frame_from_axes, rows_all, voxel_downsample
from ..kernels import kernel
from .gripper import box_corners, gripper_boxes

TOP_DOWN_CONE = np.radians(20.0)   # approaches this close to the most downward one come first


@dataclass(frozen=True)
class Obstacles:
    """What the gripper must not touch, in the scene frame.

    points : (N, 3) float64, metres (the object itself may be among them: its contact regions
        are exempt). plane : (4,) a, b, c, d with a x + b y + c z + d > 0 the free side, or None.
    seen : visibility.SeenSpace, what the camera saw to be free (single-view scenes), or None:
        then grasps with more than CollisionParams.unseen_landing of a pad's landing zone unseen,
        or landing blind with less than CollisionParams.landing_room beside the open fingers,
        come after all the others (method/policy.py).
    owner : (N,) int64, the object each point belongs to (-1: none known), or None.
    exempt : (N,) bool, the points that may be exempt near the contacts: the planned object's own
        (and unowned) points; another object's point is an obstacle even at the contact (a pad
        must not press into a neighbour). None: every point.
    """

    points: np.ndarray
    plane: np.ndarray | None = None
    tree: cKDTree | None = None
    seen: object = None
    owner: np.ndarray | None = None
    exempt: np.ndarray | None = None
    local: bool = False

    @classmethod
    def of(cls, points: np.ndarray, plane: np.ndarray | None = None, *,
           voxel_size: float = 0.003, seen=None, owner: np.ndarray | None = None) -> "Obstacles":
        """Obstacles from points (with their owners (N,) int, -1 none), thinned to one per
        ``voxel_size`` cube (Open3D's voxel grid): a few millimetres are far below the
        clearance, and the check gets proportionally faster."""
        raw = np.asarray(points, dtype=np.float64)
        ok = rows_all(np.isfinite(raw))
        pts = np.ascontiguousarray(raw[ok])
        own = None if owner is None else np.asarray(owner, dtype=np.int64)[ok]
        if len(pts) > 2000:
            thin = voxel_downsample(pts, voxel_size)
            if own is not None:       # each voxel's point takes the owner of its nearest input point
                own = own[cKDTree(pts).query(thin, k=1)[1]]
            pts = thin
        return cls(points=pts, plane=None if plane is None else np.asarray(plane, dtype=float),
                   tree=cKDTree(pts) if len(pts) else None, seen=seen, owner=own)

    def near(self, center: np.ndarray, radius: float) -> "Obstacles":
        """The obstacles within ``radius`` of ``center`` only, checked without a k-d tree query:
        what every pose of one contact pair can reach (``local``)."""
        if self.tree is None:
            return self
        idx = np.asarray(self.tree.query_ball_point(center, radius), dtype=np.int64)
        return dataclasses.replace(
            self, points=np.ascontiguousarray(self.points[idx]), tree=None, owner=None,
            exempt=None if self.exempt is None else np.ascontiguousarray(self.exempt[idx]),
            local=True)

    def others_within(self, points: np.ndarray, radius: float) -> bool:
        """Whether a point of another object than the planned one (see for_object) lies within
        ``radius`` of any of ``points`` (n, 3); False when no owners are known."""
        if self.owner is None or self.exempt is None or self.tree is None or not len(points):
            return False
        near = self.tree.query_ball_point(np.asarray(points, dtype=float), radius,
                                          return_sorted=False)
        idx = np.fromiter(itertools.chain.from_iterable(near), dtype=np.int64)
        return bool(len(idx)) and not self.exempt[idx].all()

    @property
    def has_others(self) -> bool:
        """Whether some obstacle points belong to other objects than the planned one."""
        return self.owner is not None and self.exempt is not None and bool((~self.exempt).any())

    def for_object(self, k: int) -> "Obstacles":
        """The same obstacles for planning object ``k``: only its own (and unowned) points are
        exempt near its contacts."""
        if self.owner is None:
            return self
        return dataclasses.replace(self, exempt=(self.owner == k) | (self.owner < 0))


def tilted_approaches(closing: np.ndarray, approach: np.ndarray, tilts) -> np.ndarray:
    """(t, 3) approach directions: ``approach`` (unit, orthogonal to ``closing``) rotated about the
    closing axis by each tilt (radians)."""
    side = cross(closing, approach)
    t = np.asarray(tilts, dtype=float)[:, None]
    return np.cos(t) * approach + np.sin(t) * side


@functools.lru_cache(maxsize=64)
def _boxes(gripper, approach_distance: float, clearance: float, tip_clearance: float = 0.0):
    """The gripper's swept boxes (3, 2, 3) and their corners (24, 3), gripper frame (cached per
    gripper: the same for every pose checked)."""
    boxes = gripper_boxes(gripper, approach_distance=approach_distance, clearance=clearance,
                          tip_clearance=tip_clearance)
    boxes.setflags(write=False)
    corners = box_corners(boxes).reshape(-1, 3)
    corners.setflags(write=False)
    return boxes, corners


@dataclass(frozen=True)
class FreeCheck:
    """What :func:`free_poses` checks (metres): the margin around the gripper's boxes, the
    straight approach, the radius around a contact that is the object, not an obstacle, and (see
    free_poses) the closing sweep's tolerance, the contacts' normals and the fingertips' extra
    length."""

    clearance: float
    approach_distance: float
    contact_radius: float
    sweep_tolerance: float | None = None
    contact_normals: np.ndarray | None = None
    tip_clearance: float = 0.0


def free_poses(obstacles: Obstacles, poses: np.ndarray, contacts: np.ndarray, gripper,
               check: FreeCheck) -> np.ndarray:
    """Which of the (t, 4, 4) poses (one contact pair, several approaches) are collision-free
    (``check``: FreeCheck, its fields explained here).

    contacts : (2, 3), or (t, 2, 3) one pair per pose: the contact points; scene points within
    contact_radius of them are the object where the fingers are meant to touch it, not obstacles.
    sweep_tolerance : when given, the closing is checked too: no scene point may lie in the
    region a pad sweeps from the open jaw to its contact (|x| from w/2 + sweep_tolerance to the
    open jaw, the pad's thickness grown by the clearance on each side in y, its length in z, w the
    contacts' distance along x): the margin the boxes have for a hand larger than described
    holds for the pads' edges too, whose first touch is otherwise where the description ends.
    contact_normals : (2, 3) the outward unit normals at the contacts: then "beyond the contact"
    means more than sweep_tolerance outside the surface's tangent plane there, so that a flat
    face met at an angle (all of it on that plane) is not mistaken for something in the way.
    tip_clearance : the fingers are checked that much longer at the tip (clearance included),
    against the support plane and the points (not in the closing sweep, which would leave no
    grasp on most objects that widen towards the table): a real hand whose fingers reach up to
    that much farther than described still clears the table and what was seen beside the object.
    Returns (t,) bool.
    """
    contact_normals = check.contact_normals
    check = _Check.of(gripper, clearance=check.clearance, approach_distance=check.approach_distance,
                      contact_radius=check.contact_radius, sweep_tolerance=check.sweep_tolerance,
                      tip_clearance=check.tip_clearance, plane=obstacles.plane)
    t = len(poses)
    poses = np.ascontiguousarray(poses, dtype=np.float64)
    contacts = np.ascontiguousarray(np.broadcast_to(contacts, (t, 2, 3)), dtype=np.float64)
    pts, exempt = _points_near(obstacles, poses[:, :3, 3], check.corners)
    has_normals = contact_normals is not None
    nrm = np.ascontiguousarray(contact_normals if has_normals else np.zeros((2, 3)), dtype=np.float64)
    return _free_many(poses, contacts, nrm, has_normals, pts, exempt, *check.args)


def _points_near(obstacles: Obstacles, origins: np.ndarray | None = None, corners=None):
    """The obstacle points (n, 3) and their exempt flags (n,) that gripper poses with these
    origins (t, 3) and box ``corners`` can touch (all of them for local obstacles, or without
    origins)."""
    if obstacles.local or obstacles.tree is None or origins is None:
        pts = obstacles.points if len(obstacles.points) else np.zeros((0, 3))
        idx = slice(None)
    else:
        mid = origins.mean(axis=0)
        reach = float(np.linalg.norm(corners, axis=1).max() + np.linalg.norm(origins - mid, axis=1).max())
        idx = np.asarray(obstacles.tree.query_ball_point(mid, reach), dtype=np.int64)
        pts = obstacles.points[idx]
    exempt = np.ones(len(pts), dtype=np.bool_) if obstacles.exempt is None else obstacles.exempt[idx]
    return (np.ascontiguousarray(pts, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(exempt, dtype=np.bool_))


@dataclass(frozen=True)
class _Check:
    """What the collision test of one pose needs besides the pose, its contacts and the points
    (``args``: the kernels' trailing arguments: the swept boxes and their corners, gripper frame,
    the support plane, the contacts' exempt radius, the closing sweep's region); ``corners``
    (24, 3) also on their own."""

    corners: np.ndarray
    args: tuple

    @classmethod
    def of(cls, gripper, *, clearance: float, approach_distance: float, contact_radius: float,
           sweep_tolerance: float | None, tip_clearance: float, plane) -> "_Check":
        boxes, corners = _boxes(gripper, approach_distance, clearance, tip_clearance)
        has_plane = plane is not None
        pl = np.ascontiguousarray(plane if has_plane else np.zeros(4), dtype=np.float64)
        z_tip, z_base = gripper.tip_depth, gripper.tip_depth - gripper.finger_length
        # the sweep is as wide across the pad as the finger's box, clearance included
        args = (boxes, corners, pl, has_plane, float(contact_radius) ** 2,
                sweep_tolerance is not None, float(sweep_tolerance or 0.0),
                gripper.max_opening / 2, float(boxes[1, 1, 1]), z_base, z_tip)
        return cls(corners, args)


# serial kernels: one contact pair's poses are a small job, and a parallel launch costs more
# (about 0.15 ms with numba's workqueue layer) than the whole check
@kernel()
def _pose_free(R, c, contacts, normals, has_normals, pts, exempt, boxes, corners, plane,
               has_plane, r2, sweep, tol, half_open, half_thick, z_base, z_tip, start=0):
    """-1 when the gripper at rotation R (3, 3), origin c (3,) is free, else what it hits (-2 the
    plane, n >= 0 point n; the points are scanned from ``start`` on, wrapping around, so that the
    point that blocked a neighbouring pose is tried first). Free: every box corner on the
    free side of the support ``plane`` (given ``has_plane``); no point of ``pts`` inside a box
    unless it is ``exempt`` and within sqrt(r2) of one of the ``contacts`` (2, 3); and, given
    ``sweep``, no point in the region a pad sweeps while closing (|x| <= half_open,
    |y| <= half_thick, the pad's half-thickness plus the clearance, z in [z_base, z_tip]) beyond
    its contact: more than ``tol`` outside the contact's tangent plane (the -x pad's contact 0,
    the +x pad's contact 1; ``normals`` (2, 3)), or without normals farther than half the
    contacts' distance along x plus ``tol``."""
    if has_plane:
        for k in range(corners.shape[0]):
            h = plane[3]
            for i in range(3):
                h += plane[i] * (R[i, 0] * corners[k, 0] + R[i, 1] * corners[k, 1]
                                 + R[i, 2] * corners[k, 2] + c[i])
            if h < 0.0:
                return -2
    half = 0.0
    if sweep and not has_normals:
        half = 0.5 * abs((contacts[1, 0] - contacts[0, 0]) * R[0, 0]
                         + (contacts[1, 1] - contacts[0, 1]) * R[1, 0]
                         + (contacts[1, 2] - contacts[0, 2]) * R[2, 0])
    n_pts = pts.shape[0]
    for m in range(n_pts):
        n = m + start
        if n >= n_pts:
            n -= n_pts
        px, py, pz = pts[n, 0] - c[0], pts[n, 1] - c[1], pts[n, 2] - c[2]
        q0 = R[0, 0] * px + R[1, 0] * py + R[2, 0] * pz
        q1 = R[0, 1] * px + R[1, 1] * py + R[2, 1] * pz
        q2 = R[0, 2] * px + R[1, 2] * py + R[2, 2] * pz
        inside = False
        for b in range(boxes.shape[0]):
            if (boxes[b, 0, 0] <= q0 <= boxes[b, 1, 0] and boxes[b, 0, 1] <= q1 <= boxes[b, 1, 1]
                    and boxes[b, 0, 2] <= q2 <= boxes[b, 1, 2]):
                inside = True
                break
        if inside:
            near = False
            if exempt[n]:
                for k in range(2):
                    dx = pts[n, 0] - contacts[k, 0]
                    dy = pts[n, 1] - contacts[k, 1]
                    dz = pts[n, 2] - contacts[k, 2]
                    if dx * dx + dy * dy + dz * dz <= r2:
                        near = True
            if not near:
                return n
        if sweep and abs(q0) <= half_open and abs(q1) <= half_thick and z_base <= q2 <= z_tip:
            if has_normals:
                k = 0 if q0 < 0 else 1
                beyond = ((pts[n, 0] - contacts[k, 0]) * normals[k, 0]
                          + (pts[n, 1] - contacts[k, 1]) * normals[k, 1]
                          + (pts[n, 2] - contacts[k, 2]) * normals[k, 2]) > tol
            else:
                beyond = abs(q0) > half + tol
            if beyond:
                return n
    return -1


@kernel("boolean[::1]", "float64[:, :, ::1]", "readonly float64[:, :, ::1]", "float64[:, ::1]",
        "boolean", "float64[:, ::1]", "boolean[::1]", "readonly float64[:, :, ::1]",
        "readonly float64[:, ::1]", "float64[::1]", "boolean", "float64", "boolean", "float64",
        "float64", "float64", "float64", "float64")
def _free_many(poses, contacts, normals, has_normals, pts, exempt, boxes, corners, plane,
               has_plane, r2, sweep, tol, half_open, half_thick, z_base, z_tip):
    """(t,) bool: _pose_free of each pose (t, 4, 4) with its contacts (t, 2, 3)."""
    out = np.zeros(poses.shape[0], dtype=np.bool_)
    for f in range(poses.shape[0]):
        out[f] = _pose_free(poses[f, :3, :3], poses[f, :3, 3], contacts[f], normals, has_normals,
                            pts, exempt, boxes, corners, plane, has_plane, r2, sweep, tol,
                            half_open, half_thick, z_base, z_tip) == -1
    return out


@dataclass(frozen=True)
class PoseSearch:
    """What the pose search of one object's pairs shares (the scene frame throughout).

    obstacles : what the gripper must not hit. gripper : config.GripperParams. params :
    config.CollisionParams. surface : cKDTree of the object's cloud (needed only for shallower
    offsets), or None. reach : callable T (4, 4) -> bool, the robot's reachability (None accepts
    all). up : (3,) the support plane's unit normal, or None.
    """

    obstacles: Obstacles
    gripper: object
    params: object
    surface: cKDTree | None = None
    reach: object = None
    up: np.ndarray | None = None

    def find(self, center: np.ndarray, closing: np.ndarray, approach: np.ndarray,
             contacts: np.ndarray, normals: np.ndarray | None = None):
        return reachable_pose(self, center, closing, approach, contacts, normals)

    def first(self, centers, closings, approaches, contacts, normals, rows):
        return first_reachable(self, centers, closings, approaches, contacts, normals, rows)

    @functools.cached_property
    def kernel(self) -> "_SearchKernel":
        """The compiled search's prepared arguments (built on the first pair)."""
        return _SearchKernel.of(self)

    def local(self, center: np.ndarray, margin: float = 0.0) -> Obstacles:
        """The obstacles any pose of a pair centred at ``center`` can reach (its depth offsets
        and ``margin`` included)."""
        cp = self.params
        extent = float(np.linalg.norm(_boxes(self.gripper, cp.approach_distance, cp.clearance,
                                             cp.tip_clearance)[1], axis=1).max())
        return self.obstacles.near(center, extent + max(abs(o) for o in cp.depth_offsets)
                                   + margin + 1e-3)

    def check(self, normals: np.ndarray | None = None) -> FreeCheck:
        """free_poses' check for this search (``normals``: the contacts' (2, 3))."""
        cp = self.params
        return FreeCheck(clearance=cp.clearance, approach_distance=cp.approach_distance,
                         contact_radius=cp.contact_radius,
                         sweep_tolerance=cp.sweep_tolerance if cp.closing_sweep else None,
                         contact_normals=normals, tip_clearance=cp.tip_clearance)


def reachable_pose(search: PoseSearch, center: np.ndarray, closing: np.ndarray,
                   approach: np.ndarray, contacts: np.ndarray, normals=None):
    """The gripper pose for one contact pair: (T (4, 4), tilt, depth_offset), or None.

    center, closing, approach : (3,) the pair's centre, unit closing axis and wanted approach;
    contacts : (2, 3); normals : (2, 3) their outward normals (for the closing sweep).

    The approaches (``approach`` rotated about ``closing`` by cp.tilts, in that order; or, given
    ``search.up`` (the support plane's unit normal) and cp.prefer_top_down, the most downward first)
    are tried at the mid-depth contacts; the first free one that ``reach`` accepts (a callable T (4, 4) ->
    bool, e.g. the robot's inverse kinematics; None accepts all) is then pushed as deep along
    itself as cp.depth_offsets allow (deepest first) while it stays free and accepted. Shallower
    offsets (< 0) are tried, nearest first, only when no approach is free at mid-depth, and only
    where the contacts stay cp.pad_overlap inside the pads or both moved contacts stay within
    contact_radius of the ``surface`` k-d tree (the object's cloud); last, per approach, the pose
    whose fingertips (tip_clearance longer) just clear the support plane. With a support plane
    and cp.prefer_top_down, the approaches within TOP_DOWN_CONE of the most downward one are
    searched first, shallower poses on the pads (cp.shallow_fallback) included, then the others.

    The search runs compiled (_search_first); a pose that ``reach`` refuses is banned and the
    search run again, so that it goes on exactly where it would have.
    """
    k = search.kernel
    center, closing, approach = (np.ascontiguousarray(v, dtype=np.float64).reshape(3)
                                 for v in (center, closing, approach))
    contacts = np.ascontiguousarray(contacts, dtype=np.float64).reshape(2, 3)
    has_normals = normals is not None
    nrm = np.ascontiguousarray(normals if has_normals else np.zeros((2, 3)), dtype=np.float64)
    banned = np.zeros(len(k.tilts) * (len(k.offsets) + 1), dtype=np.bool_)
    while True:
        q, a, slot, off = _search_first(center[None], closing[None], approach[None],
                                        contacts[None], nrm.reshape(1, 2, 3), has_normals,
                                        _ONE_ROW, banned, *k.args)
        if q < 0:
            return None
        T = k.pose(center, closing, approach, a, off)
        if search.reach is None or search.reach(T):
            return T, float(k.tilts[a]), float(off)
        banned[a * (len(k.offsets) + 1) + slot] = True


def first_reachable(search: PoseSearch, centers: np.ndarray, closings: np.ndarray,
                    approaches: np.ndarray, contacts: np.ndarray, normals: np.ndarray, rows):
    """reachable_pose of the pairs ``rows`` (their rows of centers, closings, approaches (n, 3),
    contacts and normals (n, 2, 3)) in turn, up to the first that has a pose: (its position in
    ``rows``, reachable_pose's answer), or (-1, None) when none has one. The pairs before it
    have none. The search runs compiled over all of them (_search_first); ``search.reach``
    judges only the first free pose found, and the full search of that pair follows when it
    refuses it."""
    k = search.kernel
    arrays = [np.ascontiguousarray(a, dtype=np.float64)
              for a in (centers, closings, approaches, contacts, normals)]
    q, a, slot, off = _search_first(*arrays, True, np.ascontiguousarray(rows, dtype=np.int64),
                                    k.no_ban, *k.args)
    if q < 0:
        return -1, None
    r = int(rows[q])
    center, closing, approach = arrays[0][r], arrays[1][r], arrays[2][r]
    T = k.pose(center, closing, approach, a, off)
    if search.reach is None or search.reach(T):
        return q, (T, float(k.tilts[a]), float(off))
    return q, reachable_pose(search, center, closing, approach, arrays[3][r], arrays[4][r])


_ONE_ROW = np.zeros(1, dtype=np.int64)


@dataclass(frozen=True)
class _SearchKernel:
    """PoseSearch's arguments of _search_first, prepared once per search: ``tilts`` (t,),
    ``offsets`` (o,) = [0, the deeper ones deepest first, the shallower ones nearest first]
    (slot o of an approach; slot o is the exact pose just above the plane) and ``args``."""

    tilts: np.ndarray
    offsets: np.ndarray
    args: tuple

    @functools.cached_property
    def no_ban(self) -> np.ndarray:
        """No pose banned (_search_first's: it never writes it)."""
        return np.zeros(len(self.tilts) * (len(self.offsets) + 1), dtype=np.bool_)

    def pose(self, center, closing, approach, a: int, off: float) -> np.ndarray:
        """The pose (4, 4) of approach ``a`` moved ``off`` along itself."""
        z = tilted_approaches(closing, approach, self.tilts[a:a + 1])
        return frame_from_axes(center + off * z[0], closing, z)[0]

    @classmethod
    def of(cls, search: "PoseSearch") -> "_SearchKernel":
        g, cp, obstacles = search.gripper, search.params, search.obstacles
        check = _Check.of(g, clearance=cp.clearance, approach_distance=cp.approach_distance,
                          contact_radius=cp.contact_radius,
                          sweep_tolerance=cp.sweep_tolerance if cp.closing_sweep else None,
                          tip_clearance=cp.tip_clearance, plane=obstacles.plane)
        deeper = sorted((o for o in cp.depth_offsets if o > 0), reverse=True)
        shallow = sorted({o for o in cp.depth_offsets if o < 0})
        has_up = search.up is not None and cp.prefer_top_down
        # near the most downward approach, also the shallower poses that keep the contacts on the
        # pads (top-down grasps hold best: config.CollisionParams)
        on_pads = {o for o in cp.shallow_fallback if -o <= g.tip_depth - cp.pad_overlap} \
            if has_up and cp.shallow_top_down else set()
        negative = sorted(set(shallow) | on_pads, reverse=True)
        offsets = np.array([0.0, *deeper, *negative], dtype=np.float64)
        neg_near = np.array([o in shallow or o in on_pads for o in negative], dtype=np.bool_)
        neg_far = np.array([o in shallow for o in negative], dtype=np.bool_)
        radius = float(np.linalg.norm(check.corners, axis=1).max()
                       + max(abs(o) for o in cp.depth_offsets) + 1e-3)
        pts, exempt = _points_near(obstacles)     # all: every pose is tested against each
        surface = np.zeros((0, 3)) if search.surface is None else np.asarray(search.surface.data)
        up = np.zeros(3) if search.up is None else np.asarray(search.up, dtype=np.float64)
        tilts = np.asarray(cp.tilts, dtype=np.float64)
        args = (tilts, offsets, len(deeper), neg_near, neg_far, up, has_up, TOP_DOWN_CONE,
                float(g.tip_depth), float(cp.pad_overlap), float(cp.contact_radius), radius,
                pts, exempt, np.ascontiguousarray(surface, dtype=np.float64),
                search.surface is not None, *check.args)
        return cls(tilts, offsets, args)


@kernel(inline="always")
def _frame_into(R, closing, z):
    """The gripper's rotation (3, 3) for closing axis x and approach z, written into R."""
    for i in range(3):
        R[i, 0] = closing[i]
        R[i, 2] = z[i]
    R[0, 1] = z[1] * closing[2] - z[2] * closing[1]
    R[1, 1] = z[2] * closing[0] - z[0] * closing[2]
    R[2, 1] = z[0] * closing[1] - z[1] * closing[0]


@kernel(inline="always")
def _shifted_free(R, d, off, center, contacts, c, moved, normals, has_normals, pts, exempt, boxes,
                  corners, plane, r2, sweep, tol, half_open, half_thick, z_base, z_tip, start):
    """_pose_free of the pose (rotation R) moved ``off`` along its approach ``d`` (3,), its
    contacts with it (written into the buffers c (3,) and moved (2, 3)); the plane is the
    caller's to test."""
    for i in range(3):
        c[i] = center[i] + off * d[i]
        moved[0, i] = contacts[0, i] + off * d[i]
        moved[1, i] = contacts[1, i] + off * d[i]
    return _pose_free(R, c, moved, normals, has_normals, pts, exempt, boxes, corners, plane, False,
                      r2, sweep, tol, half_open, half_thick, z_base, z_tip, start)


@kernel("Tuple((int64, int64, int64, float64))", "float64[:, ::1]", "float64[:, ::1]",
        "float64[:, ::1]", "float64[:, :, ::1]", "float64[:, :, ::1]", "boolean", "int64[::1]",
        "boolean[::1]", "float64[::1]",
        "float64[::1]", "int64", "boolean[::1]", "boolean[::1]", "float64[::1]", "boolean",
        "float64", "float64", "float64", "float64", "float64", "float64[:, ::1]", "boolean[::1]",
        "float64[:, ::1]", "boolean", "readonly float64[:, :, ::1]", "readonly float64[:, ::1]",
        "float64[::1]", "boolean", "float64", "boolean", "float64", "float64", "float64",
        "float64", "float64")
def _search_first(centers, closings, approaches, contacts, normals, has_normals, rows, banned,
                  tilts, offsets, n_deeper, neg_near, neg_far, up, has_up, cone, tip_depth,
                  pad_overlap, contact_radius, radius, pts, exempt, surface, has_surface,
                  boxes, corners, plane, has_plane, r2, sweep, tol, half_open, half_thick, z_base,
                  z_tip):
    """reachable_pose's search, compiled, of the pairs ``rows`` (m,) in turn (their centres,
    axes, contacts and normals are rows of the (n, ...) arrays) up to the first with a free pose
    not ``banned`` (flat (t * (o + 1),) bool over approach x slot): (its position in ``rows``,
    approach index, offset slot, offset), or (-1, -1, -1, 0) when none has one. One call for
    many pairs: most pairs have none."""
    for q in range(rows.shape[0]):
        r = rows[q]
        a, slot, off = _search_one(centers[r], closings[r], approaches[r], contacts[r], normals[r],
                                   has_normals, banned, tilts, offsets, n_deeper, neg_near, neg_far, up,
                                   has_up, cone, tip_depth, pad_overlap, contact_radius, radius,
                                   pts, exempt, surface, has_surface, boxes, corners,
                                   plane, has_plane, r2, sweep, tol, half_open, half_thick,
                                   z_base, z_tip)
        if a >= 0:
            return q, a, slot, off
    return -1, -1, -1, 0.0


@kernel()
def _search_one(center, closing, approach, contacts, normals, has_normals, banned, tilts,
                offsets, n_deeper, neg_near, neg_far, up, has_up, cone, tip_depth, pad_overlap,
                contact_radius, radius, pts, exempt, surface, has_surface, boxes,
                corners, plane, has_plane, r2, sweep, tol, half_open, half_thick, z_base, z_tip):
    """_search_first's search of one pair: (approach index, offset slot, offset), or
    (-1, -1, 0)."""
    r_sq = radius * radius
    # every pose is tested against all the obstacle points, not only those this pair's poses can
    # reach: a blocked pose mostly stops at the point that blocked the one before, and most pairs
    # have no free pose, so that cropping to the pair's reach (a pass over all the points) cost
    # more than it saved (the searches of 4 pile frames: 0.84 of the time without the crop)
    surf = np.zeros((0, 3))
    surf_ready = False
    n_t, n_slots = tilts.shape[0], offsets.shape[0] + 1
    side = np.array([closing[1] * approach[2] - closing[2] * approach[1],
                     closing[2] * approach[0] - closing[0] * approach[2],
                     closing[0] * approach[1] - closing[1] * approach[0]])
    dirs = np.empty((n_t, 3))
    for a in range(n_t):
        ct, st = np.cos(tilts[a]), np.sin(tilts[a])
        for i in range(3):
            dirs[a, i] = ct * approach[i] + st * side[i]
    group = np.zeros(n_t, dtype=np.int64)       # 0: searched first, 1: after
    order = np.arange(n_t)
    if has_up:
        down = np.empty(n_t)
        for a in range(n_t):
            down[a] = -(dirs[a, 0] * up[0] + dirs[a, 1] * up[1] + dirs[a, 2] * up[2])
        down = np.round(down, 6)
        order = np.argsort(-down, kind="mergesort")
        top = np.arccos(min(1.0, max(-1.0, down[order[0]]))) + cone
        for a in range(n_t):
            if np.arccos(min(1.0, max(-1.0, down[a]))) > top:
                group[a] = 1
    # every approach's frame, and where it stands against the plane: the lowest box corner's
    # height at mid-depth and how fast it drops per metre of offset (one number per approach,
    # so that the plane test of any pose is O(1))
    Rs = np.empty((n_t, 3, 3))
    lowest = np.full(n_t, np.inf)
    drop = np.zeros(n_t)
    for a in range(n_t):
        _frame_into(Rs[a], closing, dirs[a])
        if has_plane:
            drop[a] = dirs[a, 0] * plane[0] + dirs[a, 1] * plane[1] + dirs[a, 2] * plane[2]
            for k in range(corners.shape[0]):
                h = plane[3]
                for i in range(3):
                    h += plane[i] * (Rs[a, i, 0] * corners[k, 0] + Rs[a, i, 1] * corners[k, 1]
                                     + Rs[a, i, 2] * corners[k, 2] + center[i])
                lowest[a] = min(lowest[a], h)
    moved = np.empty((2, 3))
    c = np.empty(3)
    last = 0                # the point that blocked the pose before: tried first on the next
    for g in range(2):
        negs = neg_near if (has_up and g == 0) else neg_far
        sel = np.array([a for a in order if group[a] == g], dtype=np.int64)
        if sel.shape[0] == 0:
            continue
        first = -1
        for a in sel:                                   # mid-depth, the first free approach
            if banned[a * n_slots] or lowest[a] < 0.0:
                continue
            hit = _shifted_free(Rs[a], dirs[a], 0.0, center, contacts, c, moved, normals,
                                has_normals, pts, exempt, boxes, corners, plane, r2, sweep, tol,
                                half_open, half_thick, z_base, z_tip, last)
            if hit == -1:
                first = a
                break
            last = hit
        if first >= 0:                                  # then as deep as it stays free
            for o in range(1, 1 + n_deeper):
                off = offsets[o]
                if banned[first * n_slots + o] or lowest[first] + off * drop[first] < 0.0:
                    continue
                hit = _shifted_free(Rs[first], dirs[first], off, center, contacts, c, moved,
                                    normals, has_normals, pts, exempt, boxes, corners, plane, r2,
                                    sweep, tol, half_open, half_thick, z_base, z_tip, last)
                if hit == -1:
                    return first, o, off
                last = hit
            return first, 0, 0.0
        slots = [1 + n_deeper + i for i in range(negs.shape[0]) if negs[i]]
        if len(slots) == 0:
            continue
        deepest = offsets[slots[-1]]
        # the shallower poses, offset by offset (nearest first), then per approach the pose whose
        # fingertips just clear the plane
        for step in range(len(slots) + (1 if has_plane else 0)):
            for a in sel:
                if step < len(slots):
                    slot = slots[step]
                    off = offsets[slot]
                else:
                    slot = n_slots - 1
                    if not drop[a] < 0:
                        continue
                    off = lowest[a] / -drop[a] - 1e-4
                    if not (off < 0 and off >= deepest):
                        continue
                if banned[a * n_slots + slot] or lowest[a] + off * drop[a] < 0.0:
                    continue
                hit = _shifted_free(Rs[a], dirs[a], off, center, contacts, c, moved, normals,
                                    has_normals, pts, exempt, boxes, corners, plane, r2, sweep,
                                    tol, half_open, half_thick, z_base, z_tip, last)
                if hit != -1:
                    last = hit
                    continue
                if has_surface and -off > tip_depth - pad_overlap:
                    # beyond the pads' overlap: the surface must go on where the moved contacts are
                    if not surf_ready:
                        near_c = np.zeros(surface.shape[0], dtype=np.bool_)
                        for n in range(surface.shape[0]):
                            d0 = surface[n, 0] - center[0]
                            d1 = surface[n, 1] - center[1]
                            d2 = surface[n, 2] - center[2]
                            near_c[n] = d0 * d0 + d1 * d1 + d2 * d2 <= r_sq
                        surf = surface[near_c]
                        surf_ready = True
                    on = 0
                    for k in range(2):
                        for n in range(surf.shape[0]):
                            d0 = surf[n, 0] - moved[k, 0]
                            d1 = surf[n, 1] - moved[k, 1]
                            d2 = surf[n, 2] - moved[k, 2]
                            if d0 * d0 + d1 * d1 + d2 * d2 <= contact_radius ** 2:
                                on += 1
                                break
                    if on < 2:
                        continue
                return a, slot, off
    return -1, -1, 0.0


def lift_direction(frame: str, plane=None):
    """The unit vector against gravity in a plan's frame: world +z, else the support plane's
    normal (a, b, c of a x + b y + c z + d, facing the camera), else None (not known)."""
    if frame == "world":
        return np.array([0.0, 0.0, 1.0])
    if plane is not None:
        n = np.asarray(plane, dtype=float)[:3]
        return n / np.linalg.norm(n)
    return None


def lift_clear(obstacles: "Obstacles", poses: np.ndarray, widths: np.ndarray, gripper, up,
               distance: float, clearance: float = 0.0) -> np.ndarray:
    """(k,) bool: whether each grasp's hand, closed to its width, can be lifted ``distance`` (m)
    along ``up`` (3,) without sweeping through an obstacle point that does not move with the
    hand (one not ``exempt``: another object's): for each of its boxes (reach/gripper.py, grown
    by ``clearance``) the interval of the lift during which a point is inside it, per axis
    (a slab test), must miss [0, distance] for every point."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 4, 4)
    out = np.ones(len(poses), dtype=bool)
    pts = obstacles.points if obstacles.exempt is None else obstacles.points[~obstacles.exempt]
    if len(pts) == 0 or len(poses) == 0:
        return out
    up = np.asarray(up, dtype=float)
    for k, (T, w) in enumerate(zip(poses, np.asarray(widths, dtype=float))):
        q = (pts - T[:3, 3]) @ T[:3, :3]            # the points in the grasp's frame
        u = up @ T[:3, :3]                           # the lift in it: a point moves by -t u
        for lo, hi in gripper_boxes(gripper, max(float(w), 0.0), clearance=clearance):
            t0, t1 = np.zeros(len(q)), np.full(len(q), distance)
            for i in range(3):
                if abs(u[i]) < 1e-12:                # no motion along this axis: in or out
                    outside = (q[:, i] < lo[i]) | (q[:, i] > hi[i])
                    t1 = np.where(outside, -1.0, t1)
                    continue
                a, b = (q[:, i] - hi[i]) / u[i], (q[:, i] - lo[i]) / u[i]
                t0 = np.maximum(t0, np.minimum(a, b))
                t1 = np.minimum(t1, np.maximum(a, b))
            if np.any(t0 <= t1):
                out[k] = False
                break
    return out
