"""From a scene cloud to object clusters: the paper's preprocessing (steps 1-4), one function a step.

1. :func:`drop_invalid` and :func:`crop_to_workspace`
2. :func:`remove_support_plane` (RANSAC plane fit; the paper is silent, but a table must go or
   clustering merges it with the object). The plane is fitted on a seeded sample of a few
   thousand points and then cut from all of them, so it runs first: the table is most of a
   tabletop view, and removing it before the voxel grid leaves the grid only the objects.
3. :func:`voxel_downsample` (paper step 4)
4. :func:`denoise` (statistical and/or radius outlier removal; paper step 3)
5. :func:`euclidean_clusters` (paper step 2: connected components under a distance tolerance)
6. :func:`select_target`

Every function takes (N, 3) float64 points in metres, in one frame (the scene frame: world when
an extrinsic is given, else the cloud's), and returns what it keeps. Randomness (RANSAC) is seeded.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError, cKDTree

from .._common import (finite_rows, hull_candidates, plane_basis, rows_all, to_pcd,
                       voxel_downsample)
from ..errors import SegmentationError


# ---------------------------------------------------------------------------- 1. invalid, crop
def drop_invalid(points: np.ndarray) -> np.ndarray:
    """Rows with NaN/inf coordinates removed (an organised cloud's holes are normal)."""
    return finite_rows(points)


def crop_to_workspace(points: np.ndarray, workspace) -> np.ndarray:
    """Keep points inside the box ``workspace`` = (xmin, ymin, zmin, xmax, ymax, zmax), metres;
    None keeps everything."""
    if workspace is None:
        return points
    lo, hi = np.asarray(workspace[:3]), np.asarray(workspace[3:])
    return points[rows_all((points >= lo) & (points <= hi))]


# ---------------------------------------------------------------------------- 3. support plane
@dataclass(frozen=True)
class PlaneFit:
    """plane : (4,) a, b, c, d with (a, b, c) unit and pointing toward the viewpoint, so that
    a x + b y + c z + d > 0 is above the plane. n_inliers : points within the threshold.
    support : whether it looks like a support surface (see :func:`remove_support_plane`)."""

    plane: np.ndarray
    n_inliers: int
    support: bool
    reason: str


def support_plane(fit: PlaneFit | None) -> np.ndarray | None:
    """The (4,) coefficients of a fit that is a support surface, else None."""
    return fit.plane if fit is not None and fit.support else None


def fit_plane(points: np.ndarray, viewpoint: np.ndarray, *, distance: float, iterations: int,
              seed: int, max_points: int = 4000) -> tuple[np.ndarray | None, np.ndarray | None]:
    """RANSAC plane (Open3D ``segment_plane``, seeded; its inliers lie within ``distance``).
    Returns the plane (4,), oriented toward the viewpoint, and every point's signed distance
    from it (N,), positive on the viewpoint's side; (None, None) when no plane is found.

    RANSAC runs on a seeded random subset of at most ``max_points`` points (a dominant plane is
    found as surely from a few thousand points as from all, at a fraction of the cost); Open3D
    refines the model on the subset's inliers by least squares."""
    from .._common import one_thread

    from .._common import o3d
    sample = points
    if len(points) > max_points:
        rng = np.random.default_rng(seed)
        sample = points[np.sort(rng.choice(len(points), size=max_points, replace=False))]
    with one_thread():  # seeded, and one thread: the same plane every time
        o3d.utility.random.seed(int(seed))
        model, _ = to_pcd(sample).segment_plane(distance_threshold=distance, ransac_n=3,
                                              num_iterations=int(iterations))
    plane = np.asarray(model, dtype=np.float64)
    norm = np.linalg.norm(plane[:3])
    if not np.isfinite(plane).all() or norm == 0:
        return None, None
    plane /= norm
    if plane[:3] @ viewpoint + plane[3] < 0:
        plane = -plane
    return plane, points @ plane[:3] + plane[3]


def remove_support_plane(points: np.ndarray, viewpoint, *, distance: float = 0.006,
                         iterations: int = 200, seed: int = 0, required: bool = True,
                         min_above: int = 30) -> tuple[np.ndarray, PlaneFit]:
    """Remove the dominant plane and everything below it (on the side away from the viewpoint).

    The plane counts as a support surface when it holds at least 10% of the points, at least
    ``min_above`` points lie above it, and its extent (convex hull area) is at least twice that of
    the points above it projected onto it (the smaller of their hull and the grid cells they
    cover, so that the table's scattered noise above the band does not count): a table reaches
    beyond what stands on it, a face of the object does not. ``required``: raise SegmentationError when there is none; else return the
    points unchanged.
    """
    viewpoint = np.asarray(viewpoint, dtype=np.float64)
    if len(points) < 3:
        raise SegmentationError(f"too few points ({len(points)}) to fit a support plane")
    plane, h = fit_plane(points, viewpoint, distance=distance, iterations=iterations, seed=seed)
    if plane is None:
        plane, above = np.full(4, np.nan), np.zeros(len(points), dtype=bool)
        n_in = n_above = 0
        support, reason = False, "no plane could be fitted (degenerate points)"
    else:
        inl, above = np.abs(h) <= distance, h > distance
        # (counted, not summed: a mask's sum is ten times slower)
        n_in, n_above = int(np.count_nonzero(inl)), int(np.count_nonzero(above))
        support, reason = _looks_like_support(points, plane, (inl, n_in), (above, n_above),
                                              min_above, seed)
    fit = PlaneFit(plane=plane, n_inliers=n_in, support=support, reason=reason)
    if not support and len(points) >= 1000 and n_in >= 0.9 * len(points) and n_above < min_above:
        # nearly everything on one plane, next to nothing above it: a table with nothing on it
        raise SegmentationError(f"no objects above the support plane: {n_above} of "
                                f"{len(points)} points lie above it ({n_in} on it)")
    if not support:
        if required:
            raise SegmentationError(
                f"no support plane found ({reason}); if the cloud holds no table, pass --no-plane, "
                "and if it is one object already, --segmented")
        return points, fit
    return points[np.flatnonzero(above)], fit      # (a few rows of many: faster than the mask)


def _looks_like_support(points, plane, inliers, above, min_above, seed,
                        sample: int = 5000) -> tuple[bool, str]:
    """(support or not, why): remove_support_plane's test, given the inliers and the points
    above the plane each as (mask, count)."""
    n = len(points)
    (inl, n_in), (above, n_above) = inliers, above
    if n_in < 0.1 * n:
        return False, f"the best plane holds only {n_in} of {n} points"
    if n_above < min_above:
        return False, f"only {n_above} points lie above the best plane"
    normal = plane[:3]
    u, v = plane_basis(normal)
    basis = np.stack([u, v], axis=1)
    rng = np.random.default_rng(seed)

    def some(mask):  # hull areas from a seeded sample: plenty for a factor-of-two test
        idx = np.flatnonzero(mask)
        return points[idx if len(idx) <= sample else rng.choice(idx, size=sample, replace=False)]

    a_plane = _hull_area(some(inl) @ basis)
    a_above = _hull_area(some(above) @ basis)
    if a_plane < 2.0 * a_above:       # the hull of the table's scattered noise spans it too
        a_above = min(a_above, _occupied_area(points[above] @ basis))
    if a_plane < 2.0 * a_above:
        return False, (f"the best plane ({a_plane:.4f} m^2) is not much larger than what lies above "
                       f"it ({a_above:.4f} m^2): it looks like a face of the object")
    return True, "support plane"


AREA_CELL = 0.005         # m: the grid on which what stands on a plane is measured
AREA_MIN_POINTS = 3       # points a cell needs to count as covered


def _occupied_area(uv: np.ndarray) -> float:
    """The area (m^2) of the AREA_CELL grid cells holding at least AREA_MIN_POINTS of the (n, 2)
    points: what stands on a plane, without the scattered points of the table's own noise tail
    (a convex hull of them would span the whole table)."""
    if len(uv) == 0:
        return 0.0
    _, counts = np.unique(np.floor(uv / AREA_CELL).astype(np.int64), axis=0, return_counts=True)
    return float(np.count_nonzero(counts >= AREA_MIN_POINTS)) * AREA_CELL ** 2


def _hull_area(uv: np.ndarray) -> float:
    """Area of the convex hull of (n, 2) points (qhull; 0 for degenerate input). qhull gets only
    the points that may be hull vertices (_common.hull_candidates): the same hull, 0.9 -> 0.2 ms
    on 5000 points."""
    try:
        return float(ConvexHull(hull_candidates(uv)).volume)  # a 2D hull's "volume" is its area
    except (QhullError, ValueError):
        return 0.0


# ---------------------------------------------------------------------------- 4. denoise
def denoise(points: np.ndarray, *, method: str = "statistical", neighbors: int = 20,
            std_ratio: float = 2.0, radius: float = 0.01, min_neighbors: int = 5) -> np.ndarray:
    """Outlier removal (Open3D): ``statistical`` drops points whose mean distance to their
    ``neighbors`` nearest is more than ``std_ratio`` standard deviations above the average;
    ``radius`` drops points with fewer than ``min_neighbors`` within ``radius`` metres; ``both``
    applies the two; ``none`` keeps everything."""
    if method == "none" or len(points) <= neighbors:
        return points
    pcd = to_pcd(points)
    if method in ("statistical", "both"):
        pcd, _ = pcd.remove_statistical_outlier(nb_neighbors=neighbors, std_ratio=std_ratio)
    if method in ("radius", "both"):
        pcd, _ = pcd.remove_radius_outlier(nb_points=min_neighbors, radius=radius)
    return np.asarray(pcd.points)


# ---------------------------------------------------------------------------- 5. clustering
def euclidean_clusters(points: np.ndarray, *, tolerance: float = 0.012, min_size: int = 40,
                       max_size: int = 1_000_000, count_dropped: bool = False):
    """Euclidean clustering: connected components of the graph joining points closer than
    ``tolerance`` metres (k-d tree radius query). Returns index arrays, largest first, with
    min_size <= size <= max_size (and, with count_dropped, how many smaller ones were dropped)."""
    n = len(points)
    if n == 0:
        return ([], 0) if count_dropped else []
    pairs = cKDTree(points).query_pairs(tolerance, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    n_comp, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels, minlength=n_comp)
    order = np.argsort(-sizes, kind="stable")
    kept = [c for c in order if min_size <= sizes[c] <= max_size]
    # one pass over the labels, not one per cluster: hundreds of noise clusters stay cheap
    by_label = np.argsort(labels, kind="stable")
    starts = np.concatenate([[0], np.cumsum(sizes)])
    out = [by_label[starts[c]:starts[c + 1]] for c in kept]
    dropped = int(np.count_nonzero(sizes < min_size))
    return (out, dropped) if count_dropped else out


# ---------------------------------------------------------------------------- completion
def complete_to_support(points: np.ndarray, plane: np.ndarray, *, step: float) -> np.ndarray:
    """The points of one object seen from one side, extruded down to the support plane.

    A camera sees an object's top and near side; what stands on a table fills the space between
    what is seen and the table. Each point gets copies every ``step`` metres straight down (along
    -plane normal) to the plane. The completed cloud's centroid and principal plane are those of
    the object's volume rather than of its visible skin, so the contacts (chosen at mid-depth)
    fall where the object really is. Returns (M, 3), the input points first.
    """
    n = plane[:3]
    h = points @ n + plane[3]
    counts = np.floor(np.maximum(h, 0.0) / step).astype(np.int64)
    total = int(counts.sum())
    if total == 0:
        return points
    src = np.repeat(np.arange(len(points)), counts)
    k = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts) + 1
    extra = points[src] - (k * step)[:, None] * n
    return np.vstack([points, extra])


# ---------------------------------------------------------------------------- 6. target
def select_target(clusters: list[np.ndarray], points: np.ndarray, *, how: str = "axis",
                  camera_position=None, camera_axis=None, point=None) -> int:
    """Index of the target cluster.

    how : "axis" - the cluster whose centroid is nearest the camera's optical axis (the line
        through ``camera_position`` along ``camera_axis``); "largest"; "point" - nearest ``point``.
    """
    if not clusters:
        raise SegmentationError("no cluster to choose from")
    if how == "largest":
        return int(np.argmax([len(c) for c in clusters]))
    cents = np.array([points[c].mean(axis=0) for c in clusters])
    if how == "point":
        return int(np.argmin(np.linalg.norm(cents - np.asarray(point, dtype=float), axis=1)))
    o = np.asarray(camera_position, dtype=float)
    a = np.asarray(camera_axis, dtype=float)
    a = a / np.linalg.norm(a)
    rel = cents - o
    dist = np.linalg.norm(rel - np.outer(rel @ a, a), axis=1)
    return int(np.argmin(dist))
