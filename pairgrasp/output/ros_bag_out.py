"""The grasps of a bag's frames written back as a ROS 2 bag (mcap), to open beside the input in
Foxglove or RViz (docs/ros.md).

Per planned frame (a plan document with ``bag``), stamped with the frame's image stamp and
logged at the image's log time:

- ``/pairgrasp/grasps``: ``geometry_msgs/PoseArray``, best first, in the plan's frame (the base
  frame with tf, the image's frame_id without): the grasp poses (TCP), or the flange's when
  ``[gripper] tcp_from_flange`` is set;
- ``/pairgrasp/markers``: ``visualization_msgs/MarkerArray``: a DELETEALL (the previous frame's
  markers go), each grasp drawn as the configured gripper (two fingers and the palm, CUBE
  markers; the best green, the others orange and see-through), each object's centroid (a
  SPHERE) and its index (a TEXT_VIEW_FACING);
- ``/pairgrasp/plan``: ``std_msgs/String``, the frame's JSON line.

A frame that failed has an empty PoseArray, the DELETEALL, and its JSON line (with ``error``).
The bag is written into a temporary folder beside ``out`` and renamed when complete.
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from ..errors import InvalidParameter
from ..reach.gripper import gripper_boxes
from .robot import quaternion_xyzw

GRASPS_TOPIC = "/pairgrasp/grasps"
MARKERS_TOPIC = "/pairgrasp/markers"
PLAN_TOPIC = "/pairgrasp/plan"
BEST_COLOUR = (0.1, 0.85, 0.2, 0.9)
OTHER_COLOUR = (1.0, 0.55, 0.1, 0.35)
OBJECT_COLOUR = (0.2, 0.5, 1.0, 0.9)
MAX_DRAWN = 10          # grasps drawn per frame (all are in the PoseArray)


class _Messages:
    """The ROS 2 message classes the output uses (rosbags' Humble store)."""

    def __init__(self):
        from rosbags.typesys import Stores, get_typestore

        self.store = get_typestore(Stores.ROS2_HUMBLE)
        self.t = self.store.types

    def header(self, stamp: int, frame_id: str):
        t = self.t
        return t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=stamp // 1_000_000_000,
                                                   nanosec=stamp % 1_000_000_000),
            frame_id=frame_id)

    def pose(self, T: np.ndarray):
        t = self.t
        q = quaternion_xyzw(np.asarray(T, dtype=float)[:3, :3])
        return t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=float(T[0][3]), y=float(T[1][3]), z=float(T[2][3])),
            orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))

    def marker(self, header, key: tuple, kind: int, T, scale, colour, *, action: int = 0,
               text: str = ""):
        """A visualization_msgs/Marker: ``key`` its (namespace, id)."""
        t = self.t
        ns, k = key
        M = t["visualization_msgs/msg/Marker"]
        return M(header=header, ns=ns, id=k, type=kind, action=action, pose=self.pose(T),
                 scale=t["geometry_msgs/msg/Vector3"](x=float(scale[0]), y=float(scale[1]),
                                                      z=float(scale[2])),
                 color=t["std_msgs/msg/ColorRGBA"](r=colour[0], g=colour[1], b=colour[2],
                                                   a=colour[3]),
                 lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
                 frame_locked=False, points=[], colors=[], texture_resource="",
                 texture=t["sensor_msgs/msg/CompressedImage"](header=header, format="",
                                                              data=np.zeros(0, np.uint8)),
                 uv_coordinates=[], text=text, mesh_resource="",
                 mesh_file=t["visualization_msgs/msg/MeshFile"](filename="",
                                                               data=np.zeros(0, np.uint8)),
                 mesh_use_embedded_materials=False)


def _frame_id(doc: dict, frame_id: str | None) -> str:
    """The headers' frame: the image's own frame_id for a plan in the camera's frame, else the
    base frame (``frame_id``; "world" when not named)."""
    frame = (doc.get("scene") or {}).get("frame")
    if frame == "camera" or (frame is None and frame_id is None):
        return doc["bag"]["frame_id"]
    return frame_id or "world"


