"""Reading point clouds from files, and validating point arrays once at the public boundary.

Formats: ``.ply`` and ``.pcd`` (read by Open3D), ``.xyz`` (ASCII ``x y z`` per line, read by
Open3D) and ``.npy`` (an (N, 3) array). Coordinates are metres, in whatever frame the file is in
(the "cloud" frame).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._common import rows_all
from ..errors import CloudFileError, InvalidCloud

CLOUD_SUFFIXES = (".ply", ".pcd", ".xyz", ".npy")
MAX_POINTS = 50_000_000      # a cloud file declaring more is refused before it is read


def load_npy(path: Path, what: str, *, mmap: bool = False) -> np.ndarray:
    """A .npy file's array of real numbers (integers or floats), never unpickled; a file that is
    not one (corrupt, pickled objects, booleans, complex numbers) is a CloudFileError naming
    what it holds (``what``: "cloud", "depth image")."""
    try:
        arr = np.load(path, mmap_mode="r" if mmap else None, allow_pickle=False)
    except ValueError as exc:
        if "pickle" in str(exc):     # numpy's message would advise loading it unsafely
            raise CloudFileError(f"cannot read {path} as a .npy array: it is not a .npy file at "
                                 "all, or holds pickled Python objects, which pairgrasp never "
                                 "loads") from None
        raise CloudFileError(f"cannot read {path} as a .npy array: {exc}") from None
    except Exception as exc:  # numpy raises several kinds for corrupt files
        raise CloudFileError(f"cannot read {path} as a .npy array: {exc}") from None
    if not isinstance(arr, np.ndarray) or arr.dtype == np.bool_ or \
            not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        kind = getattr(arr, "dtype", type(arr))
        raise CloudFileError(f"a {what} .npy must hold real numbers (floats in metres, or "
                             f"integer units), got {kind}")
    return arr


def load_cloud(path: str | Path, *, max_points: int = MAX_POINTS) -> np.ndarray:
    """Read a point cloud file; one declaring more than ``max_points`` points is refused before
    it is read.

    Returns
    -------
    points : (N, 3) float64, metres, the file's frame. Non-finite rows are kept (see
        :func:`finite_points`); an organised cloud's NaNs are normal camera output.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise CloudFileError(
            f"unknown cloud file extension {path.suffix or '(none)'!r} for {path}; "
            f"expected one of {', '.join(CLOUD_SUFFIXES)}"
        )
    if not path.exists():
        raise CloudFileError(f"cloud file not found: {path}")
    if not path.is_file():
        raise CloudFileError(f"not a file: {path}")
    if path.stat().st_size == 0:
        raise CloudFileError(f"cloud file is empty: {path}")
    if suffix == ".npy":
        arr = load_npy(path, "cloud", mmap=True)   # mapped: its size is checked before any data
        shape = arr.shape
        n = int(np.prod(shape[:-1])) if len(shape) > 1 else int(np.prod(shape))
        if n > max_points:
            raise CloudFileError(f"{path} holds {n} points, more than the limit of {max_points} "
                                 "(--max-points)")
        return as_points(arr, what=str(path))
    # the header is checked first: Open3D crashes on some malformed files and reads truncated
    # ones as whole (headers.py)
    from .headers import check_pcd, check_ply, check_xyz

    declared = {".ply": check_ply, ".pcd": check_pcd}.get(suffix, lambda p, m: None)(path, max_points)
    from .._common import o3d

    try:
        pcd = o3d.io.read_point_cloud(str(path), remove_nan_points=False, remove_infinite_points=False)
    except Exception as exc:
        raise CloudFileError(f"cannot read {path}: {exc}") from None
    points = np.asarray(pcd.points, dtype=np.float64)
    if len(points) == 0:
        raise CloudFileError(f"no points could be read from {path} (empty or not a valid {suffix} file)")
    if declared is not None and len(points) != declared:
        raise CloudFileError(f"{path} declares {declared} points but {len(points)} could be read")
    if suffix == ".xyz":
        check_xyz(path, len(points))
    return points.reshape(-1, 3).copy()


