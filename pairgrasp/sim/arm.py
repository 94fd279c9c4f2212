"""Arm mode: the Franka Panda from pybullet_data (franka_panda/panda.urdf) with its hand, moved by
pybullet's inverse kinematics through position-controlled joints. Same interface as hand.Hand.

The planner's gripper frame (x closing, z approach, origin the pads' centre) maps onto the
Panda's grasp target link (panda_grasptarget, 0.105 m in front of the hand, between the pads):
the Panda's fingers slide along its hand y axis, so R_hand = [-y | x | z] of the planner's frame.
"""
from __future__ import annotations

import numpy as np

from .hand import GRIP_FORCE, Effector, quat_from_matrix
from .world import FRICTION, TIME_STEP, pybullet

BASE_POSITION = (-0.55, 0.0, 0.0)
EE_LINK = 11            # panda_grasptarget
FINGERS = (9, 10)
ARM_JOINTS = tuple(range(7))
ARM_FORCE = 240.0
REACH_TOL = (0.01, 0.1)  # m, rad: how close IK must get to count as reachable
# the planner's frame -> the Panda hand's: columns [-y, x, z]
R_FIX = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


class Unreachable(Exception):
    pass


class Arm(Effector):
    finger_links = FINGERS

    def __init__(self, cid: int, gripper, T: np.ndarray):
        p, _ = pybullet()
        self.p, self.cid, self.g = p, cid, gripper
        self.body = p.loadURDF("franka_panda/panda.urdf", BASE_POSITION, useFixedBase=True,
                               physicsClientId=cid)
        for j in FINGERS:
            p.changeDynamics(self.body, j, lateralFriction=FRICTION, physicsClientId=cid)
        info = [p.getJointInfo(self.body, j, physicsClientId=cid) for j in ARM_JOINTS]
        self.lower = [i[8] for i in info]
        self.upper = [i[9] for i in info]
        self.rest = [0.0, -0.4, 0.0, -2.2, 0.0, 2.0, 0.8]
        for j, q in zip(ARM_JOINTS, self.rest):
            p.resetJointState(self.body, j, q, physicsClientId=cid)
        q = self.solve(T)
        for j, qj in zip(ARM_JOINTS, q):
            p.resetJointState(self.body, j, qj, physicsClientId=cid)
        self._hold(q)
        self.T = T.copy()
        self.open()

    # ------------------------------------------------------------------ kinematics
    def solve(self, T: np.ndarray) -> list[float]:
        """Joint angles putting the grasp target at T (planner's frame); Unreachable if IK cannot."""
        from scipy.spatial.transform import Rotation

        p = self.p
        orn = quat_from_matrix(T[:3, :3] @ R_FIX)
        ranges = [u - lo for lo, u in zip(self.lower, self.upper)]
        saved = [p.getJointState(self.body, j, physicsClientId=self.cid)[0] for j in ARM_JOINTS]
        err_p = err_r = np.inf
        try:
            # pybullet's IK starts from the current joints: a few rounds from its own answer
            # converge where one call stops short
            for _ in range(8):
                q = p.calculateInverseKinematics(
                    self.body, EE_LINK, T[:3, 3].tolist(), orn, lowerLimits=self.lower,
                    upperLimits=self.upper, jointRanges=ranges, restPoses=self.rest,
                    maxNumIterations=200, residualThreshold=1e-6, physicsClientId=self.cid)[:7]
                for j, qj in zip(ARM_JOINTS, q):
                    p.resetJointState(self.body, j, qj, physicsClientId=self.cid)
                pos, quat = p.getLinkState(self.body, EE_LINK, computeForwardKinematics=True,
                                           physicsClientId=self.cid)[4:6]
                err_p = float(np.linalg.norm(np.asarray(pos) - T[:3, 3]))
                err_r = (Rotation.from_quat(quat) * Rotation.from_quat(orn).inv()).magnitude()
                if err_p < 1e-3 and err_r < 1e-2:
                    break
        finally:
            for j, qj in zip(ARM_JOINTS, saved):
                p.resetJointState(self.body, j, qj, physicsClientId=self.cid)
        if err_p > REACH_TOL[0] or err_r > REACH_TOL[1]:
            raise Unreachable(f"inverse kinematics misses the pose by {err_p:.3f} m, {err_r:.2f} rad")
        return list(q)

    def _hold(self, q) -> None:
        self.p.setJointMotorControlArray(self.body, list(ARM_JOINTS), self.p.POSITION_CONTROL,
                                         targetPositions=list(q), forces=[ARM_FORCE] * 7,
                                         physicsClientId=self.cid)

    # ------------------------------------------------------------------ fingers
    def open(self) -> None:
        for j in FINGERS:
            self.p.resetJointState(self.body, j, 0.04, physicsClientId=self.cid)
            self.p.setJointMotorControl2(self.body, j, self.p.POSITION_CONTROL, targetPosition=0.04,
                                         force=GRIP_FORCE, physicsClientId=self.cid)

    def close(self) -> None:
        for j in FINGERS:
            self.p.setJointMotorControl2(self.body, j, self.p.VELOCITY_CONTROL, targetVelocity=-0.05,
                                         force=GRIP_FORCE, physicsClientId=self.cid)

    def opening(self) -> float:
        return sum(self.p.getJointState(self.body, j, physicsClientId=self.cid)[0] for j in FINGERS)

    def finger_speed(self) -> float:
        return max(abs(self.p.getJointState(self.body, j, physicsClientId=self.cid)[1]) for j in FINGERS)

    # ------------------------------------------------------------------ motion
    def move_to(self, T: np.ndarray, duration: float, on_step=None) -> None:
        """Straight-line Cartesian motion to T: IK at waypoints, joints position-controlled."""
        from scipy.spatial.transform import Rotation, Slerp

        steps = max(1, int(round(duration / TIME_STEP)))
        waypoints = max(1, steps // 8)
        rots = Slerp([0, 1], Rotation.from_matrix([self.T[:3, :3], T[:3, :3]]))
        p0, p1 = self.T[:3, 3], T[:3, 3]
        for w in range(1, waypoints + 1):
            a = w / waypoints
            Tw = np.eye(4)
            Tw[:3, :3] = rots([a]).as_matrix()[0]
            Tw[:3, 3] = (1 - a) * p0 + a * p1
            self._hold(self.solve(Tw))
            for _ in range(8):
                self.p.stepSimulation(physicsClientId=self.cid)
                if on_step is not None and on_step():
                    self.T = Tw
                    return
        self.T = T.copy()

