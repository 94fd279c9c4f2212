"""Touching objects told apart: locally convex connected patches (after LCCP, Stein et al., CVPR
2014, simplified).

Objects in contact come out of Euclidean clustering as one cluster. Where two objects meet, the
visible surface folds inward (a concave crease: the floor of one against the wall of the other);
a single object's own edges fold outward (convex). The cluster's points are grouped into small
patches (the points of one voxel of ``patch_size`` whose normals fall in one of NORMAL_BINS directions, so
that no patch straddles a crease), each with a centroid and a normal (the mean of Open3D's
PCA point normals, turned toward the camera). Neighbouring patches (points of both within
``link`` metres) are joined when their connection is convex, or concave by less than
``concavity_tolerance`` (noise, gently curved faces). The connected components of that graph
(SciPy) are the segments; a segment smaller than ``min_size`` points is merged into the
neighbour it shares the most links with, so that small concave details (a handle's root, a
ridge) do not become objects of their own.

The convexity test of two patches a, b with centroids c_a, c_b and unit normals n_a, n_b:
the connection is convex when (n_a - n_b) . (c_a - c_b) > 0 (the normals open away from each
other); otherwise it is flat or concave, and joins only when both its bend (the angle between
n_a and n_b) and its step (the angle of c_a - c_b out of either patch's tangent plane) are
within the tolerance: two parallel faces a few millimetres apart are two objects. A convex
connection must also pass LCCP's sanity criterion (``_sane``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .._common import fibonacci_sphere, hull_candidates, plane_basis, to_pcd


NORMAL_BINS = 40                      # directions about 35 degrees apart
MIN_PATCH = 5                         # points: a patch whose normal can be trusted
SAME_OBJECT_LINKS = 0.5               # point links per point of the smaller part: one object
FIT_LINKS = 0.25                      # ... or this many, when the two together fit the gripper
_DIRECTIONS = fibonacci_sphere(NORMAL_BINS)


def point_normals(points: np.ndarray, camera_position: np.ndarray, *, radius: float) -> np.ndarray:
    """(N, 3) unit PCA normals (Open3D, within ``radius`` metres, at most 30 neighbours), each
    turned toward the camera at ``camera_position`` (3,)."""
    from .._common import o3d

    pcd = to_pcd(points)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=30))
    n = np.asarray(pcd.normals).copy()
    flip = np.einsum("ij,ij->i", n, np.asarray(camera_position, dtype=float) - points) < 0
    n[flip] *= -1.0
    return n


@dataclass(frozen=True)
class Segmenting:
    """How a cluster is cut into convex segments: ``patch_size`` (m) the patches' voxel edge,
    ``concavity_tolerance`` (rad) the largest concave bend still inside one object, ``min_size``
    (points) the smallest segment kept apart."""

    patch_size: float = 0.012
    concavity_tolerance: float = float(np.radians(15.0))
    min_size: int = 40


def convex_segments(points: np.ndarray, camera_position: np.ndarray, *,
                    how: Segmenting = Segmenting(), link: float | None = None,
                    normal_radius: float | None = None, normals: np.ndarray | None = None,
                    pairs: np.ndarray | None = None) -> np.ndarray:
    """Segment labels (N,) int64, 0..S-1 (largest segment first), of one cluster's points.

    points : (N, 3) float64, metres, scene frame; camera_position : (3,) the same frame.
    how : the patches' size, the concavity tolerance and the smallest segment (Segmenting);
    link : how close points of two patches must come for the patches to be neighbours (default
    0.6 patch_size); normal_radius : the point normals' neighbourhood (default link; ``normals``
    (N, 3): given instead; ``pairs`` (P, 2): the point pairs within ``link``, given instead of
    searched).
    """
    patch_size, concavity_tolerance, min_size = how.patch_size, how.concavity_tolerance, how.min_size
    n = len(points)
    if n < 2 * min_size:
        return np.zeros(n, dtype=np.int64)
    link = 0.6 * patch_size if link is None else link
    if normals is None:
        normals = point_normals(points, camera_position, radius=normal_radius or link)
    # a patch: the points of one voxel whose normals point the same way (one of NORMAL_BINS
    # directions), so that no patch straddles the crease where two objects meet
    keys = np.floor((points - points.min(axis=0)) / patch_size).astype(np.int64)
    bins = np.argmax(normals @ _DIRECTIONS.T, axis=1)
    # one int64 per (voxel, bin), ordered as the rows would be (mixed radix): np.unique of a 1-D
    # array is many times faster than of rows
    span = keys.max(axis=0) + 1
    code = ((keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]) * NORMAL_BINS + bins
    _, patch = np.unique(code, return_inverse=True)
    patch = patch.ravel()
    # patches of a few points have unreliable normals and would bridge objects: their points
    # join the patch of their nearest point in a patch of at least MIN_PATCH points
    sizes = np.bincount(patch)
    big = sizes[patch] >= MIN_PATCH
    if not big.any():
        return np.zeros(n, dtype=np.int64)
    if not big.all():
        _, near = cKDTree(points[big]).query(points[~big], k=1)
        patch[~big] = patch[big][near]
    _, patch = np.unique(patch, return_inverse=True)
    patch = patch.ravel()
    m = int(patch.max()) + 1
    count = np.bincount(patch, minlength=m).astype(float)
    centroid = np.stack([np.bincount(patch, points[:, k], m) for k in range(3)], axis=1) / count[:, None]
    normal = np.stack([np.bincount(patch, normals[:, k] * big, m) for k in range(3)], axis=1)
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    # neighbouring patches: some point of one within ``link`` of some point of the other
    if pairs is None:
        pairs = cKDTree(points).query_pairs(link, output_type="ndarray")
    a, b = patch[pairs[:, 0]], patch[pairs[:, 1]]
    keep = a != b
    a, b = np.minimum(a[keep], b[keep]), np.maximum(a[keep], b[keep])
    code, links = np.unique(a * m + b, return_counts=True)
    edges = np.stack([code // m, code % m], axis=1)
    if len(edges) == 0:
        return np.zeros(n, dtype=np.int64)
    na, nb = normal[edges[:, 0]], normal[edges[:, 1]]
    d = centroid[edges[:, 0]] - centroid[edges[:, 1]]
    convex = np.einsum("ij,ij->i", na - nb, d) > 0
    bend = np.arccos(np.clip(np.einsum("ij,ij->i", na, nb), -1.0, 1.0))
    # a flat or concave connection is one surface only when it also does not step out of the
    # patches' tangent planes (two parallel faces a few millimetres apart are two objects)
    du = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    step = np.maximum(np.abs(np.einsum("ij,ij->i", na, du)), np.abs(np.einsum("ij,ij->i", nb, du)))
    joined = (convex & _sane(na, nb, du, bend)) | (
        (bend <= concavity_tolerance) & (step <= np.sin(concavity_tolerance)))
    e = edges[joined]
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(m, m))
    _, seg_of_patch = connected_components(graph, directed=False)
    seg_of_patch = _merge_small(seg_of_patch, edges, links, count, min_size)
    labels = seg_of_patch[patch]
    # 0..S-1, largest first
    uniq, inv, sizes = np.unique(labels, return_inverse=True, return_counts=True)
    rank = np.empty(len(uniq), dtype=np.int64)
    rank[np.argsort(-sizes, kind="stable")] = np.arange(len(uniq))
    return rank[inv.ravel()]


def _sane(na: np.ndarray, nb: np.ndarray, du: np.ndarray, bend: np.ndarray) -> np.ndarray:
    """LCCP's sanity criterion: a convex connection whose direction ``du`` runs nearly along the
    line where the two patches' planes meet (n_a x n_b) is singular (two surfaces that only touch
    at a corner, as where a box's front face passes under another box's top) and is no link.
    The allowed angle to that line grows with the bend: 60 deg / (1 + exp(-0.25 (bend - 25 deg)))."""
    s = np.cross(na, nb)
    s_norm = np.linalg.norm(s, axis=1)
    cos = np.abs(np.einsum("ij,ij->i", s, du)) / np.maximum(s_norm, 1e-12)
    theta = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))     # 0..90: angle between du and the line
    limit = 60.0 / (1.0 + np.exp(-0.25 * (np.degrees(bend) - 25.0)))
    return (s_norm < 1e-6) | (theta >= limit)


def _merge_small(seg: np.ndarray, edges: np.ndarray, links: np.ndarray, count: np.ndarray,
                 min_size: int) -> np.ndarray:
    """Merge every segment (of patches) smaller than min_size points into the neighbouring
    segment it shares the most point links with, smallest first, until none is left that has a
    neighbour."""
    seg = seg.copy()
    while True:
        sizes = np.bincount(seg, weights=count)
        small = [s for s in np.argsort(sizes, kind="stable") if 0 < sizes[s] < min_size]
        merged = False
        for s in small:
            sa, sb = seg[edges[:, 0]], seg[edges[:, 1]]
            touch = (sa == s) ^ (sb == s)
            if not touch.any():
                continue
            other = np.where(sa[touch] == s, sb[touch], sa[touch])
            strength = np.bincount(other, weights=links[touch])
            seg[seg == s] = int(np.argmax(strength))
            merged = True
            break
        if not merged:
            return seg


def footprint_width(points: np.ndarray, up: np.ndarray) -> float:
    """The smallest width (metres) of the points' footprint on the plane normal to ``up`` (3,):
    rotating calipers on the convex hull of the projected points."""
    from scipy.spatial import ConvexHull, QhullError

    a, b = plane_basis(up)
    uv = hull_candidates(np.column_stack([points @ a, points @ b]))
    try:
        hull = uv[ConvexHull(uv).vertices]
    except (QhullError, ValueError):
        return 0.0
    edge = np.roll(hull, -1, axis=0) - hull
    normal = np.column_stack([-edge[:, 1], edge[:, 0]])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    depth = np.einsum("ekd,ed->ek", hull[None, :, :] - hull[:, None, :], normal)  # (edge, vertex)
    return float(np.abs(depth).max(axis=1).min())


def split_touching(points: np.ndarray, clusters: list[np.ndarray], camera_position: np.ndarray,
                   up: np.ndarray | None, *, max_width: float, how: Segmenting,
                   min_part: int = 0):
    """Objects from Euclidean clusters. Each cluster is cut into its convex segments, and
    neighbouring segments are merged back (``_merge_parts``) unless they meet along a short
    boundary (or a fairly short one while together too wide for the gripper, ``max_width``): touching
    objects come apart, and an object with concave details is not cut into pieces. Every
    object keeps the segment label of each of its points, so that a grasp's two contacts can be
    kept on one segment.

    points : (N, 3) the clusters' cloud; clusters : index arrays into it; up : the support
    plane's normal (3,), or None (then nothing is split); how : the convex segments' settings
    (Segmenting). min_part : points; a part cut from a
    cluster that is smaller joins the neighbouring part it shares the most point links with
    (``_absorb_small``): mostly a piece of one object that an occluder or a crease cut off. Its
    points keep their segment labels, so that no grasp closes across the two. Returns (objects,
    labels, parents, n_split): index arrays, (len(object),) int labels, the cluster each object
    came from, and how many clusters were split.
    """
    objects, labels, parents, n_split = [], [], [], 0
    link = 0.6 * how.patch_size
    for c, idx in enumerate(clusters):
        pts = points[idx]
        normals = point_normals(pts, camera_position, radius=link)
        pairs = cKDTree(pts).query_pairs(link, output_type="ndarray")    # one search for both
        lab = convex_segments(pts, camera_position, how=how, normals=normals, pairs=pairs)
        if up is None or lab.max() == 0 or footprint_width(pts, up) <= max_width:
            # one object, or one a gripper can take whole: kept whole; its parts joined by a dense
            # boundary are one, and a grasp's contacts stay on one of the rest
            if lab.max() > 0:
                lab = _relabel(lab, _merge_parts(pairs, lab, lambda members: False))
            objects.append(idx)
            labels.append(lab)
            parents.append(c)
            continue

        def fits(members, pts=pts, lab=lab):
            return footprint_width(pts[np.isin(lab, members)], up) <= max_width

        groups = _absorb_small(_merge_parts(pairs, lab, fits), pairs, lab, min_part)
        n_split += len(groups) > 1
        for members in sorted(groups, key=lambda g: -int(np.isin(lab, g).sum())):
            keep = np.isin(lab, members)
            objects.append(idx[keep])
            labels.append(lab[keep])
            parents.append(c)
    return objects, labels, parents, n_split


def _absorb_small(groups: list[list[int]], pairs: np.ndarray, lab: np.ndarray,
                  min_points: int) -> list[list[int]]:
    """``groups`` (lists of segment labels) with every group of fewer than ``min_points`` points
    merged into the neighbouring group it shares the most point links (``pairs``) with, smallest
    first, until none is left that has a neighbour (``_merge_small`` on the segments)."""
    group_of = np.empty(int(lab.max()) + 1, dtype=np.int64)
    for k, g in enumerate(groups):
        group_of[g] = k
    edges, links = _segment_links(pairs, lab)
    merged = _merge_small(group_of, edges.reshape(-1, 2), links,
                          np.bincount(lab, minlength=len(group_of)), min_points)
    return [np.flatnonzero(merged == g).tolist() for g in np.unique(merged)]


def _segment_links(pairs: np.ndarray, lab: np.ndarray):
    """The neighbouring segments' label pairs (E, 2), smaller label first, and how many of the
    point ``pairs`` (P, 2) link each (E,)."""
    a, b = lab[pairs[:, 0]], lab[pairs[:, 1]]
    cross = a != b
    return np.unique(np.stack([np.minimum(a[cross], b[cross]), np.maximum(a[cross], b[cross])],
                              axis=1), axis=0, return_counts=True)


def _relabel(lab: np.ndarray, groups: list[list[int]]) -> np.ndarray:
    """Labels 0..len(groups)-1: each segment label replaced by its group's index."""
    out = np.empty_like(lab)
    for g, members in enumerate(groups):
        out[np.isin(lab, members)] = g
    return out


