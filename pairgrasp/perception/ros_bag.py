"""Depth frames from a ROS bag: ROS 1 ``.bag``, a ROS 2 bag folder (``metadata.yaml`` with .db3
or .mcap files) or a single ``.mcap`` / ``.db3`` file, read with the pure-Python ``rosbags``
library (``pip install "pairgrasp[ros]"``; no ROS install).

What a frame is made of (docs/ros.md):

- the depth image: ``sensor_msgs/Image`` in ``16UC1`` (or ``mono16``: millimetres) or ``32FC1``
  (metres), or ``sensor_msgs/CompressedImage`` from compressed_depth_image_transport (format
  "16UC1; compressedDepth [png]" or "32FC1; compressedDepth [png]": a 12-byte header, then a
  16-bit PNG: millimetres, or quantised inverse depth for 32FC1);
- its intrinsics: the ``sensor_msgs/CameraInfo`` of the info topic (default ``camera_info``
  beside the image topic, the transport's suffix removed) nearest in time to the image;
- its camera's pose T_world_camera: the tf chain from the base frame to the image's
  ``header.frame_id`` at the image's stamp (ros_tf.py), or one fixed extrinsic file.

A message's time is its ``header.stamp`` (its log time when the stamp is zero). ``BagSource``
opens a bag, checks what can be checked once (the topics, the encodings, the image sizes
against camera_info, the tf chain of every frame_id) and turns the chosen messages into
``BagFrame`` records: everything of a frame but its pixels, small enough to send to a worker,
which reads the pixels itself (``BagFrame.scene``).
"""
from __future__ import annotations

import io
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..errors import CameraError, CloudFileError, InvalidParameter
from .camera import DEPTH_RANGE, Intrinsics, check_pinhole
from .ros_tf import TfTree, frame_name

BAG_SUFFIXES = (".bag", ".mcap", ".db3")
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
RAW_ENCODINGS = {"16uc1": ("u2", 0.001), "mono16": ("u2", 0.001), "32fc1": ("f4", None)}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0\n"
VIEW_SYNC = 50_000_000     # ns: another camera's image at most this far from the frame's is fused
EXTRA = 'reading a ROS bag needs the rosbags library: pip install "pairgrasp[ros]"'