def save_cloud(path: str | Path, points: np.ndarray) -> None:
    """Write (N, 3) points to .ply/.pcd/.xyz (Open3D) or .npy."""
    path = Path(path)
    points = as_points(points, what="points")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        np.save(path, points)
        return
    if suffix not in CLOUD_SUFFIXES:
        raise CloudFileError(f"unknown cloud file extension {path.suffix!r}; expected one of {CLOUD_SUFFIXES}")
    from .._common import o3d, to_pcd

    pcd = to_pcd(points)
    if not o3d.io.write_point_cloud(str(path), pcd, write_ascii=suffix == ".xyz"):
        raise CloudFileError(f"cannot write {path}")


MAX_COORDINATE = 1e4     # m: farther from the frame's origin is no cell (and loses precision)
MIN_EXTENT = 1e-3        # m: a cloud smaller than this along every axis cannot be grasped


def as_points(arr, *, what: str = "points") -> np.ndarray:
    """Check that ``arr`` is (N, 3) real numbers within +-MAX_COORDINATE m and return it as a
    float64 array (NaNs allowed).

    An organised cloud of shape (H, W, 3) is flattened to (H*W, 3).
    """
    try:
        a = np.asarray(arr)
    except Exception:
        raise InvalidCloud(f"{what} is not an array of numbers") from None
    if a.dtype == object or not np.issubdtype(a.dtype, np.number) or \
            np.issubdtype(a.dtype, np.complexfloating):
        raise InvalidCloud(f"{what} must hold real numbers, got dtype {a.dtype}")
    if a.ndim == 3 and a.shape[-1] == 3:
        a = a.reshape(-1, 3)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InvalidCloud(f"{what} must have shape (N, 3), got {a.shape}")
    a = np.ascontiguousarray(a, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        far = np.isfinite(a) & (np.abs(a) > MAX_COORDINATE)   # NaN/inf rows are dropped later
    if far.any():
        raise InvalidCloud(f"{what} has coordinates beyond +-{MAX_COORDINATE:g} m (largest "
                           f"{float(np.abs(a[far]).max()):.3g}): give metres in a frame near the scene")
    return a


def check_extent(points: np.ndarray, *, what: str = "the cloud") -> None:
    """InvalidCloud when the finite ``points`` (M, 3) span less than MIN_EXTENT along every
    axis (a cloud in the wrong unit, or one point repeated)."""
    span = float(np.ptp(points, axis=0).max()) if len(points) else MIN_EXTENT
    if span < MIN_EXTENT:
        raise InvalidCloud(f"{what} spans only {span:.3g} m: too small for a gripper "
                           "(coordinates must be metres)")


SPACING_SAMPLE = 2000    # points whose nearest neighbours give a cloud's spacing
MILLIMETRES = "were the coordinates millimetres? they must be metres"   # the errors' unit hint


def sparse_hint(points: np.ndarray, tolerance: float) -> str:
    """'' or a note for an error message when the finite ``points`` (M, 3) lie a median farther
    apart than ``tolerance`` (m) from their nearest neighbour: no cluster can form, and a depth
    camera's cloud in millimetres looks like that (its points 1-3 units apart)."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 2:
        return ""
    probe = pts[:: max(1, len(pts) // SPACING_SAMPLE)]
    spacing = float(np.median(cKDTree(pts).query(probe, k=2)[0][:, 1]))
    if not spacing > tolerance:
        return ""
    return (f"; neighbouring points lie a median {spacing:.3g} m apart, farther than the "
            f"clustering distance {tolerance:g} m: {MILLIMETRES}")


@dataclass(frozen=True)
class FiniteCloud:
    """Points with the non-finite rows dropped.

    points : (M, 3) float64, metres. index : (M,) int64, each row's index in the input.
    n_dropped : int, rows that held NaN or inf.
    """

    points: np.ndarray
    index: np.ndarray
    n_dropped: int


def finite_points(points: np.ndarray) -> FiniteCloud:
    """Drop rows with NaN or inf coordinates, keeping a count and the original indices."""
    index = np.flatnonzero(rows_all(np.isfinite(points)))
    return FiniteCloud(points=points[index], index=index, n_dropped=int(len(points) - len(index)))
