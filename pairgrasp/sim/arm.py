"""Arm mode: the Franka Panda from pybullet_data (franka_panda/panda.urdf) with its hand, moved by
pybullet's inverse kinematics through position-controlled joints. Same interface as hand.Hand.

The planner's gripper frame (x closing, z approach, origin the pads' centre) maps onto the
Panda's grasp target link (panda_grasptarget, 0.105 m in front of the hand, between the pads):
the Panda's fingers slide along its hand y axis, so R_hand = [-y | x | z] of the planner's frame.
A parallel grasp is the same grasp turned half a turn about its approach axis (the fingers swap),
so the arm takes whichever of the two its joints reach (``flip``).

A grasp's motion is one joint path (``joint_path``): inverse kinematics at the Cartesian
waypoints of its approach, lift and shake (sim/path.py), each from the joints of the one before,
with the arm's links off the table. ``Reach`` is the same Panda in a physics client of its own,
kinematics only: the planner's ``reach`` test, which accepts a grasp when its path exists, as a
real cell would check a grasp against its robot before choosing it. ``Arm`` computes the same
path the same way and follows it, so the arm executes what the planner accepted.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .hand import GRIP_FORCE, Effector, quat_from_matrix
from .path import between, stations
from .world import FRICTION, TIME_STEP, add_table, pybullet

BASE_POSITION = (-0.55, 0.0, 0.0)
EE_LINK = 11            # panda_grasptarget
FINGERS = (9, 10)
ARM_JOINTS = tuple(range(7))
ARM_FORCE = 240.0
REACH_TOL = (0.01, 0.1)  # m, rad: how close IK must get to count as reachable
# the planner's frame -> the Panda hand's: columns [-y, x, z]
R_FIX = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


FLIP = np.diag([-1.0, -1.0, 1.0, 1.0])   # half a turn about the approach axis (z), 4x4


class Unreachable(Exception):
    pass


@dataclass(frozen=True)
class Panda:
    """A loaded Panda: pybullet's module ``p``, the client ``cid``, the ``body``, its arm joints'
    ``lower`` and ``upper`` limits and ``rest`` pose (radians)."""

    p: object
    cid: int
    body: int
    lower: list
    upper: list
    rest: list


def load_panda(p, cid: int) -> Panda:
    """The Panda at BASE_POSITION, its joint limits and rest pose set."""
    body = p.loadURDF("franka_panda/panda.urdf", BASE_POSITION, useFixedBase=True,
                      physicsClientId=cid)
    info = [p.getJointInfo(body, j, physicsClientId=cid) for j in ARM_JOINTS]
    rest = [0.0, -0.4, 0.0, -2.2, 0.0, 2.0, 0.8]
    for j, q in zip(ARM_JOINTS, rest):
        p.resetJointState(body, j, q, physicsClientId=cid)
    return Panda(p, cid, body, [i[8] for i in info], [i[9] for i in info], rest)


def solve_ik(arm: Panda, T: np.ndarray, *, restart: bool = True, start=None) -> list[float]:
    """Joint angles putting the Panda's grasp target at T (the planner's frame, no flip); raises
    Unreachable. pybullet's IK starts from the current joints: a few rounds from its own answer
    converge where one call stops short, and when the current joints lead nowhere the rest pose
    is tried as a second start (``restart``; not along a motion, where a jump to another
    solution would swing the arm). ``start``: joints to start from instead of the current
    ones. The joints are left as they were."""
    from scipy.spatial.transform import Rotation

    p, cid, body, lower, upper, rest = arm.p, arm.cid, arm.body, arm.lower, arm.upper, arm.rest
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


TABLE_CLEARANCE = 0.005  # m the arm's links (not the hand) must keep off the table


def solve_clear(arm: Panda, T: np.ndarray, table: int, clearance: float = TABLE_CLEARANCE,
                start=None) -> list[float]:
    """solve_ik (from ``start``; from the current joints and the rest pose when None), and the
    arm there keeps ``clearance`` off the ``table`` body; raises Unreachable. The joints are
    left as they were."""
    p, cid, body = arm.p, arm.cid, arm.body
    q = solve_ik(arm, T, restart=start is None, start=start)
    saved = [p.getJointState(body, j, physicsClientId=cid)[0] for j in ARM_JOINTS]
    for j, qj in zip(ARM_JOINTS, q):
        p.resetJointState(body, j, qj, physicsClientId=cid)
    p.performCollisionDetection(physicsClientId=cid)
    near = [c for c in p.getClosestPoints(body, table, clearance, physicsClientId=cid) if c[3] >= 2]
    for j, qj in zip(ARM_JOINTS, saved):
        p.resetJointState(body, j, qj, physicsClientId=cid)
    if near:
        raise Unreachable(f"the arm's link {near[0][3]} comes within {clearance} m of the table")
    return q


# Cartesian waypoints per motion, each solved by IK from the joints of the one before: the
# reach test and the arm follow the same joint path, so what the planner accepts the arm executes
SEGMENTS = (("approach", 0, 1, 4), ("lift", 1, 2, 4), ("turn", 2, 3, 2), ("swing", 3, 4, 4))


def joint_path(solve, T: np.ndarray, approach_distance: float, lift: float,
               flip: bool = False) -> dict:
    """The arm's joint path for a grasp at T: ``pre`` (the pre-grasp's joints, solved from
    wherever the arm is: start None) and, per SEGMENTS, the joints at each Cartesian waypoint of
    the approach (pre-grasp -> grasp), the lift, the shake's first turn (lift -> turned +SHAKE)
    and its swing (+SHAKE -> -SHAKE), each solved from the joints before it. ``solve``: (T,
    start) -> joints, raising Unreachable. ``flip``: the grasp turned half a turn about its
    approach (the same parallel grasp, fingers swapped)."""
    poses = stations(T, approach_distance, lift)
    if flip:
        poses = [S @ FLIP for S in poses]
    path = {"pre": [solve(poses[0], None)]}
    q = path["pre"][0]
    for name, i, j, n in SEGMENTS:
        path[name] = []
        for a in np.arange(1, n + 1) / n:
            q = solve(between(poses[i], poses[j], a), q)
            path[name].append(q)
    return path


def reachable_flip(solve, T: np.ndarray, approach_distance: float, lift: float):
    """(flip, path): the turn of the grasp (unflipped first) whose whole joint_path ``solve``
    reaches, and that path; raises the unflipped turn's Unreachable when neither does."""
    try:
        return False, joint_path(solve, T, approach_distance, lift, False)
    except Unreachable as first:
        try:
            return True, joint_path(solve, T, approach_distance, lift, True)
        except Unreachable:
            raise first from None


