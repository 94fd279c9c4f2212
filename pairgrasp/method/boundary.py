"""The object's outline: projection onto the principal plane and a concave (or convex) hull.

Which 3D point an outline vertex stands for: shapely's hulls only ever pick input vertices, so
each vertex is the projection of some cloud point, but along the projection direction (the
principal plane's normal) many cloud points project onto or next to it - for a box, every point of
a face seen edge-on. The vertex stands for the real cloud point that projects within
``snap_radius`` of it and lies nearest the principal plane (the plane through the centroid): the
fingers close in that plane, so the contacts are real measured surface points at the object's
mid-depth, and the grasp centre (their midpoint) lies inside the object rather than on a corner of
a face. For a smooth body (the paper's revolving body) the silhouette point already lies near the
plane, and the choice changes nothing. Ties go to the hull vertex itself, then the lowest index.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.spatial import cKDTree

from .._common import LENGTH_TOL, SAME_POINT_TOL, median
from ..errors import InvalidCloud
from .frame import ObjectFrame


@dataclass(frozen=True)
class Outline:
    """The boundary of the projected object.

    index : (n,) int64, the boundary points' indices into the object cloud, in outline order
        (counter-clockwise in the principal plane, starting at the vertex of largest first
        principal coordinate).
    points : (n, 3) float64, metres, cloud frame: the boundary points Pi.
    plane_coords : (n, 2) float64, metres: their coordinates along the two largest axes.
    hull : "concave" or "convex".
    """

    index: np.ndarray
    points: np.ndarray
    plane_coords: np.ndarray
    hull: str
    parts: tuple = ()       # where each further closed outline starts (boundary.sections)

    def __len__(self) -> int:
        return len(self.index)

    def rings(self) -> list[slice]:
        """The closed outlines this one holds, as slices of its vertices (one unless sections
        were added, ``joined``)."""
        starts = (0, *self.parts, len(self))
        return [slice(a, b) for a, b in zip(starts[:-1], starts[1:])]

    def ring_index(self) -> np.ndarray:
        """(n,) the ring (0: the outline, then each section) each vertex belongs to."""
        return np.searchsorted(np.asarray(self.parts, dtype=np.int64), np.arange(len(self)),
                               side="right")

    @staticmethod
    def joined(outlines: list["Outline"]) -> "Outline":
        """One Outline holding ``outlines`` one after the other (their rings in ``parts``)."""
        sizes = np.cumsum([len(o) for o in outlines])
        return Outline(index=np.concatenate([o.index for o in outlines]),
                       points=np.concatenate([o.points for o in outlines]),
                       plane_coords=np.concatenate([o.plane_coords for o in outlines]),
                       hull=outlines[0].hull, parts=tuple(int(n) for n in sizes[:-1]))


MIN_OUTLINE_VERTICES = 3


def project_to_plane(points: np.ndarray, frame: ObjectFrame) -> np.ndarray:
    """(N, 3) cloud-frame points -> (N, 2) coordinates in the principal plane (first two axes)."""
    return (points - frame.centroid) @ frame.axes[:2].T


def extract_outline(points: np.ndarray, frame: ObjectFrame, *, hull: str = "concave",
                    concave_ratio: float = 0.1, snap_radius: float | None = None) -> Outline:
    """Outline of ``points`` : (N, 3) float64, metres, seen along the principal plane's normal.

    hull : "concave" uses ``shapely.concave_hull(ratio=concave_ratio)``; "convex" the convex hull.
    snap_radius : metres; see the module docstring. Default: a quarter of the median spacing of
        consecutive outline vertices.
    """
    uv = project_to_plane(points, frame)
    # the hull needs each 2D spot once (stacked points project onto one another)
    mp = shapely.multipoints(_unique_rows(uv))
    poly = None
    if hull == "concave":
        try:
            poly = shapely.concave_hull(mp, ratio=concave_ratio, allow_holes=False)
        except shapely.errors.GEOSException:
            poly = None  # GEOS failed on a degenerate triangulation: use the convex hull
    if poly is None:
        poly = shapely.convex_hull(mp)
    if not isinstance(poly, shapely.Polygon) or poly.is_empty or poly.area <= 0:
        raise InvalidCloud(
            f"degenerate shape: the projected points span no area (hull is {poly.geom_type})"
        )
    poly = shapely.geometry.polygon.orient(poly, sign=1.0)
    ring = np.asarray(poly.exterior.coords)[:-1]
    start = int(np.argmax(ring[:, 0]))
    ring = np.roll(ring, -start, axis=0)
    # Map every vertex back to the cloud point it came from (exact match in the plane).
    tree = cKDTree(uv)
    dist, idx = tree.query(ring, k=1)
    scale = max(float(np.ptp(uv, axis=0).max()), LENGTH_TOL)
    if np.any(dist > SAME_POINT_TOL * scale):
        raise AssertionError("hull vertex is not an input point")  # internal invariant
    if snap_radius is None:
        spacing = np.linalg.norm(np.roll(ring, -1, axis=0) - ring, axis=1)
        snap_radius = 0.25 * median(spacing)
    depth = np.abs((points - frame.centroid) @ frame.axes[2])
    balls = tree.query_ball_point(uv[idx], r=snap_radius, return_sorted=False)     # (any order)
    idx = _snap(balls, idx, depth, LENGTH_TOL * scale)
    _, first = np.unique(idx, return_index=True)
    idx = idx[np.sort(first)]
    if len(idx) < MIN_OUTLINE_VERTICES:
        raise InvalidCloud(f"degenerate shape: the outline has only {len(idx)} distinct vertices")
    return Outline(index=idx.astype(np.int64), points=points[idx], plane_coords=uv[idx], hull=hull)


def _unique_rows(uv: np.ndarray) -> np.ndarray:
    """np.unique(uv, axis=0) for (n, 2) floats: the distinct rows, sorted by the first column,
    then the second (a lexsort: np.unique sorts the rows as records, 3x slower)."""
    rows = uv[np.lexsort((uv[:, 1], uv[:, 0]))]
    keep = np.ones(len(rows), dtype=bool)
    keep[1:] = (rows[1:] != rows[:-1]).any(axis=1)
    return rows[keep]


def _snap(balls: list, idx: np.ndarray, depth: np.ndarray, tol: float) -> np.ndarray:
    """(n,) the point each hull vertex stands for: among the points in its ball (``balls`` the
    k-d tree's lists of indices, each vertex ``idx`` its own point's ball) those within ``tol``
    of the smallest ``depth``; the vertex's own point when it is one of them, else the lowest
    index."""
    n = len(idx)
    sizes = np.fromiter(map(len, balls), dtype=np.int64, count=n)
    near = np.concatenate([np.fromiter(itertools.chain.from_iterable(balls), dtype=np.int64,
                                       count=int(sizes.sum())), idx])
    owner = np.concatenate([np.repeat(np.arange(n), sizes), np.arange(n)])
    order = np.argsort(owner, kind="stable")
    near, owner = near[order], owner[order]
    starts = np.searchsorted(owner, np.arange(n))
    lowest = np.minimum.reduceat(depth[near], starts)
    best = depth[near] <= lowest[owner] + tol
    own = np.zeros(n, dtype=bool)
    own[owner[best & (near == idx[owner])]] = True
    first = np.minimum.reduceat(np.where(best, near, np.iinfo(np.int64).max), starts)
    return np.where(own, idx, first).astype(np.int64)


def min_outline_width(plane_coords: np.ndarray) -> float:
    """The outline's smallest caliper width, metres: the narrowest strip holding the whole outline.

    This is the smallest opening a gripper closing in the principal plane would need to span the
    object somewhere; computed on the convex hull (rotating calipers: the minimum over hull edges
    of the farthest vertex from the edge's line).
    """
    hull = shapely.convex_hull(shapely.MultiPoint(plane_coords))
    if not isinstance(hull, shapely.Polygon):
        return 0.0
    ring = np.asarray(hull.exterior.coords)
    edges = np.diff(ring, axis=0)
    lengths = np.linalg.norm(edges, axis=1)
    ok = lengths > 0
    normals = np.stack([-edges[ok, 1], edges[ok, 0]], axis=1) / lengths[ok, None]
    dists = np.abs(np.einsum("ekd,ed->ek", ring[None, :-1, :] - ring[:-1][ok][:, None, :], normals))
    return float(dists.max(axis=1).min())
