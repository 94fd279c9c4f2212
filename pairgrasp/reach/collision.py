"""Reachability beyond the paper: the open gripper, at the grasp pose and along its straight
approach from the pre-grasp pose, against the scene (points and the support plane).

The gripper is three boxes (gripper.py), swept back along the approach and grown by a clearance.
A grasp collides when a scene point other than the object's contact regions lies in a box, or
a box corner lies below the support plane (so no approach ever comes from under the table).
"""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .._common import cross, frame_from_axes, numba, voxel_downsample
from .gripper import box_corners, gripper_boxes

TOP_DOWN_CONE = np.radians(20.0)   # approaches this close to the most downward one come first


@dataclass(frozen=True)
class Obstacles:
    """What the gripper must not touch, in the scene frame.

    points : (N, 3) float64, metres (the object itself may be among them: its contact regions
        are exempt). plane : (4,) a, b, c, d with a x + b y + c z + d > 0 the free side, or None.
    seen : visibility.SeenSpace, what the camera saw to be free (single-view scenes), or None:
        then grasps with more than CollisionParams.unseen_landing of a pad's landing zone unseen
        come after all the others (planner.py).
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
        ok = np.isfinite(raw).all(axis=1)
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

    @functools.cached_property
    def others(self) -> cKDTree | None:
        """A k-d tree of the points that belong to other objects than the planned one (see
        for_object), or None when there are none or no owners are known (built once)."""
        if self.owner is None or self.exempt is None or not (~self.exempt).any():
            return None
        return cKDTree(self.points[~self.exempt])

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


def first_free(obstacles: Obstacles, poses: np.ndarray, contacts: np.ndarray, gripper, *,
               batch: int = 24, **kw) -> int | None:
    """Index of the first collision-free pose of (t, 4, 4) (one contact pair, its approaches in
    order of preference; contacts (t, 2, 3)), or None; kw as free_poses. The first pose is tried
    alone, since it is usually free."""
    contacts = np.broadcast_to(contacts, (len(poses), 2, 3))
    if free_poses(obstacles, poses[:1], contacts[:1], gripper, **kw)[0]:
        return 0
    start = 1
    while start < len(poses):  # then in batches, so that a free pose early on ends the search
        stop = min(len(poses), start + batch)
        free = free_poses(obstacles, poses[start:stop], contacts[start:stop], gripper, **kw)
        if free.any():
            return start + int(np.argmax(free))
        start = stop
    return None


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


def _lowest(R: np.ndarray, c: np.ndarray, corners: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """(t,) the lowest of the gripper-frame ``corners`` (k, 3) above ``plane`` (a, b, c, d) at
    each pose (rotations R (t, 3, 3), origins c (t, 3))."""
    world = np.einsum("tij,kj->tki", R, corners) + c[:, None, :]
    return (world @ plane[:3] + plane[3]).min(axis=1)


def free_poses(obstacles: Obstacles, poses: np.ndarray, contacts: np.ndarray, gripper, *,
               clearance: float, approach_distance: float, contact_radius: float,
               sweep_tolerance: float | None = None,
               contact_normals: np.ndarray | None = None, tip_clearance: float = 0.0) -> np.ndarray:
    """Which of the (t, 4, 4) poses (one contact pair, several approaches) are collision-free.

    contacts : (2, 3), or (t, 2, 3) one pair per pose: the contact points; scene points within
    contact_radius of them are the object where the fingers are meant to touch it, not obstacles.
    sweep_tolerance : when given, the closing is checked too: no scene point may lie in the
    region a pad sweeps from the open jaw to its contact (|x| from w/2 + sweep_tolerance to the
    open jaw, the pad's thickness in y and length in z, w the contacts' distance along x).
    contact_normals : (2, 3) the outward unit normals at the contacts: then "beyond the contact"
    means more than sweep_tolerance outside the surface's tangent plane there, so that a flat
    face met at an angle (all of it on that plane) is not mistaken for something in the way.
    tip_clearance : the fingers are checked that much longer at the tip (clearance included),
    against the support plane and the points (not in the closing sweep, which would leave no
    grasp on most objects that widen towards the table): a real hand whose fingers reach up to
    that much farther than described still clears the table and what was seen beside the object.
    Returns (t,) bool.
    """
    boxes, corners = _boxes(gripper, approach_distance, clearance, tip_clearance)  # gripper frame
    t = len(poses)
    contacts = np.broadcast_to(contacts, (t, 2, 3))
    free = np.ones(t, dtype=bool)
    R = poses[:, :3, :3]
    c = poses[:, :3, 3]
    if obstacles.plane is not None:
        free &= _lowest(R, c, corners, obstacles.plane) >= 0
    if (obstacles.tree is not None or (obstacles.local and len(obstacles.points))) and free.any():
        if obstacles.local:
            idx = np.arange(len(obstacles.points))
        else:
            mid = c.mean(axis=0)
            reach = float(np.linalg.norm(corners, axis=1).max() + np.linalg.norm(c - mid, axis=1).max())
            idx = np.asarray(obstacles.tree.query_ball_point(mid, reach), dtype=np.int64)
        if len(idx):
            pts = obstacles.points if obstacles.local else obstacles.points[idx]
            exempt = np.ones(len(idx), dtype=np.bool_) if obstacles.exempt is None else \
                np.ascontiguousarray(obstacles.exempt if obstacles.local else obstacles.exempt[idx])
            where = np.flatnonzero(free)
            free[where[_hits(R[where], c[where], pts, boxes, contacts[where],
                             float(contact_radius), exempt)]] = False
            if sweep_tolerance is not None and free.any():
                fw = where[free[where]]
                has_normals = contact_normals is not None
                nrm = np.ascontiguousarray(contact_normals if has_normals else np.zeros((2, 3)),
                                           dtype=np.float64)
                z_tip, z_base = gripper.tip_depth, gripper.tip_depth - gripper.finger_length
                free[fw[_swept(np.ascontiguousarray(R[fw]), np.ascontiguousarray(c[fw]), pts,
                               np.ascontiguousarray(contacts[fw]), nrm, has_normals,
                               float(sweep_tolerance), gripper.max_opening / 2,
                               gripper.finger_thickness / 2, z_base, z_tip)]] = False
    return free


# serial kernels: one contact pair's poses are a small job, and a parallel launch costs more
# (about 0.15 ms with numba's workqueue layer) than the whole check
@numba.njit(cache=True)
def _swept(R, c, pts, contacts, normals, has_normals, tol, half_open, half_thick, z_base, z_tip):
    """(f,) bool: a point of ``pts`` lies in the region a pad of pose f sweeps while closing
    (|x| <= half_open, |y| <= half_thick, z in [z_base, z_tip]) and beyond its contact: more than
    ``tol`` outside the contact's tangent plane (the -x pad's contact 0, the +x pad's contact 1;
    ``normals`` (2, 3)), or without normals farther than half the contacts' distance along x
    plus ``tol``. Each pose stops at its first such point."""
    f_n, n_n = R.shape[0], pts.shape[0]
    out = np.zeros(f_n, dtype=np.bool_)
    for f in range(f_n):
        half = 0.0
        if not has_normals:
            dx = contacts[f, 1, 0] - contacts[f, 0, 0]
            dy = contacts[f, 1, 1] - contacts[f, 0, 1]
            dz = contacts[f, 1, 2] - contacts[f, 0, 2]
            half = 0.5 * abs(dx * R[f, 0, 0] + dy * R[f, 1, 0] + dz * R[f, 2, 0])
        for n in range(n_n):
            px, py, pz = pts[n, 0] - c[f, 0], pts[n, 1] - c[f, 1], pts[n, 2] - c[f, 2]
            q0 = R[f, 0, 0] * px + R[f, 1, 0] * py + R[f, 2, 0] * pz
            a0 = abs(q0)
            if a0 > half_open:
                continue
            q1 = R[f, 0, 1] * px + R[f, 1, 1] * py + R[f, 2, 1] * pz
            if abs(q1) > half_thick:
                continue
            q2 = R[f, 0, 2] * px + R[f, 1, 2] * py + R[f, 2, 2] * pz
            if q2 < z_base or q2 > z_tip:
                continue
            if has_normals:
                k = 0 if q0 < 0 else 1
                out_k = ((pts[n, 0] - contacts[f, k, 0]) * normals[k, 0]
                         + (pts[n, 1] - contacts[f, k, 1]) * normals[k, 1]
                         + (pts[n, 2] - contacts[f, k, 2]) * normals[k, 2])
                beyond = out_k > tol
            else:
                beyond = a0 > half + tol
            if beyond:
                out[f] = True
                break
    return out


@numba.njit(cache=True)
def _hits(R, c, pts, boxes, contacts, contact_radius, exempt):
    """(f,) bool: pose f (rotation R[f], origin c[f]) has a point of ``pts`` inside one of the
    ``boxes`` (gripper frame) that is not an ``exempt`` point within contact_radius of its
    contacts[f]. Each pose stops at its first such point."""
    f_n, n_n, b_n = R.shape[0], pts.shape[0], boxes.shape[0]
    out = np.zeros(f_n, dtype=np.bool_)
    r2 = contact_radius * contact_radius
    for f in range(f_n):
        for n in range(n_n):
            px, py, pz = pts[n, 0] - c[f, 0], pts[n, 1] - c[f, 1], pts[n, 2] - c[f, 2]
            q0 = R[f, 0, 0] * px + R[f, 1, 0] * py + R[f, 2, 0] * pz
            q1 = R[f, 0, 1] * px + R[f, 1, 1] * py + R[f, 2, 1] * pz
            q2 = R[f, 0, 2] * px + R[f, 1, 2] * py + R[f, 2, 2] * pz
            inside = False
            for b in range(b_n):
                if (boxes[b, 0, 0] <= q0 <= boxes[b, 1, 0] and boxes[b, 0, 1] <= q1 <= boxes[b, 1, 1]
                        and boxes[b, 0, 2] <= q2 <= boxes[b, 1, 2]):
                    inside = True
                    break
            if not inside:
                continue
            near = False
            for k in range(2 if exempt[n] else 0):
                dx = pts[n, 0] - contacts[f, k, 0]
                dy = pts[n, 1] - contacts[f, k, 1]
                dz = pts[n, 2] - contacts[f, k, 2]
                if dx * dx + dy * dy + dz * dz <= r2:
                    near = True
            if not near:
                out[f] = True
                break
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

    def local(self, center: np.ndarray, margin: float = 0.0) -> Obstacles:
        """The obstacles any pose of a pair centred at ``center`` can reach (its depth offsets
        and ``margin`` included)."""
        cp = self.params
        extent = float(np.linalg.norm(_boxes(self.gripper, cp.approach_distance, cp.clearance,
                                             cp.tip_clearance)[1], axis=1).max())
        return self.obstacles.near(center, extent + max(abs(o) for o in cp.depth_offsets)
                                   + margin + 1e-3)

    def check_kw(self, normals: np.ndarray | None = None) -> dict:
        """free_poses' keyword arguments for this search (``normals``: the contacts' (2, 3))."""
        cp = self.params
        return dict(clearance=cp.clearance, approach_distance=cp.approach_distance,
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
    """
    gripper, cp = search.gripper, search.params
    surface, reach, up = search.surface, search.reach, search.up
    obstacles = search.local(center)
    kw = search.check_kw(normals)

    def first_ok(poses, contacts):
        start = 0
        while start < len(poses):
            c = contacts[start:] if contacts.ndim == 3 else contacts
            f = first_free(obstacles, poses[start:], c, gripper, **kw)
            if f is None:
                return None
            if reach is None or reach(poses[start + f]):
                return start + f
            start += f + 1
        return None

    tilts = np.asarray(cp.tilts, dtype=float)
    dirs = tilted_approaches(closing, approach, tilts)
    shallow = sorted((o for o in cp.depth_offsets if o < 0), reverse=True)
    groups = [(np.arange(len(dirs)), shallow)]
    if up is not None and cp.prefer_top_down:
        down = np.round(dirs @ -np.asarray(up, dtype=float), 6)
        order = np.argsort(-down, kind="stable")
        tilts, dirs, down = tilts[order], dirs[order], down[order]
        # the approaches within TOP_DOWN_CONE of the most downward one come first, with the
        # shallower poses that keep the contacts on the pads, before any steeper tilt (top-down
        # grasps hold best: config.CollisionParams)
        near = np.arccos(np.clip(down, -1, 1)) <= np.arccos(np.clip(down[0], -1, 1)) + TOP_DOWN_CONE
        on_pads = [o for o in cp.shallow_fallback if -o <= gripper.tip_depth - cp.pad_overlap] \
            if cp.shallow_top_down else []
        groups = [(np.flatnonzero(near), sorted(set(shallow) | set(on_pads), reverse=True)),
                  (np.flatnonzero(~near), shallow)]
    for sel, steps in groups:
        if len(sel):
            found = _pose_among(tilts[sel], dirs[sel], center, closing, contacts, obstacles,
                                gripper, cp, surface, reach, kw, first_ok, steps)
            if found is not None:
                return found
    return None


