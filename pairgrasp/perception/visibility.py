"""What a view shows to be empty: the space its camera's rays passed through.

A depth camera measures, along each ray, the distance to the first surface; everything on the
ray before it is free, everything behind it unknown. ``SeenSpace`` answers, for any point,
whether the camera saw it free: a ray ran close to it and hit something farther away.

Used by the collision check (beyond the paper): a pad lands where the planner thinks only if
the object does not reach out beyond the contact there, and a single view cannot tell for the
parts it does not see (the far side, below the silhouette). ``landing`` measures how much
of each pad's landing zone (just outside its contact, from the contact's height to the
fingertip) the camera saw free. ``SeenViews`` answers the same for several calibrated cameras of
one scene (``pairgrasp plan --view``): free where any of them saw it free.
"""
from __future__ import annotations

import functools

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .._common import LENGTH_TOL, plane_columns, plane_up
from ..kernels import kernel

FILL_CELL = 0.004     # m: the grid on the support plane of fill_below's columns
FILL_STEP = 0.005     # m between the points of one column (below a finger's width)
MARGIN = 0.004        # m along the ray: a hit this much farther than a point sees it free
LANDING_OFFSETS = (0.002, 0.005, 0.008)   # m outside the contact, along the closing axis
OCCLUDER_RADIUS = 0.006   # m: a ray's hit this close to another object's point is that object
# pixel offsets within two pixels, nearest first: where a depth image's ray for a point is looked for
_NEAR_PIXELS = np.array(sorted(((du, dv) for du in range(-2, 3) for dv in range(-2, 3)
                               if du * du + dv * dv <= 4), key=lambda o: (o[0] ** 2 + o[1] ** 2, o)))