class _PandaIK:
    """IK of a loaded Panda (``panda``) with its arm kept ``table_clearance`` off the ``table``: the one solver Reach and Arm share."""

    table_clearance = TABLE_CLEARANCE

    def _solve(self, T: np.ndarray, start=None) -> list[float]:
        return solve_clear(self.panda, T, self.table, self.table_clearance, start)


class Reach(_PandaIK):
    """The planner's reachability test for the Panda (callable: T (4, 4), world frame -> bool):
    the grasp's joint_path exists for one of its two turns, the arm keeping ``table_clearance``
    off the cell's table at every waypoint (the planner's own check covers the hand only)."""

    def __init__(self, approach_distance: float, lift: float, *,
                 table_clearance: float = TABLE_CLEARANCE):
        p, pd = pybullet()
        self.p = p
        self.cid = p.connect(p.DIRECT)
        p.setAdditionalSearchPath(pd.getDataPath(), physicsClientId=self.cid)
        self.panda = load_panda(p, self.cid)
        self.body = self.panda.body
        self.table = add_table(self.cid)
        self.approach_distance, self.lift = approach_distance, lift
        self.table_clearance = table_clearance
        self.calls = self.rejected = 0

    def __call__(self, T: np.ndarray) -> bool:
        self.calls += 1
        try:
            reachable_flip(self._solve, T, self.approach_distance, self.lift)
            return True
        except Unreachable:
            self.rejected += 1
            return False

    def close(self) -> None:
        self.p.disconnect(self.cid)


class Arm(_PandaIK, Effector):
    """The Panda holding its hand at the pre-grasp of the grasp T (the planner's frame), ready to
    follow the grasp's joint_path: the turn (``flip``) and path the planner's Reach test
    accepted, computed the same way, with the arm off the ``table``. Raises Unreachable when
    neither turn's path is reachable."""

    finger_links = tuple((j,) for j in FINGERS)

    def __init__(self, cid: int, gripper, T: np.ndarray, *, table: int,
                 approach_distance: float = 0.1, lift: float = 0.2):
        p, _ = pybullet()
        self.p, self.cid, self.g, self.table = p, cid, gripper, table
        self.panda = load_panda(p, cid)
        self.body = self.panda.body
        for j in FINGERS:
            p.changeDynamics(self.body, j, lateralFriction=FRICTION, physicsClientId=cid)
        self.flip, self.path = reachable_flip(self._solve, T, approach_distance, lift)
        self.q = list(self.path["pre"][0])
        for j, qj in zip(ARM_JOINTS, self.q):
            p.resetJointState(self.body, j, qj, physicsClientId=cid)
        self._hold(self.q)
        self.open()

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
    def follow(self, waypoints, duration: float, on_step=None) -> bool:
        """Move through the joint ``waypoints`` in ``duration`` s, the commanded joints
        interpolated linearly at every time step; False when ``on_step`` stopped it."""
        steps = max(1, int(round(duration / TIME_STEP / len(waypoints))))
        for q1 in waypoints:
            q0 = np.asarray(self.q, dtype=float)
            for k in range(1, steps + 1):
                q = q0 + (np.asarray(q1) - q0) * k / steps
                self._hold(q)
                self.p.stepSimulation(physicsClientId=self.cid)
                if on_step is not None and on_step():
                    self.q = list(q)
                    return False
            self.q = list(q1)
        return True

    def approach(self, duration: float, on_step=None) -> None:
        self.follow(self.path["approach"], duration, on_step)

    def lift(self, duration: float) -> None:
        self.follow(self.path["lift"], duration)

    def shake(self, turns: int, duration: float) -> None:
        swing, back = self.path["swing"], self.path["swing"][::-1][1:] + [self.path["turn"][-1]]
        self.follow(self.path["turn"], duration)
        for k in range(turns):
            self.follow(swing, duration)
            if k < turns - 1:
                self.follow(back, duration)
        self.follow([self.path["lift"][-1]], duration)
