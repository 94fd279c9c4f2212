"""What a robot's motion planner needs of a grasp: its orientation as a quaternion, the pre-grasp
and retreat poses along its approach, and every pose in the robot's flange frame.

All poses are 4x4 transforms in the plan's frame (the world frame with an extrinsic). A grasp
pose is ``T_frame_tcp``: the gripper frame of docs/conventions.md (x closing, y = z x x,
z approach), its origin the grasp centre (the tool centre point, TCP). With ``[gripper]
tcp_from_flange`` = T_flange_tcp (the grasp centre in the flange frame, fixed by the hand's
mounting), the flange must go to

    T_frame_flange = T_frame_tcp @ inv(T_flange_tcp)

so that the TCP lands on the grasp. The pre-grasp pose is the grasp pose moved back along its
approach by ``collision.approach_distance`` (the straight approach the collision check cleared);
the retreat pose is the grasp lifted by ``collision.retreat_distance`` against gravity (world +z
when the plan is in the world frame, else the support plane's normal) so that a tilted grasp
leaves its neighbours upwards, or backed off along the approach when neither is known.
Quaternions are (x, y, z, w), unit, w >= 0 (ROS's order).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..config import PlanParams, transform_from_values
from ..reach.collision import lift_direction  # noqa: F401  (re-exported: the exports use it)


def quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w), w >= 0, of rotation matrices R (3, 3) or (k, 3, 3)."""
    q = Rotation.from_matrix(R).as_quat()
    return np.where(q[..., 3:4] < 0, -q, q)


def backed_off(poses: np.ndarray, distance: float) -> np.ndarray:
    """(k, 4, 4) poses moved ``distance`` (m) back along their approach axis (z)."""
    out = np.array(poses, dtype=float, copy=True)
    out[:, :3, 3] -= distance * out[:, :3, 2]
    return out


def lifted(poses: np.ndarray, up: np.ndarray, distance: float) -> np.ndarray:
    """(k, 4, 4) poses moved ``distance`` (m) along ``up``: a unit vector (3,), or one per pose
    (k, 3), a row of NaN meaning back along that pose's approach instead (its lift is blocked)."""
    out = backed_off(poses, distance)
    ups = np.broadcast_to(np.asarray(up, dtype=float), (len(out), 3))
    lift = np.isfinite(ups).all(axis=1)
    out[lift, :3, 3] = np.asarray(poses, dtype=float)[lift, :3, 3] + distance * ups[lift]
    return out


def robot_poses(poses: np.ndarray, params: PlanParams, up=None) -> dict[str, np.ndarray]:
    """The grasps' robot-side poses, (k, 4, 4) each: ``pre_grasp_pose``, ``retreat_pose`` (lifted
    along ``up``, the unit vector against gravity (3,) or one per grasp (k, 3), NaN where that
    grasp's lift is blocked, when given; else, and where blocked, backed off along the
    approach), and with tcp_from_flange set ``pose_flange``, ``pre_grasp_pose_flange``,
    ``retreat_pose_flange``; ``quaternion_xyzw`` (k, 4) of the grasp poses (and
    ``quaternion_xyzw_flange``)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 4, 4)
    cp = params.collision
    if len(poses) == 0:
        return {}
    out = {"quaternion_xyzw": quaternion_xyzw(poses[:, :3, :3]),
           "pre_grasp_pose": backed_off(poses, cp.approach_distance),
           "retreat_pose": backed_off(poses, cp.retreat_distance) if up is None else
           lifted(poses, up, cp.retreat_distance)}
    T_flange_tcp = transform_from_values(params.gripper.tcp_from_flange, "tcp_from_flange")
    if T_flange_tcp is not None:
        inv = np.linalg.inv(T_flange_tcp)
        for key in ("pose", "pre_grasp_pose", "retreat_pose"):
            base = poses if key == "pose" else out[key]
            out[f"{key}_flange"] = base @ inv
        out["quaternion_xyzw_flange"] = quaternion_xyzw(out["pose_flange"][:, :3, :3])
    return out


def joint_values(widths: np.ndarray, gripper) -> np.ndarray:
    """The finger joint's value (the user's URDF's units) at each opening width (m): linear from
    ``joint_open`` at max_opening to ``joint_closed`` at 0."""
    g = gripper
    share = 1.0 - np.clip(np.asarray(widths, dtype=float) / g.max_opening, 0.0, 1.0)
    return g.joint_open + share * (g.joint_closed - g.joint_open)