def is_bag(path) -> bool:
    """Whether ``path`` names a bag: a .bag/.mcap/.db3 file, or a folder with metadata.yaml."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.suffix.lower() in BAG_SUFFIXES


@dataclass(frozen=True)
class BagTopics:
    """What to read of a bag: the depth topic (None: the bag's only image topic), its
    camera_info topic (None: beside it), the tf base frame (None: plan in the camera's frame),
    more cameras' depth topics to fuse, and an extrinsic file that stands for tf."""

    depth: str | None = None
    info: str | None = None
    base_frame: str | None = None
    views: tuple = ()
    extrinsic: str | None = None


@dataclass(frozen=True)
class Selection:
    """Which depth messages: those between ``start`` and ``end`` seconds from the bag's start,
    then every ``every``-th of them, at most ``max_frames``."""

    every: int = 1
    start: float | None = None
    end: float | None = None
    max_frames: int | None = None

    def __post_init__(self):
        if isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 1:
            raise InvalidParameter(f"--every must be a whole number >= 1, got {self.every!r}")
        if self.max_frames is not None and self.max_frames < 1:
            raise InvalidParameter(f"--max-frames must be >= 1, got {self.max_frames}")
        for name in ("start", "end"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise InvalidParameter(f"--{name} must be seconds >= 0 from the bag's start, got {v}")
        if self.start is not None and self.end is not None and self.end <= self.start:
            raise InvalidParameter(f"--end {self.end} must come after --start {self.start}")


@dataclass(frozen=True)
class Stamped:
    """One image message: its position on its topic, log time and stamp (ns), frame_id, and
    what its header says of the image (encoding, height, width; 0 for a compressed one)."""

    index: int
    log_time: int
    stamp: int
    frame_id: str
    encoding: str
    height: int = 0
    width: int = 0


@dataclass(frozen=True)
class BagView:
    """One camera's image of a frame: where to read it and how to place it."""

    topic: str
    message: Stamped
    intrinsics: Intrinsics
    T_world_camera: np.ndarray | None


@dataclass(frozen=True)
class BagFrame:
    """A planned frame of a bag, but its pixels: the bag's path, the depth camera's view, more
    cameras' views (fused), where T came from, warnings, and ``error`` when the frame cannot be
    placed (its line says why; the others go on)."""

    path: str
    main: BagView | None
    views: tuple = ()
    extrinsic_format: str | None = None
    warnings: tuple = ()
    error: str | None = None
    meta: dict | None = None

    def scene(self):
        """The frame's SceneInput: its pixels read from the bag (a reader kept per process)."""
        from .scene_input import fuse_views, scene_from_depth

        reader = _reader(self.path)
        scenes = []
        for view in (self.main, *self.views):
            depth = read_depth(reader, view.topic, view.message, view.intrinsics)
            scene = scene_from_depth(depth, view.intrinsics, view.T_world_camera)
            scenes.append(replace(scene, camera={
                "intrinsics_format": "ros camera_info (bag)",
                "depth_scale": view.intrinsics.depth_scale,
                "extrinsic_format": self.extrinsic_format}))
        return scenes[0] if len(scenes) == 1 else fuse_views(scenes)


_READERS: dict = {}      # a process's open bags, by path (workers read their frames' pixels)


def _reader(path: str):
    if path not in _READERS:
        _READERS[path] = open_bag(path)
    return _READERS[path]


def _rosbags():
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise InvalidParameter(EXTRA) from None
    return AnyReader, Stores, get_typestore


def _check_mcap(path: Path) -> None:
    """An MCAP file must end with its footer and point to a summary (the index the reader seeks
    by): a recording cut short has neither."""
    size = path.stat().st_size
    with path.open("rb") as fh:
        head = fh.read(8)
        fh.seek(max(0, size - 37))
        tail = fh.read(37)
    if head != MCAP_MAGIC:
        raise CloudFileError(f"{path} is not an MCAP file (it does not start with the MCAP magic)")
    if len(tail) < 37 or tail[-8:] != MCAP_MAGIC or tail[0] != 0x02:
        raise CloudFileError(f"{path} is an MCAP file cut short (no footer): a recording that "
                             "did not end cleanly; 'mcap recover' rewrites it whole")
    if int.from_bytes(tail[9:17], "little") == 0:
        raise CloudFileError(f"{path} is an MCAP file without a summary (no index to read it by): "
                             "'mcap recover' rewrites it with one")


def open_bag(path):
    """An open rosbags AnyReader on ``path`` (see the module docstring), or a one-line
    CloudFileError saying why the file or folder is no bag."""
    AnyReader, Stores, get_typestore = _rosbags()
    path = Path(path)
    if not path.exists():
        raise CloudFileError(f"bag not found: {path}")
    if path.is_file() and path.stat().st_size == 0:
        raise CloudFileError(f"bag is empty: {path}")
    mcaps = [path] if path.suffix.lower() == ".mcap" else sorted(path.glob("*.mcap")) \
        if path.is_dir() else []
    for f in mcaps:
        _check_mcap(f)
    ros1 = path.suffix.lower() == ".bag"
    if ros1 and path.is_file():
        with path.open("rb") as fh:
            if fh.read(13) != ROS1_MAGIC:
                raise CloudFileError(f"{path} is not a ROS 1 bag (it does not start with "
                                     "'#ROSBAG V2.0')")
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    try:
        reader = AnyReader([path], default_typestore=store)
        reader.open()
    except Exception as exc:         # rosbags' errors for a file that is no bag: many kinds
        why = _why(exc)
        raise CloudFileError(f"{path} is not a readable "
                             f"{'ROS 1 bag' if ros1 else 'ROS 2 bag'}: {why}") from None
    return reader


def _why(exc: Exception) -> str:
    """A library's error as one line: its first (with the next when the first only leads to
    it), at most 200 characters."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()] or [type(exc).__name__]
    text = " ".join(lines[:2]) if lines[0].endswith(":") else lines[0]
    return text[:200]


def _stamp_ns(header, log_time: int) -> int:
    st = header.stamp
    ns = int(st.sec) * 1_000_000_000 + int(getattr(st, "nanosec", getattr(st, "nsec", 0)))
    return ns if ns > 0 else int(log_time)


def _encoding(msg, msgtype: str) -> str:
    """The depth encoding of an image message (lower case), or CameraError naming it."""
    if msgtype == IMAGE:
        enc = str(msg.encoding).strip().lower()
        if enc not in RAW_ENCODINGS:
            raise CameraError(f"depth image encoding {msg.encoding!r} is not supported: a depth "
                              "image must be 16UC1 (millimetres) or 32FC1 (metres)")
        return enc
    fmt = str(msg.format)
    parts = [p.strip().lower() for p in fmt.split(";")]
    if len(parts) < 2 or not parts[1].startswith("compresseddepth") or \
            parts[0] not in ("16uc1", "32fc1"):
        raise CameraError(f"compressed image format {fmt!r} is not a compressed depth image: "
                          "expected '16UC1; compressedDepth' or '32FC1; compressedDepth' "
                          "(compressed_depth_image_transport)")
    codec = parts[1].removeprefix("compresseddepth").strip() or "png"
    if codec != "png":
        raise CameraError(f"compressed depth codec {codec!r} ({fmt!r}) is not supported: "
                          "only PNG (compressed_depth_image_transport's default)")
    return parts[0] + ";png"


def _raw_depth(msg, enc: str) -> np.ndarray:
    """A sensor_msgs/Image in metres (H, W) float64, NaN where there is no reading."""
    kind, unit = RAW_ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    dtype = np.dtype((">" if msg.is_bigendian else "<") + kind)
    if h <= 0 or w <= 0 or step < w * dtype.itemsize or len(data) < h * step:
        raise CameraError(f"depth image header says {w}x{h} pixels with {step} bytes per row, "
                          f"but it holds {len(data)} bytes")
    rows = data[:h * step].reshape(h, step)[:, :w * dtype.itemsize]
    img = np.ascontiguousarray(rows).view(dtype).reshape(h, w).astype(np.float64)
    depth = img * unit if unit else img
    depth[~(depth > 0) | ~np.isfinite(depth)] = np.nan
    return depth


def _compressed_depth(msg, enc: str) -> np.ndarray:
    """A compressedDepth CompressedImage in metres (H, W), NaN where there is no reading."""
    try:
        from PIL import Image
    except ImportError:
        raise InvalidParameter('a compressedDepth image needs Pillow: pip install "pairgrasp[ros]"'
                               ) from None
    data = bytes(np.asarray(msg.data, dtype=np.uint8))
    if data[12:20] == PNG_MAGIC:
        quant = np.frombuffer(data[4:12], dtype="<f4").astype(np.float64)
        png = data[12:]
    elif data[:8] == PNG_MAGIC:         # an old transport: the PNG without the 12-byte header
        quant, png = None, data
    else:
        raise CameraError("compressedDepth image holds no PNG (neither after the 12-byte "
                          "header nor at the start)")
    try:
        with Image.open(io.BytesIO(png)) as im:
            im.load()
            img = np.asarray(im)
    except Exception as exc:
        raise CameraError(f"compressedDepth image's PNG cannot be decoded: {exc}") from None
    if img.ndim != 2 or img.dtype not in (np.uint16, np.int32):   # Pillow opens 16-bit as I;16 or I
        raise CameraError("compressedDepth image's PNG is not single-channel 16-bit")
    img = img.astype(np.float64)
    if enc.startswith("32fc1"):
        if quant is None:
            raise CameraError("a 32FC1 compressedDepth image needs its 12-byte header "
                              "(the quantisation parameters)")
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = quant[0] / (img - quant[1])
    else:
        depth = img * 0.001
    depth[(img == 0) | ~(depth > 0) | ~np.isfinite(depth)] = np.nan
    return depth


def read_depth(reader, topic: str, message: Stamped, intrinsics: Intrinsics) -> np.ndarray:
    """The depth image (H, W) metres of ``message`` on ``topic``, read from the bag and checked
    against its intrinsics."""
    from ..errors import PairgraspError

    what = f"{topic} #{message.index}"
    try:
        depth = _pixels(reader, topic, message)
    except PairgraspError as exc:
        raise type(exc)(f"{what}: {exc}") from None
    except Exception as exc:          # a message the bag's reader cannot give back whole
        why = _why(exc)
        raise CloudFileError(f"{what}: the message cannot be read: {why}") from None
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise CameraError(f"{what}: the image is {depth.shape[1]}x{depth.shape[0]} pixels, "
                          f"its camera_info says {intrinsics.width}x{intrinsics.height}")
    if not np.isfinite(depth).any():
        raise CameraError(f"{what}: the depth image has no valid reading (all zero or NaN)")
    median = float(np.median(depth[np.isfinite(depth)]))
    if not DEPTH_RANGE[0] <= median <= DEPTH_RANGE[1]:
        raise CameraError(f"{what}: the median depth is {median:.4g} m (16UC1 read as "
                          f"millimetres, 32FC1 as metres: REP 118), outside {DEPTH_RANGE[0]:g}-"
                          f"{DEPTH_RANGE[1]:g} m: the driver's depth unit is not the standard one")
    return depth


def _pixels(reader, topic: str, message: Stamped) -> np.ndarray:
    """The depth image of ``message``, decoded (metres, NaN no reading)."""
    conns = [c for c in reader.connections if c.topic == topic]
    for conn, t, raw in reader.messages(connections=conns, start=message.log_time,
                                        stop=message.log_time + 1):
        msg = reader.deserialize(raw, conn.msgtype)
        if _stamp_ns(msg.header, t) == message.stamp:
            enc = _encoding(msg, conn.msgtype)
            return _raw_depth(msg, enc) if conn.msgtype == IMAGE else _compressed_depth(msg, enc)
    raise CloudFileError(f"the message is no longer in the bag at log time {message.log_time} ns")


def intrinsics_from_info(msg, what: str) -> Intrinsics:
    """Intrinsics of a sensor_msgs/CameraInfo (ROS 1's K and D, or ROS 2's k and d)."""
    K = np.asarray(getattr(msg, "k", getattr(msg, "K", None)), dtype=float).reshape(-1)
    D = getattr(msg, "d", getattr(msg, "D", ()))
    if K.size != 9 or not np.isfinite(K).all():
        raise CameraError(f"{what}: K is not nine finite numbers")
    try:
        check_pinhole(K.reshape(3, 3), "K")
    except CameraError as exc:
        raise CameraError(f"{what}: {str(exc).removeprefix('intrinsics: ')}") from None
    try:
        return Intrinsics(fx=float(K[0]), fy=float(K[4]), cx=float(K[2]), cy=float(K[5]),
                          width=int(msg.width), height=int(msg.height), depth_scale=1000.0,
                          format="ros", distortion=tuple(float(v) for v in np.asarray(D).ravel()))
    except CameraError as exc:
        raise CameraError(f"{what}: {str(exc).removeprefix('intrinsics: ')}") from None


def _nearest(times: np.ndarray, t: int) -> int:
    """The index of the value of the sorted, non-empty ``times`` nearest to ``t``."""
    k = int(np.searchsorted(times, t))
    return min((j for j in (k - 1, k) if 0 <= j < len(times)), key=lambda j: abs(int(times[j]) - t))


def _listing(names, what: str) -> str:
    names = sorted(names)
    return ", ".join(names[:12]) + (" ..." if len(names) > 12 else "") if names else f"none ({what})"


def info_topic_beside(topic: str) -> str:
    """The camera_info topic image_transport puts beside an image topic: /cam/depth/image_raw
    (or its /compressedDepth) -> /cam/depth/camera_info."""
    base = topic.rstrip("/")
    for suffix in ("/compressedDepth", "/compressed"):
        base = base.removesuffix(suffix)
    return base.rsplit("/", 1)[0] + "/camera_info"


class BagSource:
    """An open bag and what its depth frames are made of (see the module docstring): the depth
    and view topics' messages (``Stamped``), their camera_info, the tf tree. Opening reads the
    bag once and checks what holds for every frame; ``frames`` then places the chosen ones."""

    def __init__(self, path, topics: BagTopics):
        self.path, self.topics = str(Path(path).resolve()), topics   # workers open it by path
        self.name = str(path)                                         # messages name it so
        self.reader = _READERS[self.path] = open_bag(path)
        if topics.views and not topics.base_frame:
            raise InvalidParameter("--view-topic cameras are placed by tf: give --base-frame "
                                   "(the frame every camera's pose is looked up in)")
        self.depth_topic = self._image_topic(topics.depth, "--depth-topic")
        self.view_topics = [self._image_topic(t, "--view-topic") for t in topics.views]
        self.info_topics = {t: self._info_topic(t, topics.info if t == self.depth_topic else None)
                            for t in [self.depth_topic, *self.view_topics]}
        self.extrinsic, self.extrinsic_format = None, "tf" if topics.base_frame else None
        if topics.extrinsic:
            from .camera import read_extrinsic

            if topics.views:
                raise InvalidParameter("--extrinsic places the --depth-topic camera alone; "
                                       "--view-topic cameras need tf (--base-frame)")
            self.extrinsic, self.extrinsic_format = read_extrinsic(topics.extrinsic)
        self.images: dict[str, list[Stamped]] = {t: [] for t in self.info_topics}
        self.infos: dict[str, list] = {t: [] for t in self.info_topics.values()}
        self.tf = TfTree()
        self._scan()

    def _topics(self, msgtypes) -> dict[str, str]:
        return {c.topic: c.msgtype for c in self.reader.connections if c.msgtype in msgtypes}

    def _image_topic(self, name: str | None, flag: str) -> str:
        images = self._topics((IMAGE, COMPRESSED))
        listed = _listing(images, "the bag has no sensor_msgs/Image or CompressedImage topic")
        if name is None:
            if len(images) != 1:
                raise InvalidParameter(f"{self.name}: say which depth topic ({flag} TOPIC); its "
                                       f"image topics: {listed}")
            return next(iter(images))
        all_topics = {c.topic: c.msgtype for c in self.reader.connections}
        if name not in all_topics:
            raise InvalidParameter(f"{flag} {name} is not in {self.name}; its image topics: {listed}")
        if name not in images:
            raise InvalidParameter(f"{flag} {name} holds {all_topics[name]}, not images; the "
                                   f"bag's image topics: {listed}")
        return name

    def _info_topic(self, image_topic: str, given: str | None) -> str:
        infos = self._topics((CAMERA_INFO,))
        name = given or info_topic_beside(image_topic)
        if name not in infos:
            how = f"--info-topic {name}" if given else f"its camera_info {name}"
            raise InvalidParameter(f"no intrinsics for {image_topic}: {how} is not a CameraInfo "
                                   f"topic of {self.name} (its CameraInfo topics: "
                                   f"{_listing(infos, 'none')}); give --info-topic")
        return name

    def _scan(self) -> None:
        """Read the bag once: every image's header, every camera_info, every tf transform."""
        from ..errors import PairgraspError

        tf_topics = {"/tf": False, "/tf_static": True, "tf": False, "tf_static": True}
        wanted = set(self.images) | set(self.infos) | set(tf_topics)
        conns = [c for c in self.reader.connections if c.topic in wanted]
        try:
            for conn, t, raw in self.reader.messages(connections=conns):
                msg = self.reader.deserialize(raw, conn.msgtype)
                if conn.topic in self.images:
                    self._add_image(conn, t, msg)
                elif conn.topic in self.infos:
                    self.infos[conn.topic].append(
                        (_stamp_ns(msg.header, t), intrinsics_from_info(msg, f"{conn.topic}")))
                elif conn.msgtype == TF_MESSAGE:
                    for tr in msg.transforms:
                        tt, q = tr.transform.translation, tr.transform.rotation
                        self.tf.add(tr.header.frame_id, tr.child_frame_id,
                                    _stamp_ns(tr.header, t), (tt.x, tt.y, tt.z),
                                    (q.x, q.y, q.z, q.w), static=tf_topics[conn.topic])
        except PairgraspError:
            raise
        except Exception as exc:      # a truncated or corrupt bag fails while it is read
            why = _why(exc)
            raise CloudFileError(f"{self.name}: its messages cannot be read: {why}") from None
        for topic, infos in self.infos.items():
            if not infos:
                raise InvalidParameter(f"{topic} holds no CameraInfo message: the depth images "
                                       "have no intrinsics")
            infos.sort(key=lambda x: x[0])
        self.info_times = {t: np.array([s for s, _ in infos], dtype=np.int64)
                           for t, infos in self.infos.items()}
        self.by_stamp = {}            # each view topic's images in stamp order, and the stamps
        for topic in self.view_topics:
            msgs = sorted(self.images[topic], key=lambda v: v.stamp)
            self.by_stamp[topic] = (msgs, np.array([v.stamp for v in msgs], dtype=np.int64))

    def _add_image(self, conn, t: int, msg) -> None:
        k = len(self.images[conn.topic])
        try:
            enc = _encoding(msg, conn.msgtype)
        except CameraError as exc:
            raise CameraError(f"{conn.topic} #{k}: {exc}") from None
        raw = conn.msgtype == IMAGE
        self.images[conn.topic].append(Stamped(
            k, int(t), _stamp_ns(msg.header, t), frame_name(msg.header.frame_id), enc,
            int(msg.height) if raw else 0, int(msg.width) if raw else 0))

    def chosen(self, sel: Selection) -> list[Stamped]:
        """The depth messages ``sel`` picks (InvalidParameter when none)."""
        msgs = self.images[self.depth_topic]
        t0 = self.reader.start_time
        lo = -1 if sel.start is None else t0 + int(round(sel.start * 1e9))
        hi = None if sel.end is None else t0 + int(round(sel.end * 1e9))
        picked = [m for m in msgs if m.log_time >= lo and (hi is None or m.log_time <= hi)]
        picked = picked[::sel.every][:sel.max_frames]
        if not picked:
            span = (f" between {sel.start or 0:g} s and {sel.end if sel.end is not None else 'the end'}"
                    " from the bag's start" if sel.start is not None or sel.end is not None else "")
            raise InvalidParameter(f"no depth message to plan on {self.depth_topic}{span} "
                                   f"({len(msgs)} on the topic in all)")
        return picked

    def frames(self, sel: Selection) -> list[BagFrame]:
        """The chosen frames placed (intrinsics, camera pose, views). What every frame needs is
        checked here and is an error for the whole bag: a frame_id without a tf chain to the
        base frame, an image whose size is not its camera_info's; what fails for one frame alone
        (its tf not recorded near its stamp) is that frame's ``error``."""
        picked = self.chosen(sel)
        if self.topics.base_frame and self.extrinsic is None:
            ids = {m.frame_id for m in picked}
            for topic in self.view_topics:
                ids |= {m.frame_id for m in self.images[topic]}
            for frame_id in sorted(ids):
                self.tf.chain(self.topics.base_frame, frame_id)
        # the camera_info of each, its size against the header's: an error for the whole bag
        intrinsics = [self._intrinsics(self.depth_topic, m) for m in picked]
        return [self._frame(m, intr) for m, intr in zip(picked, intrinsics)]

    def _intrinsics(self, topic: str, m: Stamped) -> Intrinsics:
        """The camera_info nearest in time to image ``m`` of ``topic``, checked against it."""
        info = self.info_topics[topic]
        intr = self.infos[info][_nearest(self.info_times[info], m.stamp)][1]
        if m.height and (m.height, m.width) != (intr.height, intr.width):
            raise CameraError(f"{topic} #{m.index}: the image is {m.width}x{m.height} pixels, its "
                              f"camera_info ({self.info_topics[topic]}) says "
                              f"{intr.width}x{intr.height}")
        return intr

    def _view(self, topic: str, m: Stamped, intrinsics: Intrinsics | None = None) -> BagView:
        if self.extrinsic is not None:
            T = self.extrinsic
        elif self.topics.base_frame:
            T = self.tf.lookup(self.topics.base_frame, m.frame_id, m.stamp)
        else:
            T = None
        return BagView(topic, m, intrinsics or self._intrinsics(topic, m), T)

    def _frame(self, m: Stamped, intrinsics: Intrinsics) -> BagFrame:
        from ..errors import PairgraspError

        meta = {"topic": self.depth_topic, "stamp": m.stamp / 1e9, "stamp_ns": m.stamp,
                "frame_id": m.frame_id, "index": m.index, "log_time_ns": m.log_time}
        try:
            main = self._view(self.depth_topic, m, intrinsics)
            views, warnings = [], []
            for topic in self.view_topics:
                msgs, stamps = self.by_stamp[topic]
                near = msgs[_nearest(stamps, m.stamp)] if msgs else None
                if near is None or abs(near.stamp - m.stamp) > VIEW_SYNC:
                    warnings.append(f"{topic} has no image within {VIEW_SYNC / 1e9:g} s of this "
                                    "frame's: planned without that camera")
                    continue
                views.append(self._view(topic, near))
        except PairgraspError as exc:
            return BagFrame(self.path, None, error=f"{self.depth_topic} #{m.index}: {exc}",
                            meta=meta)
        return BagFrame(self.path, main, tuple(views), self.extrinsic_format, tuple(warnings),
                        meta=meta)
