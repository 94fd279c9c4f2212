"""The depth camera: intrinsics, the eye-to-hand extrinsic, and depth image -> point cloud.

Camera frame: OpenCV (x right, y down, z forward along the optical axis), metres. The extrinsic
is ``T_world_camera`` (camera coordinates -> world coordinates), the eye-to-hand calibration.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._common import RIGID_TOL
from ..errors import CameraError, CloudFileError
from ..kernels import kernel

DEPTH_IMAGE_SUFFIXES = (".png", ".npy")


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics. fx, fy, cx, cy : pixels; width, height : pixels;
    depth_scale : depth units per metre (1000 for a 16-bit PNG in millimetres).
    format : the file format they were read from (INTRINSICS_FORMATS, "pairgrasp" when built);
    depth_unit_given : False when neither the file nor the caller said what a depth unit is
    (then an integer depth image is refused: its unit would be a guess)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    depth_scale: float = 1000.0
    format: str = field(default="pairgrasp", compare=False)
    depth_unit_given: bool = field(default=True, compare=False)
    distortion: tuple = field(default=(), compare=False)    # the file's lens distortion (D)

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
        for name, v, size, side in (("cx", self.cx, self.width, "wide"),
                                    ("cy", self.cy, self.height, "high")):
            if not 0.0 <= v <= size:     # a principal point off the image: a wrong unit or file
                raise CameraError(f"intrinsics: the principal point's {name} = {v:g} px lies "
                                  f"outside the {size}-pixel {side} image")

    @property
    def matrix(self) -> np.ndarray:
        """K, (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": self.width,
                "height": self.height, "depth_scale": self.depth_scale}


KINECT_V1 = Intrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480,
                       depth_scale=1000.0)


# the intrinsics file formats read, each told by its keys (load_intrinsics)
INTRINSICS_FORMATS = {
    "pairgrasp": "pairgrasp's JSON: fx fy cx cy width height depth_scale (units per metre)",
    "realsense": "RealSense intrinsics JSON: fx fy ppx ppy width height, depth_scale in metres "
                 "per unit as RealSense writes it",
    "ros": "ROS sensor_msgs/CameraInfo (YAML or JSON): K (ROS 1) or k (ROS 2), width, height",
    "camera_calibration": "ROS camera_calibration YAML: camera_matrix (rows, cols, data), "
                          "image_width, image_height",
    "open3d": "Open3D PinholeCameraIntrinsic JSON: width, height, intrinsic_matrix (column-major)",
}
DEPTH_RANGE = (0.1, 10.0)   # m: a depth camera's median depth outside this is a unit mistake