def _merge_parts(pairs: np.ndarray, lab: np.ndarray, fits) -> list[list[int]]:
    """Groups of segment labels: start from one group per segment and merge neighbouring groups,
    the most strongly linked pair first, when their boundary is long and dense (at least
    SAME_OBJECT_LINKS point links, the (P, 2) ``pairs`` of neighbouring points, per point of the smaller
    group), or at least FIT_LINKS and the two together still ``fit`` the gripper. Parts of one
    object share a long, dense boundary; objects in contact touch along a short one. (Measured
    on simulated piles of pybullet_data objects: links per point across a boundary inside one
    object had a median of 0.55, between two objects 0.08, 90% of them below 0.4.)"""
    edges, counts = _segment_links(pairs, lab)
    links = {(int(s), int(t)): int(k) for (s, t), k in zip(edges.tolist(), counts.tolist())}
    size = {int(s): int(n) for s, n in zip(*np.unique(lab, return_counts=True))}
    group = {s: [s] for s in size}
    refused: set = set()
    while True:
        order = sorted(((k / min(size[s], size[t]), s, t) for (s, t), k in links.items()
                        if (s, t) not in refused), reverse=True)
        if not order:
            return list(group.values())
        strength, s, t = order[0]
        if strength < SAME_OBJECT_LINKS and not (strength >= FIT_LINKS and fits(group[s] + group[t])):
            refused.add((s, t))
            continue
        group[s], size[s] = group[s] + group[t], size[s] + size[t]
        del group[t], size[t]
        merged: dict = {}
        for (u, v), k in links.items():
            u, v = (s if u == t else u), (s if v == t else v)
            if u != v:
                key = (min(u, v), max(u, v))
                merged[key] = merged.get(key, 0) + k
        links = merged
        refused = {st for st in refused if st in links and s not in st}
