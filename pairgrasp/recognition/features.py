"""Model and view features for registration: outward PCA normals and FPFH at two scales."""
from __future__ import annotations

import numpy as np

from .._common import to_pcd

# FPFH at two scales, radii in voxels with their neighbour caps: the wide one (half a typical
# part's size) tells flat-faced parts apart and gives the better poses, the narrow one finds
# alignments the wide one misses on partial views (their far side is not in the view)
FPFH_SCALES = ((10.0, 300), (5.0, 100))


def features(points: np.ndarray, voxel_size: float, *, toward: np.ndarray,
             scales=range(len(FPFH_SCALES))):
    """(pcd with normals, [FPFH feature per FPFH_SCALES index in ``scales``]) of points already
    at the voxel resolution. Normals are PCA normals (radius 2.5 voxels) turned to agree with
    ``toward`` (N, 3): the outward side, so that FPFH, which depends on the normals' signs,
    describes the view and the model alike (the view's toward the camera, the model's out of
    its solid)."""
    from .._common import o3d

    pcd = to_pcd(points)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * voxel_size, max_nn=30))
    n = np.asarray(pcd.normals)
    n[np.einsum("ij,ij->i", n, toward) < 0] *= -1.0
    pcd.normals = o3d.utility.Vector3dVector(n)
    return pcd, [fpfh(pcd, voxel_size, k) for k in scales]


def fpfh(pcd, voxel_size: float, scale: int):
    """The FPFH feature of a cloud with normals at FPFH_SCALES[scale]."""
    from .._common import o3d

    r, nn = FPFH_SCALES[scale]
    return o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=r * voxel_size, max_nn=nn))


def diameter(points: np.ndarray) -> float:
    """The largest distance between two of the points (over their convex hull's vertices)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = points[ConvexHull(points).vertices]
    except (QhullError, ValueError):
        hull = points
    d = hull[:, None, :] - hull[None, :, :]
    return float(np.sqrt(np.einsum("ijk,ijk->ij", d, d).max()))


D2_BINS = np.linspace(0.0, 0.4, 41)   # m: distances of point pairs (longer ones in the last bin)
D2_PAIRS = 4000


def shape_distribution(points: np.ndarray, seed: int = 0) -> np.ndarray:
    """The D2 shape distribution (Osada et al. 2002): the histogram (40,) of the distances
    between D2_PAIRS random pairs of the points (seeded), over D2_BINS, normalised to sum 1. It
    describes the shape and the size at once, so a scaled look-alike differs."""
    rng = np.random.default_rng(seed)
    i = rng.integers(len(points), size=D2_PAIRS)
    j = rng.integers(len(points), size=D2_PAIRS)
    d = np.minimum(np.linalg.norm(points[i] - points[j], axis=1), D2_BINS[-1])
    h, _ = np.histogram(d, bins=D2_BINS)
    return h / max(h.sum(), 1)