@dataclass(frozen=True)
class SeenSpace:
    """The rays of one view: restricted to a cone around the objects of interest and looked up in
    a k-d tree of their directions (``of``: any single-view cloud), or the depth image's own
    pixel grid (``of_depth``: a ray per pixel, looked up by projecting a point into the image).

    camera : (3,) the camera's position; ranges : (N,) each ray's measured distance (NaN: no
    reading); angle : radians, how close a ray must pass (two ray spacings). tree : k-d tree of
    the rays' unit directions, or None for a depth image, whose ``grid`` is (intrinsics,
    T_world_camera (4, 4), depth (H*W,)) and whose rays are its pixels, row-major.
    """

    camera: np.ndarray
    tree: cKDTree | None
    ranges: np.ndarray
    angle: float
    grid: tuple | None = None

    @classmethod
    def of(cls, points: np.ndarray, camera, around: np.ndarray, radius: float) -> "SeenSpace | None":
        """The rays (observed ``points``, scene frame, all of them: table included) that pass
        within ``radius`` of the sphere at ``around``; None when there are too few."""
        cam = np.asarray(camera, dtype=float)
        pts = np.asarray(points, dtype=float)
        d = pts - cam
        r = np.sqrt(np.einsum("ij,ij->i", d, d))
        keep = r > LENGTH_TOL
        to_c = np.asarray(around, dtype=float) - cam
        dist = float(np.linalg.norm(to_c))
        if dist > radius:           # the rays within the cone around the sphere
            keep &= d @ (to_c / dist) >= np.cos(np.arcsin(radius / dist)) * r
        if np.count_nonzero(keep) < 50:
            return None
        d, r = d[keep], r[keep]
        d /= r[:, None]
        tree = cKDTree(d, balanced_tree=False, compact_nodes=False)   # builds 2x faster
        sample = d[:: max(1, len(d) // 500)]
        spacing = float(np.median(tree.query(sample, k=2)[0][:, 1]))
        return cls(camera=cam, tree=tree, ranges=r, angle=2.0 * spacing)

    @classmethod
    def of_depth(cls, depth: np.ndarray, intrinsics, T_world_camera: np.ndarray) -> "SeenSpace | None":
        """The rays of a depth image (H, W, metres, NaN or 0: no reading) with its camera; a
        point's ray is the pixel it projects into, or the nearest pixel with a reading within
        two pixels (what ``of`` finds with its angle of two ray spacings). None when fewer than
        50 pixels have a reading."""
        depth = np.ascontiguousarray(depth, dtype=np.float64)
        # a pixel's range: its depth times the length of its ray at unit depth
        z, ranges, n = _pixel_ranges(depth, _ray_lengths(
            depth.shape, float(intrinsics.fx), float(intrinsics.fy), float(intrinsics.cx),
            float(intrinsics.cy)))
        if n < 50:
            return None
        T = np.asarray(T_world_camera, dtype=float)
        return cls(camera=T[:3, 3].copy(), tree=None, ranges=ranges, angle=1.0,
                   grid=(intrinsics, T, z))

    def _rays(self, points: np.ndarray):
        """For each point (n, 3): its distance from the camera (n,), and the nearest ray's
        angular gap (n,) and index (n,) (a depth image's: 0 when a pixel with a reading is
        within reach, else inf)."""
        if self.tree is not None:
            d = np.asarray(points, dtype=float) - self.camera
            r = np.linalg.norm(d, axis=1)
            gap, idx = self.tree.query(d / r[:, None], k=1)
            return r, gap, idx
        intr, T, _ = self.grid
        r, found, idx = _grid_rays(np.ascontiguousarray(points, dtype=np.float64), self.camera,
                                   np.ascontiguousarray(T[:3, :3]), float(intr.fx),
                                   float(intr.fy), float(intr.cx), float(intr.cy),
                                   int(intr.width), int(intr.height), self.ranges, _NEAR_PIXELS)
        return r, np.where(found, 0.0, np.inf), idx

    def _hits(self, idx: np.ndarray) -> np.ndarray:
        """(n, 3) where rays ``idx`` stopped, scene frame."""
        if self.tree is not None:
            return self.camera + self.tree.data[idx] * self.ranges[idx, None]
        intr, T, depth = self.grid
        v, u = np.divmod(idx, intr.width)
        z = depth[idx]
        cam = np.stack([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z], axis=1)
        return cam @ T[:3, :3].T + T[:3, 3]

    def seen_free(self, points: np.ndarray) -> np.ndarray:
        """(n,) bool: a ray passed within ``angle`` of each point and hit something more than
        MARGIN beyond it."""
        return self.looks(points)[0]

    def looks(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What this camera saw of each point (n, 3): (seen free (n,) bool, its ray stopped
        more than MARGIN before the point (n,) bool, that ray's index (n,))."""
        r, gap, idx = self._rays(points)
        near = gap <= self.angle
        return near & (self.ranges[idx] > r + MARGIN), near & (self.ranges[idx] < r - MARGIN), idx

    def landing_zones(self, T: np.ndarray, contacts: np.ndarray, gripper) -> np.ndarray:
        """(2, m, 3) points of each pad's landing zone: LANDING_OFFSETS outside its contact along
        the closing axis, across the pad's thickness, from the contact's height to the fingertip
        (gripper frame T, x closing, z approach; contacts (2, 3), the -x pad's first)."""
        ys, zs = _landing_steps(gripper)
        return _zones(np.ascontiguousarray(T, dtype=np.float64),
                      np.ascontiguousarray(contacts, dtype=np.float64), _LANDING_OFFSETS, ys, zs)

    def landing(self, T: np.ndarray, contacts: np.ndarray, gripper, others=None) -> tuple[bool, float]:
        """Where the pads of the grasp T would land (``landing_zones``), from one look-up of the
        rays: (whether any of it is hidden behind another object: ``others(points, radius)``
        says whether another object's point lies within OCCLUDER_RADIUS of the surface that
        stopped the ray (collision.Obstacles.others_within); the larger, over the two pads, of
        the fraction of its zone not seen free)."""
        if self.grid is not None:           # a depth image: one compiled pass
            intr, R, _ = self.grid
            ys, zs = _landing_steps(gripper)
            unseen, blocked = _landing_grid(
                np.ascontiguousarray(T, dtype=np.float64),
                np.ascontiguousarray(contacts, dtype=np.float64), _LANDING_OFFSETS, ys, zs,
                self.camera, np.ascontiguousarray(R[:3, :3]), float(intr.fx), float(intr.fy),
                float(intr.cx), float(intr.cy), int(intr.width), int(intr.height), self.ranges,
                _NEAR_PIXELS, MARGIN)
        else:
            zones = self.landing_zones(T, contacts, gripper)
            free, stopped, idx = self.looks(zones.reshape(-1, 3))
            unseen = _unseen_share(free, zones.shape[1])
            blocked = idx[stopped]
        hidden = False
        if len(blocked) and others is not None:
            hidden = bool(others(self._hits(blocked), OCCLUDER_RADIUS))
        return hidden, unseen

    def landing_unseen(self, T: np.ndarray, contacts: np.ndarray, gripper) -> float:
        """The larger, over the two pads, of the fraction of its landing zone not seen free."""
        return self.landing(T, contacts, gripper)[1]


@dataclass(frozen=True)
class SeenViews:
    """What several calibrated cameras saw to be free, their views in one scene frame: a point is
    seen free when any camera saw it free. The same ``landing`` as SeenSpace's (the planner
    takes either), with the views' rays looked up point by point.

    views : the cameras' SeenSpace, the first camera's first.
    """

    views: tuple

    def seen_free(self, points: np.ndarray) -> np.ndarray:
        """(n,) bool: some camera saw each point free."""
        return np.logical_or.reduce([v.seen_free(points) for v in self.views])

    def landing(self, T: np.ndarray, contacts: np.ndarray, gripper, others=None) -> tuple[bool, float]:
        """SeenSpace.landing over all the views: a zone point is seen free when any camera saw
        it free; it is hidden behind another object when no camera saw it free and a camera's
        ray to it stopped at another object's surface."""
        zones = self.views[0].landing_zones(T, contacts, gripper)
        points = zones.reshape(-1, 3)
        looks = [v.looks(points) for v in self.views]
        free = np.logical_or.reduce([f for f, _, _ in looks])
        hidden = False
        if others is not None and not free.all():
            for view, (_, stopped, idx) in zip(self.views, looks):
                blocked = idx[stopped & ~free]
                if len(blocked) and others(view._hits(blocked), OCCLUDER_RADIUS):
                    hidden = True
                    break
        return hidden, _unseen_share(free, zones.shape[1])

    def landing_unseen(self, T: np.ndarray, contacts: np.ndarray, gripper) -> float:
        """The larger, over the two pads, of the fraction of its landing zone not seen free."""
        return self.landing(T, contacts, gripper)[1]


def _unseen_share(free: np.ndarray, m: int) -> float:
    """The larger, over the two pads (``free``: the -x pad's m zone points, then the other's),
    of the fraction of the landing zone not seen free."""
    return float(max(1.0 - free[:m].mean(), 1.0 - free[m:].mean()))


_LANDING_OFFSETS = np.array(LANDING_OFFSETS)
_LANDING_OFFSETS.setflags(write=False)


@functools.lru_cache(maxsize=8)
def _landing_steps(gripper) -> tuple[np.ndarray, np.ndarray]:
    """A landing zone's steps across the pad's thickness (y) and from the contact's height to the
    fingertip (z), metres (read-only: the same for every grasp of a gripper)."""
    steps = (np.array([-0.5, 0.0, 0.5]) * gripper.finger_thickness,
             np.array([0.0, 0.5, 1.0]) * gripper.tip_depth)
    for a in steps:
        a.setflags(write=False)
    return steps


@kernel(inline="always")
def _zone_point(T, contacts, offsets, ys, zs, k, a, b, c, out):
    """Pad k's landing-zone point (a, b, c) into ``out`` (3,): its contact, moved offsets[a]
    outward along the closing axis (the -x pad's along -x), ys[b] across the pad and zs[c]
    toward the fingertip (gripper frame T)."""
    sign = -1.0 if k == 0 else 1.0
    for i in range(3):
        out[i] = contacts[k, i] + ((sign * offsets[a] * T[i, 0] + ys[b] * T[i, 1])
                                   + zs[c] * T[i, 2])


@kernel("float64[:, :, ::1]", "float64[:, ::1]", "float64[:, ::1]", "readonly float64[::1]",
        "readonly float64[::1]", "readonly float64[::1]")
def _zones(T, contacts, offsets, ys, zs):
    """SeenSpace.landing_zones: (2, m, 3) every zone point (_zone_point) of each pad."""
    n_b, n_c = ys.shape[0], zs.shape[0]
    out = np.empty((2, offsets.shape[0] * n_b * n_c, 3))
    for k in range(2):
        for a in range(offsets.shape[0]):
            for b in range(n_b):
                for c in range(n_c):
                    _zone_point(T, contacts, offsets, ys, zs, k, a, b, c,
                                out[k, (a * n_b + b) * n_c + c])
    return out


@kernel("Tuple((float64, int64[::1]))", "float64[:, ::1]", "float64[:, ::1]",
        "readonly float64[::1]", "readonly float64[::1]", "readonly float64[::1]",
        "readonly float64[::1]",
        "readonly float64[:, ::1]", "float64", "float64", "float64", "float64", "int64", "int64",
        "readonly float64[::1]", "readonly int64[:, ::1]", "float64")
def _landing_grid(T, contacts, offsets, ys, zs, camera, R, fx, fy, cx, cy, width, height, ranges,
                  near, margin):
    """SeenSpace.landing for a depth image's pixel grid: (the larger, over the two pads, of the
    fraction of the landing zone not seen free, the pixels whose rays stop more than ``margin``
    before a zone point)."""
    m = offsets.shape[0] * ys.shape[0] * zs.shape[0]
    blocked = np.empty(2 * m, dtype=np.int64)
    n_blocked = 0
    unseen = 0.0
    p = np.empty(3)
    for k in range(2):
        n_free = 0
        for a in range(offsets.shape[0]):
            for b in range(ys.shape[0]):
                for c in range(zs.shape[0]):
                    _zone_point(T, contacts, offsets, ys, zs, k, a, b, c, p)
                    r, found, idx = _grid_ray(p, camera, R, fx, fy, cx, cy, width, height,
                                              ranges, near)
                    if found:
                        if ranges[idx] > r + margin:
                            n_free += 1
                        elif ranges[idx] < r - margin:
                            blocked[n_blocked] = idx
                            n_blocked += 1
        unseen = max(unseen, 1.0 - n_free / m)
    return unseen, blocked[:n_blocked].copy()


@kernel("Tuple((float64[::1], float64[::1], int64))", "readonly float64[:, ::1]",
        "readonly float64[:, ::1]")
def _pixel_ranges(depth, lengths):
    """(depth (H W,), range (H W,), how many pixels have a reading) of a depth image (H, W; NaN,
    inf or 0: no reading, NaN in both) and its rays' lengths at unit depth (H, W): one pass
    (numpy's masked select of a 640x480 image took 1 ms)."""
    h, w = depth.shape
    z = np.empty(h * w)
    ranges = np.empty(h * w)
    n = 0
    for i in range(h):
        for j in range(w):
            d = depth[i, j]
            k = i * w + j
            if np.isfinite(d) and d > 0.0:
                z[k] = d
                ranges[k] = d * lengths[i, j]
                n += 1
            else:
                z[k] = np.nan
                ranges[k] = np.nan
    return z, ranges, n


@functools.lru_cache(maxsize=4)
def _ray_lengths(shape: tuple, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """(H, W) each pixel's ray length at unit depth (the same for every frame of a camera)."""
    x = (np.arange(shape[1]) - cx) / fx
    y = (np.arange(shape[0]) - cy) / fy
    out = np.sqrt(x[None, :] ** 2 + y[:, None] ** 2 + 1.0)
    out.setflags(write=False)
    return out


@kernel("Tuple((float64[::1], boolean[::1], int64[::1]))", "readonly float64[:, ::1]",
        "readonly float64[::1]", "readonly float64[:, ::1]", "float64", "float64", "float64",
        "float64", "int64", "int64", "readonly float64[::1]", "readonly int64[:, ::1]")
def _grid_rays(points, camera, R, fx, fy, cx, cy, width, height, ranges, near):
    """SeenSpace._rays for a depth image's pixel grid, per point: its distance from the camera,
    whether a pixel with a reading lies within reach (``near``: pixel offsets, nearest first)
    and the first such pixel (0 when none)."""
    n = points.shape[0]
    r = np.empty(n)
    found = np.zeros(n, dtype=np.bool_)
    idx = np.zeros(n, dtype=np.int64)
    for p in range(n):
        r[p], found[p], idx[p] = _grid_ray(points[p], camera, R, fx, fy, cx, cy, width, height,
                                           ranges, near)
    return r, found, idx


@kernel(inline="always")
def _grid_ray(point, camera, R, fx, fy, cx, cy, width, height, ranges, near):
    """One point's _grid_rays: (distance, found, pixel)."""
    d0 = point[0] - camera[0]
    d1 = point[1] - camera[1]
    d2 = point[2] - camera[2]
    r = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    z = d0 * R[0, 2] + d1 * R[1, 2] + d2 * R[2, 2]          # camera frame
    if not z > LENGTH_TOL:
        return r, False, 0                                  # behind the camera: no ray
    u = _round_half_even(fx * (d0 * R[0, 0] + d1 * R[1, 0] + d2 * R[2, 0]) / z + cx)
    v = _round_half_even(fy * (d0 * R[0, 1] + d1 * R[1, 1] + d2 * R[2, 1]) / z + cy)
    for k in range(near.shape[0]):
        x = u + near[k, 0]
        y = v + near[k, 1]
        if x < 0 or x >= width or y < 0 or y >= height:
            continue
        flat = int(y) * width + int(x)
        if np.isfinite(ranges[flat]):
            return r, True, flat
    return r, False, 0


@kernel(inline="always")
def _round_half_even(x):
    f = np.floor(x)
    rest = x - f
    if rest > 0.5 or (rest == 0.5 and f % 2.0 == 1.0):
        f += 1.0
    return f


def fill_below(points: np.ndarray, plane, seen=None, *, cell: float = FILL_CELL,
               step: float = FILL_STEP) -> tuple[np.ndarray, np.ndarray]:
    """The space a single view cannot see under an object's seen surface, taken as solid down to
    the support ``plane``: (points (m, 3), their columns' top points (m,) indices into
    ``points``).

    The seen points are binned on a ``cell`` grid of the plane (_common.plane_columns); under
    each cell's highest point a column of points ``step`` apart runs down to the plane, from one
    step below that point (the seen surface itself is in ``points``). Where a camera saw the
    space free (``seen``: SeenSpace or SeenViews, e.g. under a mug's handle), no point is put.
    As obstacles these keep a finger out of where the object may widen below what the camera
    saw (a can's far side, a bottle lying down), and a pad from landing on it."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) == 0:
        return np.empty((0, 3)), np.empty(0, dtype=np.int64)
    up = plane_up(plane)
    top, foot, height = plane_columns(pts, plane, cell)
    levels = np.floor(height / step).astype(np.int64) - 1      # points strictly below the top
    keep = levels > 0
    col = np.repeat(np.flatnonzero(keep), levels[keep])
    if len(col) == 0:
        return np.empty((0, 3)), np.empty(0, dtype=np.int64)
    first = np.cumsum(levels[keep]) - levels[keep]
    k = np.arange(len(col)) - np.repeat(first, levels[keep]) + 1   # 1 .. levels: the level
    h = height[col] - k * step
    fill = foot[col] + h[:, None] * up
    idx = top[col]
    if seen is not None:
        free = seen.seen_free(fill)
        fill, idx = fill[~free], idx[~free]
    return fill, idx
