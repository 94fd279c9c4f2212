"""Helpers shared by the stages: the heavy libraries loaded on first use, the package logger, named
tolerances, and small array operations that several stages need (one definition each).

``from ._common import o3d`` imports Open3D the first time it is asked for (PEP 562), so that
modules which only mention it stay cheap to import; numba is imported only to compile the kernels
(kernels.py).
"""
from __future__ import annotations

import logging
import os

import numpy as np

log = logging.getLogger("pairgrasp")
log.addHandler(logging.NullHandler())

# Named tolerances (dimensionless unless a unit is given)
REL_TOL = 1e-6          # relative: a variance or length this small against the largest is zero
UNIT_TOL = 1e-6         # an axis shorter than this after orthogonalising is ill-conditioned
LENGTH_TOL = 1e-12      # metres: a length (or volume) this small is zero
SAME_POINT_TOL = 1e-9   # relative to an extent: points this close are the same point
RIGID_TOL = 1e-6        # how far a rotation may be from orthonormal


def __getattr__(name: str):
    if name == "o3d":
        return _open3d()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _open3d():
    """Import Open3D once, quietly, with an actionable message where its system library is missing.

    Open3D's package imports its plotly viewer (``open3d.visualization.draw_plotly``), and with it
    dash and plotly, unconditionally: about 0.2 s of every one-shot command, for a viewer pairgrasp
    never uses. When pairgrasp is the first to import Open3D, that one module is replaced by a
    stand-in whose functions say how to get the real one (import open3d before pairgrasp)."""
    import sys

    if "open3d" not in sys.modules and "open3d.visualization.draw_plotly" not in sys.modules:
        sys.modules["open3d.visualization.draw_plotly"] = _plotly_viewer_stand_in()
    try:
        import open3d as o3d
    except ImportError as exc:  # pragma: no cover - depends on the machine
        hint = ""
        if "libusb" in str(exc):
            hint = (" Open3D needs the system library libusb-1.0: on Debian/Ubuntu run "
                    "'apt-get install libusb-1.0-0' (or 'sh scripts/setup.sh', which does it).")
        raise ImportError(f"cannot import open3d: {exc}.{hint}") from exc
    if not getattr(o3d, "_pairgrasp_quiet", False):
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
        o3d._pairgrasp_quiet = True
    return o3d


def _plotly_viewer_stand_in():
    import types

    module = types.ModuleType("open3d.visualization.draw_plotly",
                              "pairgrasp did not load Open3D's plotly viewer (see _common._open3d)")

    def unavailable(*args, **kwargs):
        raise ImportError("Open3D's plotly viewer was not loaded because pairgrasp imported Open3D "
                          "first; import open3d before pairgrasp to use it")

    module.get_plotly_fig = module.draw_plotly = module.draw_plotly_server = unavailable
    return module


def _numba():
    """numba, with a threading layer that exists everywhere."""
    import numba

    if "NUMBA_THREADING_LAYER" not in os.environ:
        # 'workqueue' ships with numba itself; the default search tries TBB first and warns when
        # the installed TBB is too old.
        numba.config.THREADING_LAYER = "workqueue"
    return numba


def to_pcd(points, normals=None):
    """An Open3D PointCloud of (N, 3) points (and normals), as float64."""
    o3d = _open3d()
    # Open3D takes writeable C-ordered float64 only (a read-only input, e.g. np.load's, is copied)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(
        np.require(points, dtype=np.float64, requirements=["C", "W"])))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(
            np.require(normals, dtype=np.float64, requirements=["C", "W"]))
    return pcd


class one_thread:
    """Run Open3D on one thread inside the block: its parallel RANSAC loops interleave their random
    draws differently from run to run, so only one thread gives the same answer for the same seed."""

    def __enter__(self):
        o3d = _open3d()
        self._threads = o3d.utility.get_max_threads()
        o3d.utility.set_max_threads(1)

    def __exit__(self, *exc):
        _open3d().utility.set_max_threads(self._threads)
        return False


def median(x: np.ndarray) -> float:
    """np.median of a non-empty 1-D array without NaN, the same number, without its overhead
    (about 15 us a call, which dominates for the few hundred values of one pose's pads)."""
    n = len(x)
    k = (n - 1) // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    part = np.partition(x, [k, k + 1])
    return float((part[k] + part[k + 1]) / 2.0)


def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The dot products along the last axis (of length 3) of broadcastable ``a`` and ``b``: the
    numbers of np.sum(a * b, axis=-1) (the same products, summed in the same order) at half its
    cost for a few hundred rows."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def norm3(v: np.ndarray) -> np.ndarray:
    """np.linalg.norm(v, axis=-1) of (..., 3) ``v``, the same numbers (dot3)."""
    return np.sqrt(dot3(v, v))


def rows_all(mask: np.ndarray) -> np.ndarray:
    """mask.all(axis=1) of an (N, k) bool array, column by column: numpy's reduction along
    short rows is six times slower (5 ms on a 640x480 image's points)."""
    out = mask[:, 0].copy()
    for k in range(1, mask.shape[1]):
        out &= mask[:, k]
    return out