def grasp_markers(m: _Messages, doc: dict, header, gripper) -> list:
    """The MarkerArray's markers of one frame's plan document (see the module docstring)."""
    M = m.t["visualization_msgs/msg/Marker"]
    out = [m.marker(header, ("", 0), M.CUBE, np.eye(4), (0, 0, 0), (0, 0, 0, 0),
                    action=M.DELETEALL)]
    for k, g in enumerate(doc.get("grasps", [])[:MAX_DRAWN]):
        T = np.asarray(g["pose"], dtype=float)
        colour = BEST_COLOUR if k == 0 else OTHER_COLOUR
        for j, (lo, hi) in enumerate(gripper_boxes(gripper, opening=float(g["width"]))):
            B = np.eye(4)
            B[:3, 3] = (lo + hi) / 2
            out.append(m.marker(header, (f"grasp {k + 1}", j), M.CUBE, T @ B, hi - lo, colour))
    objects = doc.get("objects") or ([{"index": 0, "cluster": doc["object"]["cluster"]}]
                                     if "cluster" in doc.get("object", {}) else [])
    for o in objects:
        T = np.eye(4)
        T[:3, 3] = o["cluster"]["centroid"]
        out.append(m.marker(header, ("objects", 2 * o["index"]), M.SPHERE, T, (0.015,) * 3,
                            OBJECT_COLOUR))
        T[2, 3] = o["cluster"]["bbox_max"][2] + 0.03
        out.append(m.marker(header, ("objects", 2 * o["index"] + 1), M.TEXT_VIEW_FACING, T,
                            (0, 0, 0.025), (1, 1, 1, 1), text=f"object {o['index']}"))
    return out


def write_grasp_bag(out, frames: list[tuple[str, dict]], params, *,
                    frame_id: str | None = None) -> Path:
    """Write ``frames`` (each plan JSON line with its document; those with ``bag``) as the bag
    of the module docstring into the new folder ``out``; ``frame_id`` names the base frame in
    the headers."""
    try:
        from rosbags.rosbag2 import StoragePlugin, Writer
    except ImportError:
        raise InvalidParameter('writing a ROS bag needs the rosbags library: pip install '
                               '"pairgrasp[ros]"') from None
    out = Path(out)
    if out.exists():
        raise InvalidParameter(f"--bag-out {out} exists already: a bag is written into a new folder")
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"   # the bag is tmp/<name>, moved
    shutil.rmtree(tmp, ignore_errors=True)                      # to out when complete
    tmp.mkdir()
    m = _Messages()
    t = m.t
    try:
        with Writer(tmp / out.name, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            conns = {topic: w.add_connection(topic, kind, typestore=m.store) for topic, kind in (
                (GRASPS_TOPIC, "geometry_msgs/msg/PoseArray"),
                (MARKERS_TOPIC, "visualization_msgs/msg/MarkerArray"),
                (PLAN_TOPIC, "std_msgs/msg/String"))}
            for line, doc in frames:
                if "bag" not in doc:
                    continue
                b = doc["bag"]
                header = m.header(int(b["stamp_ns"]), _frame_id(doc, frame_id))
                key = "pose_flange" if doc["grasps"] and "pose_flange" in doc["grasps"][0] else "pose"
                msgs = {GRASPS_TOPIC: t["geometry_msgs/msg/PoseArray"](
                            header=header, poses=[m.pose(g[key]) for g in doc["grasps"]]),
                        MARKERS_TOPIC: t["visualization_msgs/msg/MarkerArray"](
                            markers=grasp_markers(m, doc, header, params.gripper)),
                        PLAN_TOPIC: t["std_msgs/msg/String"](data=line.rstrip("\n"))}
                for topic, msg in msgs.items():
                    w.write(conns[topic], int(b["log_time_ns"]),
                            m.store.serialize_cdr(msg, msg.__msgtype__))
        os.replace(tmp / out.name, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out
