"""ROS bags of depth frames, written with ``rosbags`` (``pip install "pairgrasp[ros]"``): what a
depth camera's driver records, for the tests, the benchmark and trying ``pairgrasp plan BAG``
without a robot.

``write_depth_bag`` writes, per frame of each camera, the depth image (raw 16UC1 or 32FC1, or
compressedDepth PNG), its ``camera_info``, and a tf tree ``world -> camera_mount`` (moving: a
sample at every image stamp and one between each two) ``-> camera_link ->
camera_depth_optical_frame`` (static), the mount placed so that the optical frame is each
frame's T_world_camera.
"""
from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..perception.camera import Intrinsics

KINDS = ("ros1", "ros2-sqlite3", "ros2-mcap")
ENCODINGS = ("16UC1", "32FC1", "compressedDepth-16UC1", "compressedDepth-32FC1")
LATENCY = 5_000_000    # ns from a message's stamp to its log time
# camera_link -> optical: the ROS optical convention (z forward, x right, y down)
T_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0],
                           [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
T_MOUNT_LINK = np.array([[1.0, 0.0, 0.0, 0.05], [0.0, 1.0, 0.0, 0.0],
                       [0.0, 0.0, 1.0, 0.02], [0.0, 0.0, 0.0, 1.0]])
QUANT = 100.0          # compressedDepth 32FC1's depth_quantization (the transport's default)
DEPTH_MAX = 10.0       # its depth_max (m)


@dataclass(frozen=True)
class DepthFrame:
    """One recorded frame: its stamp (ns), depth (H, W) metres with NaN for no reading, and the
    optical frame's pose T_world_camera (4, 4)."""

    stamp: int
    depth: np.ndarray
    T_world_camera: np.ndarray


def _typestore(kind: str):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if kind != "ros1":
        return get_typestore(Stores.ROS2_HUMBLE)
    ts = get_typestore(Stores.ROS1_NOETIC)   # its store lacks tf2_msgs: tf's message added
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                   "tf2_msgs/msg/TFMessage"))
    return ts


def _header(ts, stamp: int, frame_id: str, kind: str):
    Time = ts.types["builtin_interfaces/msg/Time"]
    t = Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
    Header = ts.types["std_msgs/msg/Header"]
    return Header(seq=0, stamp=t, frame_id=frame_id) if kind == "ros1" else \
        Header(stamp=t, frame_id=frame_id)


def depth_png(units: np.ndarray) -> bytes:
    """A 16-bit single-channel PNG of ``units`` (H, W) uint16."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(units, dtype=np.uint16)).save(buf, format="PNG")
    return buf.getvalue()


def _millimetres(depth: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Depth in whole millimetres as 16UC1 holds it, 0 where there is no reading."""
    return np.where(valid, np.round(depth * 1000.0), 0).clip(0, 65535).astype("<u2")


def image_message(ts, kind: str, encoding: str, depth: np.ndarray, header):
    """The depth image message of ``depth`` (metres, NaN no reading) in ``encoding``."""
    valid = np.isfinite(depth) & (depth > 0)
    if encoding in ("16UC1", "32FC1"):
        if encoding == "16UC1":
            data = _millimetres(depth, valid)
        else:
            data = np.where(valid, depth, np.nan).astype("<f4")
        h, w = depth.shape
        return ts.types["sensor_msgs/msg/Image"](
            header=header, height=h, width=w, encoding=encoding, is_bigendian=0,
            step=w * data.itemsize, data=np.frombuffer(data.tobytes(), dtype=np.uint8))
    enc = encoding.split("-")[1]
    if enc == "16UC1":
        units = _millimetres(depth, valid)
        head = np.int32(0).tobytes() + np.array([0.0, 0.0], dtype="<f4").tobytes()
    else:
        a = QUANT * (QUANT + 1.0)
        b = 1.0 - a / DEPTH_MAX
        units = np.where(valid, np.round(a / np.where(valid, depth, 1.0) + b), 0).clip(0, 65535)
        head = np.int32(0).tobytes() + np.array([a, b], dtype="<f4").tobytes()
    data = head + depth_png(units.astype(np.uint16))
    fmt = f"{enc}; compressedDepth" + ("" if kind == "ros1" else " png")
    return ts.types["sensor_msgs/msg/CompressedImage"](
        header=header, format=fmt, data=np.frombuffer(data, dtype=np.uint8))


def info_message(ts, kind: str, intr: Intrinsics, header):
    K = np.array([intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0])
    P = np.array([intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0])
    roi = ts.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                       do_rectify=False)
    keys = ("D", "K", "R", "P") if kind == "ros1" else ("d", "k", "r", "p")
    return ts.types["sensor_msgs/msg/CameraInfo"](
        header=header, height=intr.height, width=intr.width, distortion_model="plumb_bob",
        **dict(zip(keys, (np.zeros(5), K, np.eye(3).ravel(), P))), binning_x=0, binning_y=0,
        roi=roi)