def _read_mapping(path: Path, what: str) -> dict:
    """A JSON file, or YAML by its ending (.yaml, .yml), holding a mapping, as a dict."""
    path = Path(path)
    yaml_file = path.suffix.lower() in (".yaml", ".yml")
    kind = "YAML" if yaml_file else "JSON"
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise CameraError(f"{what} file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CameraError(f"{what} file {path} is not readable {kind}: {exc}") from None
    if yaml_file:
        import yaml

        try:
            # `rostopic echo` and `ros2 topic echo` end a message with a `---` line, and a
            # dump of several messages has one document each: the first is read
            data = next((d for d in yaml.safe_load_all(text) if d is not None), None)
        except yaml.YAMLError as exc:
            raise CameraError(f"{what} file {path} is not readable YAML: "
                              f"{str(exc).splitlines()[0]}") from None
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise CameraError(f"{what} file {path} is not readable JSON: {exc}") from None
    if not isinstance(data, dict):
        shape = "YAML mapping" if yaml_file else "JSON object"
        raise CameraError(f"{what} file {path} must hold a {shape}")
    return data


def _matrix3(values, name: str, *, column_major: bool = False) -> np.ndarray:
    """A 3x3 camera matrix from 9 numbers (row-major, or column-major as Open3D writes it)."""
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise CameraError(f"intrinsics: {name} must be 9 numbers, got {values!r}")
    flat = [v for row in values for v in (row if hasattr(row, "__iter__") else [row])]
    if len(flat) != 9:
        raise CameraError(f"intrinsics: {name} must be 9 numbers, got {len(flat)}")
    K = np.array([_as_float(v, name) for v in flat]).reshape(3, 3)
    return K.T if column_major else K


def intrinsics_format(data: dict) -> str:
    """Which of INTRINSICS_FORMATS a file's keys say it is ("" for none)."""
    if "intrinsic_matrix" in data:
        return "open3d"
    if "ppx" in data or "ppy" in data:
        return "realsense"
    if "camera_matrix" in data:
        return "camera_calibration"
    if "K" in data or "k" in data:
        return "ros"
    if "fx" in data:
        return "pairgrasp"
    return ""


def load_intrinsics(path: str | Path, *, depth_unit: float | None = None,
                    depth_scale: float | None = None) -> Intrinsics:
    """Read the intrinsics from a file in one of INTRINSICS_FORMATS (told by its keys; other keys
    are ignored). The depth unit: ``depth_unit`` metres per unit or ``depth_scale`` units per
    metre when given (one of them; they override the file), else the file's (pairgrasp: units
    per metre; RealSense: metres per unit); ROS and Open3D files have none."""
    path = Path(path)
    if depth_unit is not None and depth_scale is not None:
        raise CameraError("give the depth unit once: --depth-unit (metres per unit) or "
                          "--depth-scale (units per metre), not both")
    for name, v in (("depth_unit", depth_unit), ("depth_scale", depth_scale)):
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise CameraError(f"{name} must be a positive number, got {v!r}")
    data = _read_mapping(path, "intrinsics")
    fmt = intrinsics_format(data)
    if not fmt:
        raise CameraError(f"intrinsics file {path}: not a format pairgrasp reads (keys "
                          f"{', '.join(sorted(map(str, data))[:8]) or 'none'}); it reads "
                          + "; ".join(INTRINSICS_FORMATS.values()))
    need = {"pairgrasp": ("fx", "fy", "cx", "cy", "width", "height"),
            "realsense": ("fx", "fy", "ppx", "ppy", "width", "height"),
            "ros": ("width", "height"), "camera_calibration": ("camera_matrix", "image_width",
                                                               "image_height"),
            "open3d": ("intrinsic_matrix", "width", "height")}[fmt]
    missing = [k for k in need if k not in data]
    if missing:
        raise CameraError(f"intrinsics file {path} ({fmt}) lacks {', '.join(missing)}")
    try:
        if fmt == "pairgrasp":
            fx, fy, cx, cy = (_as_float(data[k], k) for k in ("fx", "fy", "cx", "cy"))
        elif fmt == "realsense":
            fx, fy, cx, cy = (_as_float(data[k], k) for k in ("fx", "fy", "ppx", "ppy"))
        else:
            if fmt == "ros":
                K = _matrix3(data["K"] if "K" in data else data["k"], "K")
            elif fmt == "camera_calibration":
                cm = data["camera_matrix"]
                K = _matrix3(cm.get("data") if isinstance(cm, dict) else cm, "camera_matrix")
            else:
                K = _matrix3(data["intrinsic_matrix"], "intrinsic_matrix", column_major=True)
            check_pinhole(K, {"ros": "K", "camera_calibration": "camera_matrix"}.get(
                fmt, "intrinsic_matrix"), column_major=fmt == "open3d")
            fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        w_key, h_key = ("image_width", "image_height") if fmt == "camera_calibration" else \
            ("width", "height")
        width, height = _as_int(data[w_key], w_key), _as_int(data[h_key], h_key)
        scale, given = 1000.0, True
        if depth_unit is not None:
            scale = 1.0 / float(depth_unit)
        elif depth_scale is not None:
            scale = float(depth_scale)
        elif fmt == "pairgrasp" and "depth_scale" in data:
            scale = _as_float(data["depth_scale"], "depth_scale")
        elif fmt == "realsense" and "depth_scale" in data:
            unit = _as_float(data["depth_scale"], "depth_scale")
            if not unit > 0:
                raise CameraError(f"intrinsics: depth_scale must be a positive number, got {unit!r}")
            scale = 1.0 / unit
        else:
            given = False
        return Intrinsics(fx=float(fx), fy=float(fy), cx=float(cx), cy=float(cy), width=width,
                          height=height, depth_scale=scale, format=fmt, depth_unit_given=given,
                          distortion=_distortion(data, fmt))
    except CameraError as exc:
        raise CameraError(f"intrinsics file {path} ({fmt}): "
                          f"{str(exc).removeprefix('intrinsics: ')}") from None


def _distortion(data: dict, fmt: str) -> tuple:
    """The lens distortion coefficients a file gives (ROS D / d, camera_calibration's
    distortion_coefficients, RealSense coeffs), as floats; () when none (or not numbers)."""
    raw = {"ros": data.get("D", data.get("d")), "realsense": data.get("coeffs"),
           "camera_calibration": data.get("distortion_coefficients")}.get(fmt)
    if isinstance(raw, dict):
        raw = raw.get("data")
    try:
        return tuple(float(v) for v in raw) if raw is not None else ()
    except (TypeError, ValueError):
        return ()


def distortion_warning(intrinsics: Intrinsics, what: str = "the intrinsics") -> str:
    """A warning when ``intrinsics`` carry non-zero lens distortion ("" otherwise): pairgrasp
    back-projects depth with the pinhole model alone, so the image must be the rectified one."""
    d = [v for v in intrinsics.distortion if math.isfinite(v)]
    if not any(abs(v) > 1e-9 for v in d):
        return ""
    return (f"{what} give lens distortion D = [{', '.join(f'{v:.3g}' for v in d)}]: pairgrasp "
            "back-projects with the pinhole model only, so plan a rectified depth image (ROS: "
            "image_rect_raw, whose camera_info has D all zero) or undistort it first")


def _shown(v) -> str:
    """A value for a message: a number of hundreds of digits shortened."""
    text = repr(v) if not isinstance(v, int) or abs(v) < 10 ** 30 else f"a {len(str(abs(v)))}-digit integer"
    return text if len(text) <= 60 else text[:57] + "..."


def _as_float(v, name) -> float:
    """A JSON number (not a boolean, not a string) as a float."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise CameraError(f"intrinsics: {name} must be a number, got {_shown(v)}")
    try:
        return float(v)
    except OverflowError:
        raise CameraError(f"intrinsics: {name} must be a finite number, got {_shown(v)}") from None


def _as_int(v, name):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or \
            (isinstance(v, float) and not (math.isfinite(v) and v == int(v))) or \
            abs(v) > 2 ** 31:
        raise CameraError(f"intrinsics: {name} must be an integer (pixels), got {_shown(v)}")
    return int(v)


SKEW_TOL = 1e-3          # |K[0][1]| / fx above this: a camera with skew, which pairgrasp does not model


def check_pinhole(K: np.ndarray, name: str, *, column_major: bool = False) -> np.ndarray:
    """K must be a pinhole camera matrix [fx 0 cx; 0 fy cy; 0 0 1] (CameraError naming the
    mistake: a matrix written in the other order, skew, a last row other than 0 0 1)."""
    order = ("the columns (Open3D's order): [fx, 0, 0, 0, fy, 0, cx, cy, 1]; this file lists "
             "the rows" if column_major else
             "the rows (ROS's order): [fx, 0, cx, 0, fy, cy, 0, 0, 1]; this file lists the columns")
    if not np.allclose(K[2], [0.0, 0.0, 1.0], atol=1e-9) or abs(K[1, 0]) > 1e-9:
        if np.allclose(K.T[2], [0.0, 0.0, 1.0], atol=1e-9) and abs(K[0, 1]) <= 1e-9:
            raise CameraError(f"intrinsics: {name} is written in the other order: it must list "
                              f"{order}")
        raise CameraError(f"intrinsics: {name} is not a pinhole camera matrix: its last row "
                          f"must be 0 0 1 and K[1][0] 0, got {np.round(K, 4).tolist()}")
    if abs(K[0, 1]) > SKEW_TOL * max(abs(K[0, 0]), 1.0):
        raise CameraError(f"intrinsics: {name} has skew {K[0, 1]:g} (K[0][1]): pairgrasp models "
                          "a pinhole camera without skew")
    return K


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


EXTRINSIC_FORMATS = {
    "npy": "a 4x4 .npy",
    "text": "a 4x4 in a text file (.txt, .csv: four rows of four numbers)",
    "json-matrix": "JSON with the 4x4 under T_world_camera",
    "json-quaternion": "JSON with translation [x, y, z] (m) and quaternion_xyzw or "
                       "quaternion_wxyz (a hand-eye calibration's result)",
}


def read_extrinsic(path: str | Path) -> tuple[np.ndarray, str]:
    """(T_world_camera, the format it was in: EXTRINSIC_FORMATS) from a file."""
    path = Path(path)
    if not path.exists():
        raise CameraError(f"extrinsic file not found: {path}")
    what = f"extrinsic {path.name}"
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            T = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise CameraError(f"cannot read the extrinsic {path}: {exc}") from None
        return check_rigid_transform(T, what=what), "npy"
    if suffix in (".txt", ".csv"):
        try:
            T = np.loadtxt(path, delimiter="," if suffix == ".csv" else None, ndmin=2)
        except Exception as exc:
            raise CameraError(f"cannot read the extrinsic {path} as four rows of four numbers: "
                              f"{str(exc).splitlines()[0] if str(exc) else exc}") from None
        return check_rigid_transform(T, what=what), "text"
    data = _read_mapping(path, "extrinsic")
    if "T_world_camera" in data:
        return check_rigid_transform(data["T_world_camera"], what=what), "json-matrix"
    quats = [k for k in ("quaternion_xyzw", "quaternion_wxyz") if k in data]
    if "translation" in data and len(quats) == 1:
        return _from_quaternion(data["translation"], data[quats[0]], quats[0], what), \
            "json-quaternion"
    if "quaternion" in data or "rotation" in data or len(quats) > 1:
        raise CameraError(f"{what}: name the quaternion's order: give it as quaternion_xyzw or "
                          "quaternion_wxyz (one of them), with translation")
    raise CameraError(f"extrinsic file {path} has no key T_world_camera (nor translation + "
                      "quaternion_xyzw / quaternion_wxyz)")


def _from_quaternion(t, q, order: str, what: str) -> np.ndarray:
    try:
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        q = np.asarray(q, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise CameraError(f"{what}: translation and {order} must be lists of numbers") from None
    if t.shape != (3,) or q.shape != (4,):
        raise CameraError(f"{what}: translation must be 3 numbers and {order} 4, got "
                          f"{t.size} and {q.size}")
    if not (np.isfinite(t).all() and np.isfinite(q).all()):
        raise CameraError(f"{what} holds NaN or inf")
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > 1e-3:
        raise CameraError(f"{what}: {order} must be a unit quaternion, its length is {n:.6g}")
    from scipy.spatial.transform import Rotation

    xyzw = q if order == "quaternion_xyzw" else np.roll(q, -1)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(xyzw / n).as_matrix()
    T[:3, 3] = t
    return T


def load_extrinsic(path: str | Path) -> np.ndarray:
    """T_world_camera from a file in one of EXTRINSIC_FORMATS."""
    return read_extrinsic(path)[0]


TABLE_TILT_LIMIT = math.radians(15.0)   # a support plane farther from world +z than this: warn


def extrinsic_warnings(plane) -> list[str]:
    """What the fitted support plane (segmentation.PlaneFit, world frame; its unit normal points
    toward the camera) says about the extrinsic: the normal pointing down (the camera below the
    table) or more than TABLE_TILT_LIMIT from world +z usually means the transform is inverted
    (camera-from-world given) or in another frame."""
    if plane is None or not getattr(plane, "support", False):
        return []
    n = np.asarray(plane.plane, dtype=float)[:3]
    if not np.isfinite(n).all():
        return []
    if n[2] < 0:
        where = "the camera is below the table in the world frame"
    else:
        tilt = math.degrees(math.acos(min(1.0, float(n[2]))))
        if tilt <= math.degrees(TABLE_TILT_LIMIT):
            return []
        where = (f"the table's normal is {tilt:.0f} degrees from world +z "
                 f"({n[0]:.2f}, {n[1]:.2f}, {n[2]:.2f})")
    return [f"{where}: the extrinsic may be inverted (camera-from-world given instead of "
            "T_world_camera, camera to world) or in another frame; grasps are in that frame"]


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to (N, 3) points (one contraction per output coordinate: twice as
    fast as a (N, 3) x (3, 3) matrix product on a 640x480 frame's points)."""
    return np.einsum("ij,nj->ni", T[:3, :3], points) + T[:3, 3]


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
        _need_unit(intrinsics, path)
        integer = True
        depth = img.astype(np.float64) / intrinsics.depth_scale
        depth[img == 0] = np.nan
    else:
        from .cloud_io import load_npy

        arr = load_npy(path, "depth image")
        if arr.ndim != 2:
            raise CloudFileError(f"a depth .npy must be (H, W), got shape {arr.shape}")
        integer = np.issubdtype(arr.dtype, np.integer)
        if integer:
            _need_unit(intrinsics, path)
            depth = arr.astype(np.float64) / intrinsics.depth_scale
        else:
            depth = arr.astype(np.float64)
        depth[~(depth > 0)] = np.nan
    check_depth(depth, intrinsics, what=str(path))
    check_depth_unit(depth, intrinsics, what=str(path), integer=integer)
    return depth


def _need_unit(intrinsics: Intrinsics, path: Path) -> None:
    if not intrinsics.depth_unit_given:
        raise CameraError(f"{path} holds integer depth units, and the intrinsics "
                          f"({intrinsics.format}) do not say what a unit is: pass --depth-unit "
                          "0.001 (metres per unit, millimetres) or --depth-scale 1000 (units per "
                          "metre, the same)")


def check_depth_unit(depth: np.ndarray, intrinsics: Intrinsics, *, what: str = "depth image",
                     integer: bool = True) -> None:
    """Refuse a depth image whose median reading lies outside DEPTH_RANGE in metres, naming the
    unit that would have put it inside (a RealSense depth_scale, metres per unit, given as units
    per metre is the usual mistake)."""
    valid = depth[np.isfinite(depth)]
    if not len(valid):
        return
    med = float(np.median(valid))
    lo, hi = DEPTH_RANGE
    if lo <= med <= hi:
        return
    if integer:
        units = med * intrinsics.depth_scale
        fits = [s for s in (1.0, 10.0, 100.0, 1000.0, 10000.0, 100000.0)
                if lo <= units / s <= hi]
        hint = (f"; with {fits[-1]:g} units per metre (--depth-scale {fits[-1]:g}, or "
                f"--depth-unit {1 / fits[-1]:g} metres per unit) it would be "
                f"{units / fits[-1]:.3g} m" if fits else "")
        raise CameraError(
            f"{what}: the median depth is {med:.4g} m with depth_scale {intrinsics.depth_scale:g} "
            f"units per metre ({intrinsics.format} intrinsics), outside {lo:g}-{hi:g} m: the depth "
            f"unit looks wrong{hint}. RealSense writes depth_scale in metres per unit (0.001); "
            "pairgrasp's JSON in units per metre (1000)")
    hint = " (millimetres saved as metres?)" if med > hi else ""
    raise CameraError(f"{what}: the median depth is {med:.4g} m, outside {lo:g}-{hi:g} m: a float "
                      f".npy depth image must hold metres{hint}")


def check_depth(depth: np.ndarray, intrinsics: Intrinsics, *, what: str = "depth image") -> None:
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise CameraError(f"{what} is {depth.shape[1]}x{depth.shape[0]} pixels but the intrinsics "
                          f"say {intrinsics.width}x{intrinsics.height}")
    if not np.isfinite(depth).any():
        raise CameraError(f"{what} has no valid depth reading (all zero or NaN)")


def _readings(depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(idx, z): the row-major pixel indices with a reading (finite, > 0) and their depths."""
    flat = depth.ravel()
    idx = np.flatnonzero((flat > 0) & (flat < np.inf))       # NaN compares False
    return idx, flat[idx]


def depth_to_valid_points(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Back-project only the pixels with a reading -> (M, 3) camera-frame points, row-major order
    (the same rows as :func:`depth_to_points` without its NaN rows)."""
    idx, z = _readings(depth)
    v, u = np.divmod(idx, depth.shape[1])
    x = (u - intrinsics.cx) * (z / intrinsics.fx)
    y = (v - intrinsics.cy) * (z / intrinsics.fy)
    return np.stack([x, y, z], axis=1)


def depth_to_world_points(depth: np.ndarray, intrinsics: Intrinsics, T: np.ndarray) -> np.ndarray:
    """The pixels with a reading back-projected and placed by T (4, 4, T_world_camera) in one
    compiled pass -> (M, 3), the rows of :func:`depth_to_valid_points` moved by T: each
    coordinate is z (R_i0 a + R_i1 b + R_i2) + t_i with a = (u - cx) / fx, b = (v - cy) / fy."""
    idx, z = _readings(depth)
    return _world_points(idx, np.ascontiguousarray(z, dtype=np.float64), int(depth.shape[1]),
                         float(intrinsics.fx), float(intrinsics.fy), float(intrinsics.cx),
                         float(intrinsics.cy),
                         np.ascontiguousarray(np.asarray(T, dtype=np.float64)[:3]))


@kernel("float64[:, ::1]", "readonly int64[::1]", "readonly float64[::1]", "int64", "float64",
        "float64", "float64", "float64", "readonly float64[:, ::1]")
def _world_points(idx, z, w, fx, fy, cx, cy, T):
    out = np.empty((idx.shape[0], 3))
    for m in range(idx.shape[0]):
        a = (idx[m] % w - cx) / fx
        b = (idx[m] // w - cy) / fy
        for i in range(3):
            out[m, i] = z[m] * (T[i, 0] * a + T[i, 1] * b + T[i, 2]) + T[i, 3]
    return out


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
