"""Beyond the paper: the side of an object that a single camera does not see, completed by the
object's mirror image (Bohg et al. 2011, "Mind the gap - robotic grasping under incomplete
observation", ICRA).

From one view the far side of an object is hidden behind its top: the outline's far edge is
where the seen top ends, short of the true silhouette, and a pair across the object is planned
too narrow and off its centre (a can lying down, a pear, a ball). Many household objects are
symmetric about a vertical plane, and an object resting on a table mostly is about one that
passes through it. ``mirror_completion`` looks for such a plane:

1. The candidate planes stand on the support plane, their normal n along one of the seen
   footprint's two principal axes (a symmetry plane of an object lying on a table stands along
   or across it) and within MAX_TURN of the camera's horizontal line of sight (the planes that
   reflect the seen near side onto the hidden far side), at offsets from the seen points'
   median along n to their far end.
2. Each plane's mirror image of the seen points (on a SEARCH_CELL grid) is held against what
   the view shows: ``agreement``, the share of the image that lands within AGREE of a seen
   point (where both sides of a symmetric object were seen, its image falls on itself), and
   ``contradiction``, the share that lands where the camera saw free space (its ray passed the
   point and hit something beyond it, visibility.SeenSpace.seen_free). The plane with the
   best agreement - CONTRADICTION_WEIGHT x contradiction wins (the axes at OFFSET_STEPS[0],
   then within 5 degrees and 4 mm of the best at TURN_STEP and OFFSET_STEPS[1]); the plane is
   then fitted so that its image lies on the seen surface where the two overlap (the grid's
   steps are coarser than the noise; ``_refined``).
3. The object is taken as symmetric when that plane's agreement is at least MIN_AGREE and its
   contradiction at most MAX_FREE; the completion is then every seen point's image that lands
   neither near a seen point nor in seen free space. Otherwise (a hammer, a drill: no plane
   explains the view) nothing is added.

Checked against the scanned meshes (tests/test_completion.py on a synthetic view; the YCB
measurement in docs/results.md, session 30).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .._common import cell_keys, cross, plane_heights, plane_up
from ..kernels import kernel

MAX_TURN = math.radians(60.0)      # rad: the plane's normal from the horizontal line of sight
TURN_STEP = math.radians(5.0)      # rad: the fine search's steps about the best axis
OFFSET_STEPS = (0.006, 0.002)      # m: the same for the plane's offset
SEARCH_CELL = 0.004                # m: the grid the search thins the seen points to
AGREE = 0.004                      # m: an image point this near a seen point agrees with it
CONTRADICTION_WEIGHT = 5.0         # the search's score: agreement - this x contradiction
MIN_AGREE = 0.4                    # the least agreement of a plane taken as a symmetry
MAX_FREE = 0.05                    # the largest contradiction of a plane taken as a symmetry
NOISE_DROP = 0.003                 # m: an image point must be seen free this much lower too
MIN_POINTS = 30                    # fewer seen points: no completion
MAX_PROBE = 200                    # the search's points at most (evenly taken from the grid's)
REFINE_NEAR = (0.004, 0.003, 0.002, 0.002, 0.002)   # m: the plane fit's tolerance, by round
# the plane's fit raised the search's best agreement by at most 0.25 and lowered its
# contradiction by at most 0.10 (35 views of seven YCB objects, dev seed 69000): a plane
# further off than these margins is not fitted
FIT_AGREE, FIT_FREE = 0.3, 0.15
MAX_REFINE_TURN = math.radians(3.0)   # rad: the fit's largest turn of the plane in one round
MAX_FIT = 2000                     # the fit's points at most (evenly taken): two unknowns
FIT_STILL = (1e-4, 1e-3)           # (m, rad): a round at the last tolerance moving the plane
                                   # less than these ends the fit (it has converged)
NORMAL_K = 10                      # seen points whose spread gives the surface's normal there
NEAR_CELLS = 64                    # the look-up grid's cells along the cloud's longest side, at most


@dataclass(frozen=True)
class Mirror:
    """A symmetry plane found for a view and what it adds: ``normal`` (3,) horizontal unit,
    ``offset`` (m: the plane is normal . x = offset), ``agreement`` and ``contradiction``
    (shares of the mirror image, module doc), ``added`` (m, 3) the completed points and
    ``source`` (m,) the seen point each is the image of; ``accepted``: the plane passed
    MIN_AGREE and MAX_FREE (else ``added`` is empty)."""

    normal: np.ndarray
    offset: float
    agreement: float
    contradiction: float
    added: np.ndarray
    source: np.ndarray
    accepted: bool


def reflect(points: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """``points`` (N, 3) mirrored in the plane normal . x = offset (``normal`` unit)."""
    return points - 2.0 * (points @ normal - offset)[:, None] * normal


class _Cloud:
    """The seen points (N, 3), looked up two ways: the nearest one within a few millimetres of
    each of many points (``within``: one compiled pass over a grid of cells at least that wide,
    each query looking in its own cell and the 26 around it; what scipy's k-d tree answers with
    distance_upper_bound, in a third of the time), and the k nearest (``tree``, for the surface
    normals)."""

    def __init__(self, pts: np.ndarray, radius: float = max(AGREE, REFINE_NEAR[0])):
        self.pts = np.ascontiguousarray(pts, dtype=np.float64)
        self.radius = radius
        self.lo = self.pts.min(axis=0)
        span = float((self.pts.max(axis=0) - self.lo).max())
        self.cell = max(radius * (1.0 + 1e-9), span / NEAR_CELLS)
        ijk = np.floor((self.pts - self.lo) / self.cell).astype(np.int64)
        self.dims = ijk.max(axis=0) + 1
        key = (ijk[:, 0] * self.dims[1] + ijk[:, 1]) * self.dims[2] + ijk[:, 2]
        self.order = np.argsort(key, kind="stable")
        self.start = np.concatenate([[0], np.cumsum(np.bincount(
            key, minlength=int(np.prod(self.dims))))]).astype(np.int64)

    @functools.cached_property
    def tree(self) -> cKDTree:
        return cKDTree(self.pts)

    def within(self, q: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
        """(distance (m,), index (m,)) of each query point's (m, 3) nearest seen point within
        ``r`` (at most the grid's radius); inf and N where there is none."""
        if r > self.radius:
            raise ValueError(f"a look-up radius of {r} m on a grid for {self.radius} m")
        return _nearest_within(np.ascontiguousarray(q, dtype=np.float64), self.pts, self.lo,
                               self.dims, self.cell, self.order, self.start, r)


@kernel("Tuple((float64[::1], int64[::1]))", "float64[:, ::1]", "float64[:, ::1]",
        "float64[::1]", "int64[::1]", "float64", "int64[::1]", "int64[::1]", "float64")
def _nearest_within(q, pts, lo, dims, cell, order, start, r):
    """_Cloud.within's pass: for each query, the nearest point of the 27 cells around its own
    (ties: the lower index)."""
    m = q.shape[0]
    dist = np.full(m, np.inf)
    idx = np.full(m, pts.shape[0], dtype=np.int64)
    c = np.empty(3, dtype=np.int64)
    for a in range(m):
        for k in range(3):
            c[k] = np.int64(np.floor((q[a, k] - lo[k]) / cell))
        best = r * r
        found = -1
        for x in range(max(c[0] - 1, 0), min(c[0] + 2, dims[0])):
            for y in range(max(c[1] - 1, 0), min(c[1] + 2, dims[1])):
                for z in range(max(c[2] - 1, 0), min(c[2] + 2, dims[2])):
                    key = (x * dims[1] + y) * dims[2] + z
                    for s in range(start[key], start[key + 1]):
                        p = order[s]
                        dx = q[a, 0] - pts[p, 0]
                        dy = q[a, 1] - pts[p, 1]
                        dz = q[a, 2] - pts[p, 2]
                        d = dx * dx + dy * dy + dz * dz
                        if d < best or (d == best and (found < 0 or p < found)):
                            best = d
                            found = p
        if found >= 0:
            dist[a] = np.sqrt(best)
            idx[a] = found
    return dist, idx


def _thin(points: np.ndarray, cell: float) -> np.ndarray:
    """One point per occupied ``cell`` voxel (the first of each), as indices."""
    _, first = np.unique(cell_keys(points, cell), return_index=True)
    return np.sort(first)


def _at_most(points: np.ndarray, n: int) -> np.ndarray:
    """``points`` evenly taken down to at most ``n`` (every k-th)."""
    return points[:: max(1, -(-len(points) // n))]


def _scores(probe: np.ndarray, cloud: _Cloud, seen, up, normal, offsets):
    """(agreement (k,), contradiction (k,)) of each plane normal . x = offsets[k]'s image of
    ``probe`` (all k images looked up at once: an offset's image is the first's moved along
    the normal by twice the offsets' difference). An image point contradicts the view when it
    is seen free even NOISE_DROP lower (a seen top's noise, mirrored, lies above the top)."""
    offsets = np.asarray(offsets, dtype=np.float64)
    first = reflect(probe, normal, float(offsets[0]))
    image = first[None, :, :] + (2.0 * (offsets - offsets[0]))[:, None, None] * normal
    flat = image.reshape(-1, 3)
    agree = cloud.within(flat, AGREE)[0] <= AGREE
    free = np.zeros(len(flat), dtype=bool)
    if (~agree).any():
        free[~agree] = seen.seen_free(flat[~agree] - NOISE_DROP * up)
    shape = (len(offsets), len(probe))
    return agree.reshape(shape).mean(axis=1), free.reshape(shape).mean(axis=1)


def _score(probe: np.ndarray, cloud: _Cloud, seen, up, normal, offset) -> tuple[float, float]:
    """(agreement, contradiction) of the plane's image of ``probe``."""
    agree, free = _scores(probe, cloud, seen, up, normal, [offset])
    return float(agree[0]), float(free[0])


def _search(probe, cloud, seen, up, sight, side, turns, offsets):
    """The best (score, agreement, contradiction, normal, offset) over the planes whose normal
    is turned by each of ``turns`` from ``sight`` towards ``side``, at each of ``offsets``."""
    best = None
    for a in turns:
        n = math.cos(a) * sight + math.sin(a) * side
        s = offsets(probe @ n)
        if len(s) == 0:
            continue
        agree, free = _scores(probe, cloud, seen, up, n, s)
        score = agree - CONTRADICTION_WEIGHT * free
        k = int(np.argmax(score))
        if best is None or score[k] > best[0]:
            best = (float(score[k]), float(agree[k]), float(free[k]), n, float(s[k]))
    return best


def _surface_normals(pts: np.ndarray, tree: cKDTree, at: np.ndarray) -> np.ndarray:
    """(m, 3) unit normals of the seen surface at the points ``pts[at]`` (``tree`` over
    ``pts``): the least spread direction of each one's NORMAL_K nearest points (their sign is
    arbitrary)."""
    nb = pts[tree.query(pts[at], k=min(NORMAL_K, len(pts)))[1]]
    centred = nb - nb.mean(axis=1, keepdims=True)
    return np.linalg.eigh(np.einsum("mki,mkj->mij", centred, centred))[1][:, :, 0]


def _refined(cloud: _Cloud, up, normal, offset) -> tuple[np.ndarray, float]:
    """The plane (normal, offset) fitted so that its image of the seen points (``cloud``) lies
    on their surface: each image point within REFINE_NEAR[k] of a seen point
    (round k) is held to the tangent plane there (its normal from _surface_normals, computed
    once for each seen point a round matches; Gauss-Newton, point to plane, over the plane's
    turn about ``up`` and its offset: the top of a can lying down, flat across the plane, does
    not pull it; its sides do). The tolerance shrinks so that the rim of the
    overlap, where an image point's nearest seen point lies to one side, stops pulling; at the
    last tolerance the rounds end once one moves the plane less than FIT_STILL."""
    pts = cloud.pts
    normals = np.full((len(pts), 3), np.nan)
    for near_max in REFINE_NEAR:
        image = reflect(pts, normal, offset)
        d, i = cloud.within(image, near_max)
        near = np.flatnonzero(d <= near_max)
        if len(near) < NORMAL_K:
            break
        new = np.unique(i[near][np.isnan(normals[i[near], 0])])
        if len(new):
            normals[new] = _surface_normals(pts, cloud.tree, new)
        p, q, nu = pts[near], pts[i[near]], normals[i[near]]
        turn = cross(up, normal)                      # d normal / d angle
        along = p @ normal - offset
        d_angle = -2.0 * (np.outer(p @ turn, normal) + along[:, None] * turn)
        jac = np.column_stack([np.einsum("ij,ij->i", d_angle, nu), 2.0 * nu @ normal])
        residual = np.einsum("ij,ij->i", q - image[near], nu)
        step, *_ = np.linalg.lstsq(jac, residual, rcond=None)
        a = float(np.clip(step[0], -MAX_REFINE_TURN, MAX_REFINE_TURN))
        normal = math.cos(a) * normal + math.sin(a) * turn
        offset += float(step[1])
        if near_max == REFINE_NEAR[-1] and abs(step[1]) < FIT_STILL[0] and abs(a) < FIT_STILL[1]:
            break
    return normal, offset


def _axes_turns(probe: np.ndarray, up: np.ndarray, sight: np.ndarray, side: np.ndarray) -> list:
    """The turns from ``sight`` (rad, towards ``side``) of the footprint's two principal axes
    (the seen points' spread across ``up``), each the way that faces away from the camera,
    those within MAX_TURN: a symmetry plane of an object lying on a table stands along or
    across its footprint."""
    flat = probe - np.outer(probe @ up, up)
    _, _, axes = np.linalg.svd(flat - flat.mean(axis=0), full_matrices=False)
    turns = []
    for e in axes[:2]:
        e = e if e @ sight >= 0 else -e
        a = math.atan2(float(e @ side), float(e @ sight))
        if abs(a) <= MAX_TURN:
            turns.append(a)
    return turns


def mirror_completion(points: np.ndarray, plane, seen, viewpoint) -> Mirror | None:
    """The hidden side of the object seen as ``points`` (N, 3, scene frame) resting on the
    support ``plane`` (a, b, c, d, normal up), completed by its mirror image (module doc).
    ``seen``: what the camera saw free (visibility.SeenSpace or SeenViews), ``viewpoint``
    (3,): the camera. None when there is nothing to search (too few points, no plane or seen
    space, a camera straight above)."""
    pts = np.asarray(points, dtype=np.float64)
    if plane is None or seen is None or len(pts) < MIN_POINTS:
        return None
    up = plane_up(plane)
    sight = pts.mean(axis=0) - np.asarray(viewpoint, dtype=np.float64)
    sight -= (sight @ up) * up
    if np.linalg.norm(sight) < 1e-6:
        return None
    sight /= np.linalg.norm(sight)
    side = cross(up, sight)
    probe = _at_most(pts[_thin(pts, SEARCH_CELL)], MAX_PROBE)
    cloud = _Cloud(pts)
    coarse = _search(probe, cloud, seen, up, sight, side, _axes_turns(probe, up, sight, side),
                     lambda t: np.arange(np.median(t), t.max(), OFFSET_STEPS[0]))
    if coarse is None:
        return None
    _, _, _, n0, s0 = coarse
    a0 = math.atan2(float(n0 @ side), float(n0 @ sight))
    fine = _search(probe, cloud, seen, up, sight, side,
                   a0 + TURN_STEP * np.arange(-1, 2),
                   lambda t: s0 + OFFSET_STEPS[1] * np.arange(-2, 3))
    _, agree, free, normal, offset = max(coarse, fine, key=lambda b: b[0])
    if agree >= MIN_AGREE - FIT_AGREE and free <= MAX_FREE + FIT_FREE:  # a fit could pass it
        fit = _at_most(pts, MAX_FIT)
        normal, offset = _refined(cloud if len(fit) == len(pts) else _Cloud(fit), up, normal,
                                  offset)
        agree, free = _score(probe, cloud, seen, up, normal, offset)
    accepted = agree >= MIN_AGREE and free <= MAX_FREE
    added, source = np.empty((0, 3)), np.empty(0, dtype=np.int64)
    if accepted:
        image = reflect(pts, normal, offset)
        keep = cloud.within(image, AGREE)[0] > AGREE
        keep &= plane_heights(image, plane) > 0.0
        keep[keep] = ~seen.seen_free(image[keep] - NOISE_DROP * up)
        added, source = image[keep], np.flatnonzero(keep)
    return Mirror(normal, offset, agree, free, added, source, accepted)
