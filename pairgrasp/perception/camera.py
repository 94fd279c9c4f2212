"""The depth camera: intrinsics, the eye-to-hand extrinsic, and depth image -> point cloud.

Camera frame: OpenCV (x right, y down, z forward along the optical axis), metres. The extrinsic
is ``T_world_camera`` (camera coordinates -> world coordinates), the eye-to-hand calibration.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._common import RIGID_TOL
from ..errors import CameraError, CloudFileError

DEPTH_IMAGE_SUFFIXES = (".png", ".npy")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics. fx, fy, cx, cy : pixels; width, height : pixels;
    depth_scale : depth units per metre (1000 for a 16-bit PNG in millimetres)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    depth_scale: float = 1000.0

    def __post_init__(self):
        for name in ("fx", "fy", "depth_scale"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise CameraError(f"intrinsics: {name} must be a positive number, got {v!r}")
        for name in ("cx", "cy"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise CameraError(f"intrinsics: {name} must be a finite number, got {v!r}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                raise CameraError(f"intrinsics: {name} must be a positive integer, got {v!r}")

    @property
    def matrix(self) -> np.ndarray:
        """K, (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": self.width,
                "height": self.height, "depth_scale": self.depth_scale}


KINECT_V1 = Intrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480,
                       depth_scale=1000.0)


