"""Import Open3D once, quietly, with an actionable message where its system library is missing."""
from __future__ import annotations

try:
    import open3d as o3d
except ImportError as exc:  # pragma: no cover - depends on the machine
    hint = ""
    if "libusb" in str(exc):
        hint = (" Open3D needs the system library libusb-1.0: on Debian/Ubuntu run "
                "'apt-get install libusb-1.0-0' (or 'make setup', which does it).")
    raise ImportError(f"cannot import open3d: {exc}.{hint}") from exc

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)

__all__ = ["o3d", "to_pcd", "one_thread"]


def to_pcd(points, normals=None):
    """An Open3D PointCloud of (N, 3) points (and normals), as float64."""
    import numpy as np

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.asarray(normals, dtype=np.float64))
    return pcd


class one_thread:
    """Run Open3D on one thread inside the block: its parallel RANSAC loops interleave their random
    draws differently from run to run, so only one thread gives the same answer for the same seed."""

    def __enter__(self):
        self._threads = o3d.utility.get_max_threads()
        o3d.utility.set_max_threads(1)

    def __exit__(self, *exc):
        o3d.utility.set_max_threads(self._threads)
        return False
