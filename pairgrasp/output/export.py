"""Exports of a GraspSet to the formats other tools read (conversions in docs/conventions.md).

- GraspNet-1Billion's ``GraspGroup`` array (graspnetAPI): (k, 17) float64 rows
  [score, width, height, depth, R (9, row-major), translation (3), object_id]. GraspNet's gripper
  frame has x = approach, y = closing (width) direction, z = x cross y; ours has x = closing,
  z = approach, y = z cross x, so R_graspnet = [z | x | y] of ours (columns). translation = our
  grasp centre (between the pads), depth = how far the fingertips reach beyond it (our
  tip_depth), height = the pad width (finger_thickness), width = the contact width, score = our
  0-100 score / 100.
- Poses: the (k, 4, 4) matrices T_frame_gripper, as a .npy array, or in JSON with the frame,
  scores, widths and objects.
- ``ros-poses``: a list shaped like ``geometry_msgs/PoseStamped`` (header.frame_id,
  pose.position, pose.orientation x y z w), each with pairgrasp's ``rank``, ``score``, opening
  ``width`` (m) and ``pre_grasp_pose`` (a PoseStamped too) beside them, YAML or JSON.
- ``moveit-grasps``: a list shaped like ``moveit_msgs/Grasp`` (id, grasp_pose, grasp_quality,
  pre_grasp_approach, post_grasp_retreat, post_place_retreat, max_contact_force 0, and the
  postures as trajectory_msgs/JointTrajectory points when ``[gripper] finger_joint`` names the
  hand's joint: open at ``joint_open``, closed to the grasp's width (robot.joint_values); empty
  otherwise), YAML or JSON. ``grasp_quality`` is the score / 100, capped by the one before it
  (less 1e-6), so that sorting by it keeps pairgrasp's order (``grasps[0]`` first); the retreat
  is a lift against gravity where the plan knows it (robot.py), else back along the approach.

In the ROS/MoveIt shapes the pose is the flange's when ``[gripper] tcp_from_flange`` is set (the
pose of the link MoveIt's end effector is attached to), else the grasp centre's; the approach
and retreat directions are unit vectors in the same frame as the pose (header.frame_id).
"""
from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._common import write_atomic
from ..errors import InvalidParameter
from .formats import FORMATS, SUFFIXES  # noqa: F401  (re-exported)

GRASPNET_COLUMNS = 17


def to_graspnet(grasps, gripper, *, object_id=-1) -> np.ndarray:
    """(k, 17) GraspNet GraspGroup array of ``grasps`` (a GraspSet); object_id: one for all, or
    (k,) one per grasp."""
    k = len(grasps)
    R_ours = grasps.poses[:, :3, :3]
    R_gn = np.stack([R_ours[:, :, 2], R_ours[:, :, 0], R_ours[:, :, 1]], axis=2)
    out = np.zeros((k, GRASPNET_COLUMNS))
    out[:, 0] = grasps.scores / 100.0
    out[:, 1] = grasps.widths
    out[:, 2] = gripper.finger_thickness
    out[:, 3] = gripper.tip_depth
    out[:, 4:13] = R_gn.reshape(k, 9)
    out[:, 13:16] = grasps.poses[:, :3, 3]
    out[:, 16] = object_id
    return out