def finite_rows(points: np.ndarray) -> np.ndarray:
    """The rows of ``points`` (N, 3) with no NaN or inf, as float64 (M, 3): ``points`` itself (not a
    copy) when every row is finite."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    finite = np.isfinite(points)
    if finite.all():          # a depth image's points: no copy
        return points
    return points[rows_all(finite)]


def voxel_downsample(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """One point per occupied voxel (the mean of its points; Open3D's voxel grid); 0 = off.

    points : (N, 3) float64, metres. Returns (M, 3) float64, M <= N.
    """
    if voxel_size <= 0 or len(points) == 0:
        return points
    return np.asarray(to_pcd(points).voxel_down_sample(voxel_size).points)


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int, *, seed=0,
                   noise: float = 0.0) -> np.ndarray:
    """``n`` points spread uniformly over a triangle mesh's surface (area-weighted), plus
    isotropic Gaussian noise of standard deviation ``noise`` metres. Seeded.

    vertices : (V, 3) float, metres. faces : (F, 3) int. Returns (n, 3) float64.
    """
    rng = np.random.default_rng(seed)
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    pick = rng.choice(len(faces), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[pick]
    pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    if noise > 0:
        pts = pts + rng.normal(scale=noise, size=pts.shape)
    return pts


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of (..., 3) arrays: numpy's formula, without np.cross's per-call overhead (it
    dominates for the few vectors of one contact pair)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape == b.shape == (3,):      # two vectors: the same products in Python's floats
        (a0, a1, a2), (b0, b1, b2) = a.tolist(), b.tolist()
        return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def plane_up(plane) -> np.ndarray:
    """(3,) the unit normal of ``plane`` (a, b, c, d; any scale): up, for a support plane whose
    normal faces the camera."""
    n = np.asarray(plane, dtype=float)[:3]
    return n / np.linalg.norm(n)


def plane_heights(points: np.ndarray, plane) -> np.ndarray:
    """(N,) signed distances of ``points`` (N, 3) from ``plane`` (a, b, c, d; any scale), positive
    on the side its normal points to (above a support plane whose normal faces the camera)."""
    plane = np.asarray(plane, dtype=float)
    s = np.linalg.norm(plane[:3])
    return points @ (plane[:3] / s) + plane[3] / s


def plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) spanning the plane normal to ``normal`` (3,), with a x b along it."""
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    a = cross(n, _X if abs(n[0]) < 0.9 else _Y)
    a /= np.linalg.norm(a)
    return a, cross(n, a)


_X, _Y = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])


_OCTAGON = np.array([[np.cos(a), np.sin(a)] for a in np.arange(8) * np.pi / 4])


def hull_candidates(uv: np.ndarray) -> np.ndarray:
    """The (n, 2) points less those strictly inside the polygon of their extreme points in eight
    directions (Akl and Toussaint's throw-away step): every hull vertex is kept, so the convex
    hull is the same. Few points: all of them."""
    if len(uv) < 64:
        return uv
    corners = uv[np.argmax(uv @ _OCTAGON.T, axis=0)]           # counter-clockwise
    edges = np.roll(corners, -1, axis=0) - corners
    keep = np.linalg.norm(edges, axis=1) > 0
    corners, edges = corners[keep], edges[keep]
    if len(corners) < 3:
        return uv
    inward = np.column_stack([-edges[:, 1], edges[:, 0]])       # each edge's left normal
    depth = uv @ inward.T - np.einsum("ij,ij->i", corners, inward)   # (n, k): > 0 inside
    tol = 1e-9 * float(np.abs(edges).max()) * float(np.abs(uv).max() + 1.0)
    return uv[~rows_all(depth > tol)]


def cell_keys(coords: np.ndarray, cell: float) -> np.ndarray:
    """(N,) int64: one number per ``cell`` grid cell of ``coords`` (N, d), the same for the
    points of one cell (the cells counted from the lowest corner, row by row)."""
    key = np.floor(coords / cell).astype(np.int64)
    key -= key.min(axis=0)
    flat = key[:, 0]
    for k in range(1, key.shape[1]):
        flat = flat * (int(key[:, k].max()) + 1) + key[:, k]
    return flat


def plane_columns(points: np.ndarray, plane, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """The seen surface as columns standing on a support ``plane`` (a, b, c, d, its normal up):
    ``points`` (N, 3) binned on a ``cell`` grid of the plane, each cell's highest point taken.
    Returns (top (c,): the index of each cell's highest point, foot (c, 3): where it drops onto
    the plane, height (c,) >= 0: how high above the plane it lies), one row per occupied cell."""
    h = plane_heights(points, plane)
    up = plane_up(plane)
    foot = points - h[:, None] * up
    a, b = plane_basis(up)
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64), foot, h
    cells = cell_keys(np.column_stack([foot @ a, foot @ b]), cell)
    order = np.lexsort((h, cells))                      # by cell, within a cell highest last
    ordered = cells[order]
    top = order[np.r_[ordered[1:] != ordered[:-1], True]]
    return top, foot[top], np.clip(h[top], 0.0, None)


def fibonacci_sphere(n: int) -> np.ndarray:
    """n nearly evenly spread unit vectors (n, 3) (a Fibonacci lattice on the sphere)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5 ** 0.5) * k
    r = np.sqrt(1.0 - z ** 2)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def frame_from_axes(center: np.ndarray, closing: np.ndarray, approach: np.ndarray) -> np.ndarray:
    """Gripper poses (k, 4, 4): columns x = closing, y = z cross x, z = approach, origin = center.

    center, closing, approach : (3,) or (k, 3) float64 (broadcast against each other); closing
    and approach unit and orthogonal.
    """
    z = np.atleast_2d(approach)
    x = np.broadcast_to(closing, z.shape)
    T = np.zeros((len(z), 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = x, cross(z, x), z
    T[:, :3, 3] = center
    T[:, 3, 3] = 1.0
    return T


def write_atomic(path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path`` and rename it over ``path`` only when
    complete: a failed write never leaves half a file or destroys the earlier one, and a symlink
    at ``path`` is replaced, never written through. The file gets the permissions an ordinary
    new file would (the umask's)."""
    import os
    import tempfile
    from pathlib import Path

    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
