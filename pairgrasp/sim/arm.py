"""Arm mode: the Franka Panda from pybullet_data (franka_panda/panda.urdf) with its hand, moved by
pybullet's inverse kinematics through position-controlled joints. Same interface as hand.Hand.

The planner's gripper frame (x closing, z approach, origin the pads' centre) maps onto the
Panda's grasp target link (panda_grasptarget, 0.105 m in front of the hand, between the pads):
the Panda's fingers slide along its hand y axis, so R_hand = [-y | x | z] of the planner's frame.
A parallel grasp is the same grasp turned half a turn about its approach axis (the fingers swap),
so the arm takes whichever of the two its joints reach (``flip``).

``Reach`` is the same Panda in a physics client of its own, kinematics only: the planner's
``reach`` test, which accepts a grasp when inverse kinematics reaches its pre-grasp, grasp, lift
and shake poses with the arm off the table, as a real cell would check a grasp against its robot
before choosing it.
"""
from __future__ import annotations

import numpy as np

from .hand import GRIP_FORCE, Effector, quat_from_matrix
from .world import FRICTION, TIME_STEP, add_table, pybullet

BASE_POSITION = (-0.55, 0.0, 0.0)
EE_LINK = 11            # panda_grasptarget
FINGERS = (9, 10)
ARM_JOINTS = tuple(range(7))
ARM_FORCE = 240.0
REACH_TOL = (0.01, 0.1)  # m, rad: how close IK must get to count as reachable
# the planner's frame -> the Panda hand's: columns [-y, x, z]
R_FIX = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


FLIP = np.diag([-1.0, -1.0, 1.0])   # half a turn about the approach axis (z)


class Unreachable(Exception):
    pass


SHAKE = 0.6    # rad: the shake turns the hand this far each way about the vertical


def turned(T: np.ndarray, angle: float) -> np.ndarray:
    """T turned by ``angle`` about the vertical through its origin (a shake's pose)."""
    from scipy.spatial.transform import Rotation

    out = T.copy()
    out[:3, :3] = Rotation.from_rotvec([0, 0, angle]).as_matrix() @ T[:3, :3]
    return out


def stations(T: np.ndarray, approach_distance: float, lift: float) -> list[np.ndarray]:
    """The poses a grasp at T passes through: pre-grasp (back along the approach), grasp, lift,
    and the shake's two turns at the lift."""
    pre, up = T.copy(), T.copy()
    pre[:3, 3] -= approach_distance * T[:3, 2]
    up[2, 3] += lift
    return [pre, T, up, turned(up, SHAKE), turned(up, -SHAKE)]


def load_panda(p, cid: int):
    """The Panda at BASE_POSITION, its joint limits and rest pose set: (body, lower, upper, rest)."""
    body = p.loadURDF("franka_panda/panda.urdf", BASE_POSITION, useFixedBase=True,
                      physicsClientId=cid)
    info = [p.getJointInfo(body, j, physicsClientId=cid) for j in ARM_JOINTS]
    rest = [0.0, -0.4, 0.0, -2.2, 0.0, 2.0, 0.8]
    for j, q in zip(ARM_JOINTS, rest):
        p.resetJointState(body, j, q, physicsClientId=cid)
    return body, [i[8] for i in info], [i[9] for i in info], rest


def solve_ik(p, cid: int, body: int, lower, upper, rest, T: np.ndarray, *,
             restart: bool = True, start=None) -> list[float]:
    """Joint angles putting the Panda's grasp target at T (the planner's frame, no flip); raises
    Unreachable. pybullet's IK starts from the current joints: a few rounds from its own answer
    converge where one call stops short, and when the current joints lead nowhere the rest pose
    is tried as a second start (``restart``; not along a motion, where a jump to another
    solution would swing the arm). ``start``: joints to start from instead of the current
    ones. The joints are left as they were."""
    from scipy.spatial.transform import Rotation

    orn = quat_from_matrix(T[:3, :3] @ R_FIX)
    ranges = [u - lo for lo, u in zip(lower, upper)]
    saved = [p.getJointState(body, j, physicsClientId=cid)[0] for j in ARM_JOINTS]
    best = (np.inf, np.inf, saved)
    try:
        first = saved if start is None else start
        for q0 in ((first, rest) if restart else (first,)):
            for j, qj in zip(ARM_JOINTS, q0):
                p.resetJointState(body, j, qj, physicsClientId=cid)
            for _ in range(8):
                q = p.calculateInverseKinematics(
                    body, EE_LINK, T[:3, 3].tolist(), orn, lowerLimits=lower, upperLimits=upper,
                    jointRanges=ranges, restPoses=rest, maxNumIterations=200,
                    residualThreshold=1e-6, physicsClientId=cid)[:7]
                # pybullet's IK may step past a joint limit, where the motors cannot follow:
                # judge the pose the limited joints give
                q = list(np.clip(q, lower, upper))
                for j, qj in zip(ARM_JOINTS, q):
                    p.resetJointState(body, j, qj, physicsClientId=cid)
                pos, quat = p.getLinkState(body, EE_LINK, computeForwardKinematics=True,
                                           physicsClientId=cid)[4:6]
                err_p = float(np.linalg.norm(np.asarray(pos) - T[:3, 3]))
                err_r = (Rotation.from_quat(quat) * Rotation.from_quat(orn).inv()).magnitude()
                if (err_p, err_r) < best[:2]:
                    best = (err_p, err_r, list(q))
                if err_p < 1e-3 and err_r < 1e-2:
                    break
            if best[0] <= REACH_TOL[0] and best[1] <= REACH_TOL[1]:
                break
    finally:
        for j, qj in zip(ARM_JOINTS, saved):
            p.resetJointState(body, j, qj, physicsClientId=cid)
    if best[0] > REACH_TOL[0] or best[1] > REACH_TOL[1]:
        raise Unreachable(f"inverse kinematics misses the pose by {best[0]:.3f} m, {best[1]:.2f} rad")
    return best[2]