def poses_from_graspnet(array: np.ndarray) -> np.ndarray:
    """(k, 4, 4) poses in pairgrasp's gripper convention from a (k, 17) GraspNet array."""
    a = np.asarray(array, dtype=np.float64).reshape(-1, GRASPNET_COLUMNS)
    R_gn = a[:, 4:13].reshape(-1, 3, 3)
    T = np.zeros((len(a), 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = R_gn[:, :, 1], R_gn[:, :, 2], R_gn[:, :, 0]
    T[:, :3, 3] = a[:, 13:16]
    T[:, 3, 3] = 1.0
    return T


def _save_npy(path: Path, array: np.ndarray) -> None:
    """``array`` as .npy bytes, written atomically to exactly ``path`` (np.save given a name
    would add ".npy" to g.NPY)."""
    buf = io.BytesIO()
    np.save(buf, array)
    write_atomic(path, buf.getvalue())


def _header(frame: str) -> dict:
    """std_msgs/Header (ROS 2: no seq); the stamp left 0 (the plan has no clock)."""
    return {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame}


def _pose_msg(T: np.ndarray, q: np.ndarray, frame: str) -> dict:
    """geometry_msgs/PoseStamped's fields for the 4x4 T with quaternion q (x, y, z, w)."""
    return {"header": _header(frame),
            "pose": {"position": dict(zip("xyz", (float(v) for v in T[:3, 3]))),
                     "orientation": dict(zip("xyzw", (float(v) for v in q)))}}


def _translation(direction: np.ndarray, distance: float, frame: str) -> dict:
    """moveit_msgs/GripperTranslation's fields."""
    return {"direction": {"header": _header(frame),
                          "vector": dict(zip("xyz", (float(v) for v in direction)))},
            "desired_distance": float(distance), "min_distance": float(distance)}


def _posture(frame: str, gripper, width: float | None) -> dict:
    """trajectory_msgs/JointTrajectory of the hand's finger joint at ``width`` (None: open), or
    an empty one when ``[gripper] finger_joint`` is not set."""
    from .robot import joint_values

    if not gripper.finger_joint:
        return {"header": _header(frame), "joint_names": [], "points": []}
    value = gripper.joint_open if width is None else float(joint_values([width], gripper)[0])
    return {"header": _header(frame), "joint_names": [gripper.finger_joint],
            "points": [{"positions": [float(value)], "velocities": [], "accelerations": [],
                        "effort": [], "time_from_start": {"sec": 1, "nanosec": 0}}]}


def ros_messages(fmt: str, grasps, params, frame: str, up=None, frame_id: str | None = None
                 ) -> list[dict]:
    """The grasps as ``ros-poses`` or ``moveit-grasps`` (see the module docstring); ``up``:
    the unit vector against gravity in the plan's frame (robot.lift_direction), ``frame_id``
    the name in the headers (default the plan's frame name)."""
    from .robot import robot_poses

    robot = robot_poses(grasps.poses, params, up)
    flange = "pose_flange" in robot
    poses = robot["pose_flange"] if flange else grasps.poses
    quats = robot["quaternion_xyzw_flange"] if flange else robot.get("quaternion_xyzw")
    pre = robot.get("pre_grasp_pose_flange" if flange else "pre_grasp_pose")
    name = frame_id or frame
    lifts = None if up is None else np.broadcast_to(np.asarray(up, dtype=float), (len(grasps), 3))
    out, quality = [], np.inf
    for k in range(len(grasps)):
        msg = _pose_msg(poses[k], quats[k], name)
        if fmt == "ros-poses":
            pre_q = quats[k]            # the pre-grasp keeps the grasp's orientation
            out.append({**msg, "rank": k + 1, "score": float(grasps.scores[k]),
                        "width": float(grasps.widths[k]),
                        "pre_grasp_pose": _pose_msg(pre[k], pre_q, name)})
            continue
        z = grasps.poses[k][:3, 2]
        cp = params.collision
        quality = min(float(grasps.scores[k]) / 100.0, quality - 1e-6)
        lift = None if lifts is None else lifts[k]
        retreat = -z if lift is None or not np.isfinite(lift).all() else lift
        out.append({"id": f"grasp_{k + 1}",
                    "pre_grasp_posture": _posture(name, params.gripper, None),
                    "grasp_posture": _posture(name, params.gripper, float(grasps.widths[k])),
                    "grasp_pose": msg,
                    "grasp_quality": quality,
                    "pre_grasp_approach": _translation(z, cp.approach_distance, name),
                    "post_grasp_retreat": _translation(retreat, cp.retreat_distance, name),
                    "post_place_retreat": _translation(-z, cp.retreat_distance, name),
                    "max_contact_force": 0.0, "allowed_touch_objects": []})
    return out


def _text(path: Path, data) -> bytes:
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        return yaml.safe_dump(data, sort_keys=False).encode()
    return (json.dumps(data, indent=1) + "\n").encode()


def check_export_path(path: str | Path, fmt: str) -> None:
    """The format exists and the file's ending fits it (InvalidParameter otherwise)."""
    if fmt not in FORMATS:
        raise InvalidParameter(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if Path(path).suffix.lower() not in SUFFIXES[fmt]:
        raise InvalidParameter(f"--format {fmt} writes a {' or '.join(SUFFIXES[fmt])} file, "
                               f"got {Path(path).name}")


@dataclass(frozen=True)
class ExportFrame:
    """The frame an export's poses are in: its ``name`` (the plan's: world, camera, cloud), the
    unit vector against gravity in it (``up``, robot.lift_direction; None: not known) and the
    name the ROS headers give it (``frame_id``; None: ``name``)."""

    name: str = "world"
    up: object = None
    frame_id: str | None = None


def write_export(path: str | Path, fmt: str, grasps, gripper, *, object_id=-1, params=None,
                 frame: "str | ExportFrame" = "world") -> None:
    """Write ``grasps`` as ``fmt`` (FORMATS; the file ending per SUFFIXES) to ``path``; ``params``
    (PlanParams, for the ROS/MoveIt shapes: distances and the flange) and ``frame`` (its name,
    or an ExportFrame: the name in the poses JSON, the ROS headers' frame_id, the retreat's
    lift)."""
    where = ExportFrame(frame) if isinstance(frame, str) else frame
    frame = where.name
    path = Path(path)
    check_export_path(path, fmt)
    if fmt == "graspnet":
        _save_npy(path, to_graspnet(grasps, gripper, object_id=object_id))
    elif fmt == "poses":
        if path.suffix.lower() == ".npy":
            _save_npy(path, grasps.poses)
        else:
            objects = np.broadcast_to(np.asarray(object_id), (len(grasps),))
            write_atomic(path, _text(path, {
                "schema": "pairgrasp.poses/1", "frame": frame,
                "poses": grasps.poses.tolist(), "scores": grasps.scores.tolist(),
                "widths": grasps.widths.tolist(), "objects": [int(v) for v in objects]}))
    else:
        from ..config import PlanParams

        write_atomic(path, _text(path, ros_messages(fmt, grasps, params or PlanParams(), frame,
                                                    where.up, where.frame_id)))