def _read_json(path: Path, what: str) -> dict:
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise CameraError(f"{what} file not found: {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CameraError(f"{what} file {path} is not readable JSON: {exc}") from None
    if not isinstance(data, dict):
        raise CameraError(f"{what} file {path} must hold a JSON object")
    return data


def load_intrinsics(path: str | Path) -> Intrinsics:
    """Read fx, fy, cx, cy, width, height, depth_scale from a JSON file (other keys are ignored)."""
    data = _read_json(Path(path), "intrinsics")
    missing = [k for k in ("fx", "fy", "cx", "cy", "width", "height", "depth_scale") if k not in data]
    if missing:
        raise CameraError(f"intrinsics file {path} lacks {', '.join(missing)}")
    try:
        return Intrinsics(fx=_as_float(data["fx"], "fx"), fy=_as_float(data["fy"], "fy"),
                          cx=_as_float(data["cx"], "cx"), cy=_as_float(data["cy"], "cy"),
                          width=_as_int(data["width"], "width"),
                          height=_as_int(data["height"], "height"),
                          depth_scale=_as_float(data["depth_scale"], "depth_scale"))
    except CameraError as exc:
        raise CameraError(f"intrinsics file {path}: {str(exc).removeprefix('intrinsics: ')}") from None


def _as_float(v, name) -> float:
    """A JSON number (not a boolean, not a string) as a float."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise CameraError(f"intrinsics: {name} must be a number, got {v!r}")
    return float(v)


def _as_int(v, name):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) \
            or float(v) != int(v):
        raise CameraError(f"intrinsics: {name} must be an integer, got {v!r}")
    return int(v)


def check_rigid_transform(T, *, what: str = "extrinsic", tol: float = RIGID_TOL) -> np.ndarray:
    """Validate a 4x4 rigid transform (rotation orthonormal with det +1, last row 0 0 0 1) and
    return it as a float64 array."""
    try:
        T = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError):
        raise CameraError(f"{what} must be a 4x4 matrix of numbers") from None
    if T.shape != (4, 4):
        raise CameraError(f"{what} must be a 4x4 matrix, got shape {T.shape}")
    if not np.isfinite(T).all():
        raise CameraError(f"{what} holds NaN or inf")
    if not np.allclose(T[3], [0, 0, 0, 1], atol=tol):
        raise CameraError(f"{what} is not a rigid transform: last row is {T[3].tolist()}, expected [0, 0, 0, 1]")
    R = T[:3, :3]
    err = float(np.abs(R.T @ R - np.eye(3)).max())
    if err > 1e3 * tol or np.linalg.det(R) < 0:
        raise CameraError(
            f"{what} is not a rigid transform: its rotation part is not orthonormal with det +1 "
            f"(max |R^T R - I| = {err:.2g}, det = {np.linalg.det(R):.3g})")
    return T


def load_extrinsic(path: str | Path) -> np.ndarray:
    """T_world_camera from a .npy (4x4) or a JSON file holding it under ``T_world_camera``."""
    path = Path(path)
    if path.suffix.lower() == ".npy":
        if not path.exists():
            raise CameraError(f"extrinsic file not found: {path}")
        try:
            T = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise CameraError(f"cannot read the extrinsic {path}: {exc}") from None
    else:
        data = _read_json(path, "extrinsic")
        if "T_world_camera" not in data:
            raise CameraError(f"extrinsic file {path} has no key T_world_camera")
        T = data["T_world_camera"]
    return check_rigid_transform(T, what=f"extrinsic {path.name}")


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to (N, 3) points."""
    return points @ T[:3, :3].T + T[:3, 3]


def load_depth(path: str | Path, intrinsics: Intrinsics) -> np.ndarray:
    """A depth image in metres, (H, W) float64, NaN where there is no reading.

    ``.png``: 16-bit, depth units (1/depth_scale m), 0 = no reading. ``.npy``: float metres (NaN or
    <= 0 = no reading) or integer depth units like the PNG.
    """
    path = Path(path)
    if not path.exists():
        raise CloudFileError(f"depth image not found: {path}")
    if path.stat().st_size == 0:
        raise CloudFileError(f"depth image is empty: {path}")
    if path.suffix.lower() == ".png":
        from .._common import o3d
        from .headers import check_png

        check_png(path)            # a truncated PNG decodes to part of an image, silently
        img = np.asarray(o3d.io.read_image(str(path)))
        if img.size == 0:
            raise CloudFileError(f"cannot read {path} as a PNG image")
        if img.ndim != 2 or img.dtype != np.uint16:
            raise CloudFileError(f"{path} must be a single-channel 16-bit PNG, got "
                                 f"{img.dtype} with shape {img.shape}")
        depth = img.astype(np.float64) / intrinsics.depth_scale
        depth[img == 0] = np.nan
    else:
        try:
            arr = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise CloudFileError(f"cannot read {path} as a .npy array: {exc}") from None
        if arr.ndim != 2:
            raise CloudFileError(f"a depth .npy must be (H, W), got shape {arr.shape}")
        if np.issubdtype(arr.dtype, np.integer):
            depth = arr.astype(np.float64) / intrinsics.depth_scale
        else:
            depth = arr.astype(np.float64)
        depth[~(depth > 0)] = np.nan
    check_depth(depth, intrinsics, what=str(path))
    return depth


def check_depth(depth: np.ndarray, intrinsics: Intrinsics, *, what: str = "depth image") -> None:
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise CameraError(f"{what} is {depth.shape[1]}x{depth.shape[0]} pixels but the intrinsics "
                          f"say {intrinsics.width}x{intrinsics.height}")
    if not np.isfinite(depth).any():
        raise CameraError(f"{what} has no valid depth reading (all zero or NaN)")


def depth_to_valid_points(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Back-project only the pixels with a reading -> (M, 3) camera-frame points, row-major order
    (the same rows as :func:`depth_to_points` without its NaN rows)."""
    v, u = np.nonzero(np.isfinite(depth) & (depth > 0))
    z = depth[v, u]
    x = (u - intrinsics.cx) * (z / intrinsics.fx)
    y = (v - intrinsics.cy) * (z / intrinsics.fy)
    return np.stack([x, y, z], axis=1)


def depth_to_points(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Back-project a depth image (H, W) metres into camera-frame points (H*W, 3), row-major.

    Pixel (u, v) with depth z: x = (u - cx) z / fx, y = (v - cy) z / fy. Pixels without a reading
    give NaN rows (an organised cloud)."""
    h, w = depth.shape
    u = np.arange(w, dtype=np.float64)
    v = np.arange(h, dtype=np.float64)
    x = (u[None, :] - intrinsics.cx) / intrinsics.fx * depth
    y = (v[:, None] - intrinsics.cy) / intrinsics.fy * depth
    return np.stack([x, y, depth], axis=-1).reshape(-1, 3)


def save_depth_png(path: str | Path, depth: np.ndarray, intrinsics: Intrinsics) -> None:
    """Write metres (NaN = no reading) as a 16-bit PNG in depth units."""
    from .._common import o3d

    units = np.round(np.nan_to_num(depth, nan=0.0) * intrinsics.depth_scale)
    img = np.clip(units, 0, 65535).astype(np.uint16)
    if not o3d.io.write_image(str(path), o3d.geometry.Image(img)):
        raise CloudFileError(f"cannot write {path}")