def reachable_flip(solve, T: np.ndarray, approach_distance: float, lift: float):
    """False or True: the turn of the grasp (unflipped first) whose pre-grasp, grasp, lift and
    shake poses ``solve`` (T, start -> joints, raising Unreachable) all reaches, each from the
    joints of the one before, as the arm will move (the pre-grasp from wherever the arm is,
    start None); None when neither turn does."""
    for flip in (False, True):
        try:
            q = None
            for S in stations(T, approach_distance, lift):
                if flip:
                    S = S.copy()
                    S[:3, :3] = S[:3, :3] @ FLIP
                q = solve(S, q)
            return flip
        except Unreachable:
            continue
    return None


class Reach:
    """The planner's reachability test for the Panda (callable: T (4, 4), world frame -> bool):
    inverse kinematics reaches the pre-grasp, grasp, lift and shake poses, and there the arm keeps
    ``table_clearance`` off the cell's table (the planner's own check covers the hand only)."""

    def __init__(self, approach_distance: float, lift: float, *, table_clearance: float = 0.005):
        p, pd = pybullet()
        self.p = p
        self.cid = p.connect(p.DIRECT)
        p.setAdditionalSearchPath(pd.getDataPath(), physicsClientId=self.cid)
        self.body, self.lower, self.upper, self.rest = load_panda(p, self.cid)
        self.table = add_table(self.cid)
        self.approach_distance, self.lift = approach_distance, lift
        self.table_clearance = table_clearance
        self.calls = self.rejected = 0

    def _solve(self, T, start=None):
        q = solve_ik(self.p, self.cid, self.body, self.lower, self.upper, self.rest, T,
                     restart=start is None, start=start)
        p, cid = self.p, self.cid
        saved = [p.getJointState(self.body, j, physicsClientId=cid)[0] for j in ARM_JOINTS]
        for j, qj in zip(ARM_JOINTS, q):
            p.resetJointState(self.body, j, qj, physicsClientId=cid)
        p.performCollisionDetection(physicsClientId=cid)
        near = [c for c in p.getClosestPoints(self.body, self.table, self.table_clearance,
                                              physicsClientId=cid) if c[3] >= 2]
        for j, qj in zip(ARM_JOINTS, saved):
            p.resetJointState(self.body, j, qj, physicsClientId=cid)
        if near:
            raise Unreachable(f"the arm's link {near[0][3]} comes within {self.table_clearance} m of the table")
        return q

    def __call__(self, T: np.ndarray) -> bool:
        self.calls += 1
        ok = reachable_flip(self._solve, T, self.approach_distance, self.lift) is not None
        self.rejected += not ok
        return ok

    def close(self) -> None:
        self.p.disconnect(self.cid)


class Arm(Effector):
    finger_links = FINGERS

    def __init__(self, cid: int, gripper, T: np.ndarray, *, approach_distance: float = 0.1,
                 lift: float = 0.2):
        """The Panda with its hand at T (the pre-grasp) in the planner's frame; the grasp's turn
        (``flip``) is the one whose whole path (approach, lift) inverse kinematics reaches."""
        p, _ = pybullet()
        self.p, self.cid, self.g = p, cid, gripper
        self.body, self.lower, self.upper, self.rest = load_panda(p, cid)
        for j in FINGERS:
            p.changeDynamics(self.body, j, lateralFriction=FRICTION, physicsClientId=cid)
        grasp = T.copy()
        grasp[:3, 3] += approach_distance * T[:3, 2]
        self.flip = bool(reachable_flip(self._solve_raw, grasp, approach_distance, lift))
        q = self.solve(T)
        for j, qj in zip(ARM_JOINTS, q):
            p.resetJointState(self.body, j, qj, physicsClientId=cid)
        self._hold(q)
        self.T = T.copy()
        self.open()

    # ------------------------------------------------------------------ kinematics
    def _solve_raw(self, T: np.ndarray, start=None) -> list[float]:
        return solve_ik(self.p, self.cid, self.body, self.lower, self.upper, self.rest, T,
                        restart=start is None, start=start)

    def solve(self, T: np.ndarray, restart: bool = True) -> list[float]:
        """Joint angles putting the grasp target at T (planner's frame, turned by ``flip``),
        from the current joints (and, with ``restart``, the rest pose); Unreachable if IK
        cannot."""
        if self.flip:
            T = T.copy()
            T[:3, :3] = T[:3, :3] @ FLIP
        return solve_ik(self.p, self.cid, self.body, self.lower, self.upper, self.rest, T,
                        restart=restart)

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
            self._hold(self.solve(Tw, restart=False))
            for _ in range(8):
                self.p.stepSimulation(physicsClientId=self.cid)
                if on_step is not None and on_step():
                    self.T = Tw
                    return
        self.T = T.copy()

