"""Boundary normals by PCA of a neighbourhood (eq. 3).

For each point the covariance C = (1/k) sum (Pi - P_mean)(Pi - P_mean)^T of its k nearest
neighbours is decomposed; the eigenvector of the smallest eigenvalue is the normal. The sign is
irrelevant to the scores (eq. 4 uses |cos|); normals are returned with unit length and oriented
outward: their in-plane part agrees with the outline polygon's outward side at that vertex (which,
unlike "away from the centroid", is also right in concave parts of the outline).

Two sources:

- ``"cloud"`` (default): the normals of the *full object cloud* (Open3D's ``estimate_normals``
  with a k-nearest-neighbour search, which is exactly eq. 3), read at the boundary points. This is
  what the paper does: the normal is a property of the surface where the finger touches, and the
  surface's normal at a silhouette point lies in the principal plane for a smooth object, so the
  3D normal and the outline agree there while using many more points (less noise) than the outline.
- ``"outline"``: PCA of the k nearest outline vertices within the principal plane (2D), lifted
  back to 3D. Useful for thin or sparse clouds, whose surface normals are unreliable, and for
  outlines that come from somewhere other than a surface scan.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .boundary import Outline
from .frame import ObjectFrame


def cloud_normals(points: np.ndarray, *, k: int = 20) -> np.ndarray:
    """PCA normals of every point of ``points`` : (N, 3) float64, metres -> (N, 3) unit vectors."""
    from .._common import o3d, to_pcd

    pcd = to_pcd(points - points.mean(axis=0))     # centred: precision far from the origin
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=int(min(k, len(points)))))
    return np.asarray(pcd.normals, dtype=np.float64).copy()


def outline_normals(outline: Outline, frame: ObjectFrame, *, k: int = 5) -> np.ndarray:
    """In-plane PCA normals of the outline vertices -> (n, 3) unit vectors, cloud frame."""
    uv = outline.plane_coords
    kk = int(min(k, len(uv)))
    _, nbr = cKDTree(uv).query(uv, k=kk)
    nb = uv[nbr]  # (n, k, 2)
    centred = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred) / kk
    _, evecs = np.linalg.eigh(cov)
    n2 = evecs[:, :, 0]  # eigenvector of the smallest eigenvalue, (n, 2)
    return n2 @ frame.axes[:2]


def boundary_normals(points: np.ndarray, outline: Outline, frame: ObjectFrame, *,
                     source: str = "cloud", k: int = 20, outline_k: int = 5,
                     point_normals: np.ndarray | None = None) -> np.ndarray:
    """Normals at the boundary points : (n, 3) unit, cloud frame, pointing out of the outline.
    point_normals : the cloud's normals (cloud_normals) when already computed."""
    if source == "cloud":
        every = cloud_normals(points, k=k) if point_normals is None else point_normals
        normals = every[outline.index].copy()
    else:
        normals = outline_normals(outline, frame, k=outline_k)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    inward = np.einsum("ij,ij->i", normals, outline_outward(outline, frame)) < 0
    normals[inward] *= -1.0
    return normals


def outline_outward(outline: Outline, frame: ObjectFrame) -> np.ndarray:
    """(n, 3) unit in-plane directions pointing out of the (counter-clockwise) outline polygon at
    each vertex: the right-hand perpendicular of the tangent (next vertex - previous vertex)."""
    uv = outline.plane_coords
    return _right_of(np.roll(uv, -1, axis=0) - np.roll(uv, 1, axis=0)) @ frame.axes[:2]


def _right_of(t: np.ndarray) -> np.ndarray:
    """(n, 2) unit: the right-hand perpendiculars of in-plane directions ``t`` (n, 2), outward
    for a counter-clockwise outline walked along ``t``."""
    n = np.stack([t[:, 1], -t[:, 0]], axis=1)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def side_normals(outline: Outline, frame: ObjectFrame, span: float) -> np.ndarray:
    """(n, 2, 3) unit, in-plane, cloud frame: at each outline vertex the outward normals of the
    outline's chords to the first vertices ``span`` (m) of its ring behind it and ahead of it
    (at most a quarter of the ring). A pad ``2 span`` wide centred on the vertex rests on the
    outline there: where it runs straight on one side (a box's side beside a corner), one of
    the two lies square to it, whatever the point normal at the corner says."""
    uv = outline.plane_coords
    out2 = np.zeros((len(uv), 2, 2))
    for ring in outline.rings():
        p = uv[ring]
        m = len(p)
        if m < 3:
            continue
        arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1))]
        reach = min(span, arc[-1] / 4)
        s3 = np.concatenate([arc[:-1] - arc[-1], arc[:-1], arc[:-1] + arc[-1]])
        p3 = np.concatenate([p, p, p])
        at = np.arange(m, 2 * m)
        ahead = np.searchsorted(s3, s3[at] + reach)
        behind = np.searchsorted(s3, s3[at] - reach, side="right") - 1
        for side, t in enumerate((p - p3[behind], p3[ahead] - p)):     # along the ring (CCW)
            out2[ring, side] = _right_of(t)
    return out2 @ frame.axes[:2]