def _transform(ts, kind: str, stamp: int, parent: str, child: str, T: np.ndarray):
    g = ts.types
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    return g["geometry_msgs/msg/TransformStamped"](
        header=_header(ts, stamp, parent, kind), child_frame_id=child,
        transform=g["geometry_msgs/msg/Transform"](
            translation=g["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
            rotation=g["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))


class _Out:
    """A bag being written, whichever kind: connections by topic, messages by log time."""

    def __init__(self, path: Path, kind: str, ts):
        if kind == "ros1":
            from rosbags.rosbag1 import Writer

            self.writer = Writer(path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if kind == "ros2-mcap" else StoragePlugin.SQLITE3
            self.writer = Writer(path, version=9, storage_plugin=plugin)
        self.kind, self.ts, self.conns = kind, ts, {}
        self.writer.open()

    def write(self, topic: str, msg, log_time: int) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msg.__msgtype__, typestore=self.ts)
        raw = self.ts.serialize_ros1(msg, msg.__msgtype__) if self.kind == "ros1" else \
            self.ts.serialize_cdr(msg, msg.__msgtype__)
        self.writer.write(self.conns[topic], log_time, raw)

    def close(self) -> None:
        self.writer.close()


@dataclass(frozen=True)
class BagCamera:
    """One depth camera of a recording: its frames and intrinsics; ``name`` gives its topics
    (/NAME/depth/image_rect_raw, /NAME/depth/camera_info) and tf frames (NAME_mount, moving
    under world; NAME_link; NAME_depth_optical_frame); ``info`` what its camera_info says (True:
    the intrinsics, other Intrinsics, or False: no camera_info at all); ``frame_id`` the images'
    header frame_id (default the optical frame)."""

    frames: tuple
    intrinsics: Intrinsics
    name: str = "camera"
    info: object = True
    frame_id: str | None = None

    @property
    def depth_topic(self) -> str:
        return f"/{self.name}/depth/image_rect_raw"

    @property
    def optical_frame(self) -> str:
        return f"{self.name}_depth_optical_frame"


def _write_camera(out: "_Out", cam: BagCamera, encoding: str) -> None:
    ts, kind = out.ts, out.kind
    topic = cam.depth_topic + ("/compressedDepth" if encoding.startswith("compressed") else "")
    first = cam.frames[0].stamp
    mount, link = f"{cam.name}_mount", f"{cam.name}_link"
    TF = ts.types["tf2_msgs/msg/TFMessage"]
    out.write("/tf_static", TF(transforms=[
        _transform(ts, kind, first, mount, link, T_MOUNT_LINK),
        _transform(ts, kind, first, link, cam.optical_frame, T_LINK_OPTICAL)]), first)
    T_mount_optical = T_MOUNT_LINK @ T_LINK_OPTICAL
    previous = None
    info = cam.intrinsics if cam.info is True else cam.info
    for f in cam.frames:
        T_world_mount = f.T_world_camera @ np.linalg.inv(T_mount_optical)
        if previous is not None:     # a sample halfway: the translation's midpoint
            mid = (previous[0] + f.stamp) // 2
            T_mid = T_world_mount.copy()
            T_mid[:3, 3] = (previous[1][:3, 3] + T_world_mount[:3, 3]) / 2
            out.write("/tf", TF(transforms=[_transform(ts, kind, mid, "world", mount, T_mid)]),
                      mid + LATENCY)
        out.write("/tf", TF(transforms=[_transform(ts, kind, f.stamp, "world", mount,
                                                   T_world_mount)]), f.stamp + LATENCY)
        header = _header(ts, f.stamp, cam.frame_id or cam.optical_frame, kind)
        if info:
            out.write(f"/{cam.name}/depth/camera_info", info_message(ts, kind, info, header),
                      f.stamp + LATENCY)
        out.write(topic, image_message(ts, kind, encoding, f.depth, header), f.stamp + LATENCY + 1)
        previous = (f.stamp, T_world_mount)


def write_depth_bag(path, cameras, *, kind: str = "ros2-mcap", encoding: str = "16UC1") -> Path:
    """Write the frames of ``cameras`` (BagCamera, or a list of them; stamps increasing) as a
    bag of ``kind`` (KINDS: a ROS 1 .bag file, or a ROS 2 bag folder in sqlite3 or mcap), the
    images in ``encoding`` (ENCODINGS; the compressed ones on the image topic's
    /compressedDepth), with camera_info and the tf tree of the module docstring; each message
    logged LATENCY after its stamp, as a recorder does. Returns the bag's path."""
    if kind not in KINDS or encoding not in ENCODINGS:
        raise ValueError(f"kind must be one of {KINDS} and encoding one of {ENCODINGS}")
    path = Path(path)
    out = _Out(path, kind, _typestore(kind))
    for cam in [cameras] if isinstance(cameras, BagCamera) else cameras:
        _write_camera(out, cam, encoding)
    out.close()
    return path