def _pose_among(tilts, dirs, center, closing, contacts, obstacles, gripper, cp, surface, reach,
                kw, first_ok, shallow):
    """reachable_pose's search among the approaches ``dirs`` (tilts their angles): mid-depth
    first, then deeper; else the ``shallow`` offsets (< 0, nearest first), and the pose just
    above the support plane."""
    base = frame_from_axes(center, closing, dirs)
    first = first_ok(base, contacts)
    if first is not None:
        z = dirs[first]
        offs = np.array(sorted((o for o in cp.depth_offsets if o > 0), reverse=True))
        if len(offs):                               # every deeper pose in one check
            deeper = frame_from_axes(center + offs[:, None] * z, closing, np.tile(z, (len(offs), 1)))
            free = free_poses(obstacles, deeper, contacts[None] + offs[:, None, None] * z,
                              gripper, **kw)
            for k in np.flatnonzero(free):          # deepest first
                if reach is None or reach(deeper[k]):
                    return deeper[k], float(tilts[first]), float(offs[k])
        return base[first], float(tilts[first]), 0.0
    if not shallow:
        return None
    steps = [np.full(len(dirs), off) for off in shallow]
    if obstacles.plane is not None:
        # and per approach, the deepest pose whose (tip_clearance-longer) fingers clear the plane
        # (a flat object: the tips just above the table, between the fixed steps)
        corners = _boxes(gripper, cp.approach_distance, cp.clearance, cp.tip_clearance)[1]
        height = _lowest(base[:, :3, :3], base[:, :3, 3], corners, obstacles.plane)
        down = dirs @ obstacles.plane[:3]
        with np.errstate(divide="ignore", invalid="ignore"):
            exact = np.where(down < 0, height / -down - 1e-4, np.nan)
        exact[~((exact < 0) & (exact >= shallow[-1]))] = np.nan
        steps.append(exact)
    # every shallower pose of every approach in one check, tried in order (offset, then approach)
    off = np.concatenate(steps)
    d = np.tile(dirs, (len(steps), 1))
    t = np.tile(tilts, len(steps))
    use = np.isfinite(off)
    off = np.where(use, off, 0.0)
    moved = contacts[None] + off[:, None, None] * d[:, None, :]
    # the pads still hold the contacts (cp.pad_overlap inside the tip), or the surface goes on where
    # the moved contacts are (a tall side)
    ask = use & (-off > gripper.tip_depth - cp.pad_overlap)
    if surface is not None and ask.any():
        near = (surface.query(moved[ask].reshape(-1, 3), k=1)[0].reshape(-1, 2)
                <= cp.contact_radius).all(axis=1)
        use[np.flatnonzero(ask)[~near]] = False
    keep = np.flatnonzero(use)
    if len(keep):
        cand = frame_from_axes(center + off[keep, None] * d[keep], closing, d[keep])
        hit = first_ok(cand, moved[keep])
        if hit is not None:
            return cand[hit], float(t[keep[hit]]), float(off[keep[hit]])
    return None
