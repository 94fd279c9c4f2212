"""A floating parallel gripper built from the same GripperParams the planner uses (the palm and
two prismatic fingers as boxes, see pairgrasp/gripper.py), moved kinematically through a fixed
constraint and closed by force-limited finger motors.

Its base frame is the gripper frame of docs/conventions.md: x closing, z approach, origin at the
pads' centres (the grasp centre).
"""
from __future__ import annotations

import numpy as np

from .cell import NOMINAL, Cell
from .path import between, eased, stations, tilts
from .world import TIME_STEP, pybullet

GRIP_FORCE = 70.0        # N per finger motor: the Panda hand's continuous force (arm mode)
CLOSE_SPEED = 0.05       # m/s per finger
MOVE_FORCE = 2000.0      # N, what the arm may exert to move the hand
COUPLING_FORCE = 500.0   # N the linkage between the fingers may carry
PAD_RADIUS = 0.002       # m, the spheres that make a finger's pad
PAD_GRID = (3, 7)        # spheres across the finger's thickness and along its length


def quat_from_matrix(R: np.ndarray) -> list[float]:
    """pybullet's (x, y, z, w) quaternion from a rotation matrix (converted here only)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat().tolist()  # scipy uses (x, y, z, w) too


class Effector:
    """What the trial needs of any gripper in the world: waiting, and finger contacts.
    Subclasses set ``p``, ``cid``, ``body`` and ``finger_links``, and move through the grasp's
    path (sim/path.py) with ``approach``, ``lift`` and ``shake``."""

    finger_links: tuple = ((0,), (1,))     # each finger's links

    def wait(self, duration: float, until=None) -> None:
        for _ in range(max(1, int(round(duration / TIME_STEP)))):
            self.p.stepSimulation(physicsClientId=self.cid)
            if until is not None and until():
                return

    def touching(self, body: int) -> tuple[bool, bool]:
        """Whether each finger (the tuple of links it is made of) touches ``body``."""
        return tuple(any(self.p.getContactPoints(self.body, body, j, -1, physicsClientId=self.cid)
                         for j in f) for f in self.finger_links)

    def touches(self, body: int) -> bool:
        return bool(self.p.getContactPoints(self.body, body, physicsClientId=self.cid))


# pybullet's createCollisionShapeArray keeps the first 16 shapes of a compound and drops the rest
# without a word: a finger's own compound holds its box and 15 pad spheres, and the other 6 of its
# 3 x 7 grid go on a child link (sessions 6-34 lost them: the cell pads-15)
MAX_COMPOUND = 16


def _pad_spheres(g, side: float, half, fz: float) -> list:
    """The pad's PAD_GRID sphere centres in the finger's frame, row by row across its width."""
    o, r = g.max_opening, PAD_RADIUS
    x_pad = side * (o / 2 + r)
    ys = np.linspace(-(half[1] - r), half[1] - r, PAD_GRID[0])
    zs = np.linspace(fz + half[2] - r, fz - half[2] + r, PAD_GRID[1])
    return [[x_pad, float(y), float(z)] for y in ys for z in zs]


def _spheres_shape(p, cid, centres) -> int:
    """A compound of PAD_RADIUS spheres at ``centres`` (at most MAX_COMPOUND)."""
    n = len(centres)
    return p.createCollisionShapeArray(
        [p.GEOM_SPHERE] * n, radii=[PAD_RADIUS] * n, collisionFramePositions=centres,
        collisionFrameOrientations=[[0, 0, 0, 1]] * n, physicsClientId=cid)


def _finger_shape(p, cid, g, side: float, half, fz: float, spheres) -> int:
    """One finger's collision shape: its box, recessed by PAD_RADIUS behind the pad's plane, and
    ``spheres`` (at most MAX_COMPOUND - 1 of _pad_spheres' grid), whose inner surfaces lie in
    that plane (x = side * opening / 2). A real pad presses over a patch; a box on a convex hull
    gets one or two of Bullet's contact points, which let a held object pivot about the closing
    line and squeeze it askew. The spheres give each touching part of the pad its own contact
    point."""
    o, r = g.max_opening, PAD_RADIUS
    x_box = side * (o / 2 + g.finger_width / 2 + r)
    n = 1 + len(spheres)
    return p.createCollisionShapeArray(
        [p.GEOM_BOX] + [p.GEOM_SPHERE] * len(spheres),
        halfExtents=[half] + [[0, 0, 0]] * len(spheres), radii=[0.0] + [r] * len(spheres),
        collisionFramePositions=[[x_box, 0.0, fz]] + spheres,
        collisionFrameOrientations=[[0, 0, 0, 1]] * n, physicsClientId=cid)


def _finger_links(p, cid, fingers, rests) -> dict:
    """createMultiBody's link lists for the two fingers (prismatic, closing along +-x);
    ``fingers``: their (collision shapes, visual shapes, inertial frame positions); ``rests``:
    each finger's pad spheres beyond its own compound's, on fixed child links of that finger
    (MAX_COMPOUND to a link), so that the pad has every sphere of its grid."""
    fcol, fvis, inertial = fingers
    links = dict(linkMasses=[0.05, 0.05], linkCollisionShapeIndices=list(fcol),
                 linkVisualShapeIndices=list(fvis), linkPositions=[[0, 0, 0]] * 2,
                 linkOrientations=[[0, 0, 0, 1]] * 2, linkInertialFramePositions=list(inertial),
                 linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2, linkParentIndices=[0, 0],
                 linkJointTypes=[p.JOINT_PRISMATIC] * 2, linkJointAxis=[[1, 0, 0], [-1, 0, 0]])
    for k, rest in enumerate(rests):
        for at in range(0, len(rest), MAX_COMPOUND):
            chunk = rest[at:at + MAX_COMPOUND]
            for key, value in (("linkMasses", 0.001), ("linkVisualShapeIndices", -1),
                               ("linkPositions", [0, 0, 0]), ("linkOrientations", [0, 0, 0, 1]),
                               ("linkInertialFramePositions", chunk[0]),
                               ("linkInertialFrameOrientations", [0, 0, 0, 1]),
                               ("linkParentIndices", k + 1), ("linkJointTypes", p.JOINT_FIXED),
                               ("linkJointAxis", [0, 0, 1])):
                links[key].append(value)
            links["linkCollisionShapeIndices"].append(_spheres_shape(p, cid, chunk))
    return links


def _fingers(p, cid, body: int) -> tuple[tuple, tuple]:
    """(the two fingers' prismatic joints, each finger's links: its own and its fixed
    children's). pybullet orders a body's links depth first, so a finger's child comes right
    after it."""
    joints, parts = [], []
    for j in range(p.getNumJoints(body, physicsClientId=cid)):
        info = p.getJointInfo(body, j, physicsClientId=cid)
        if info[2] == p.JOINT_PRISMATIC:
            joints.append(j)
            parts.append([j])
        else:
            next(f for f in parts if info[16] in f).append(j)
    return tuple(joints), tuple(tuple(f) for f in parts)


class Hand(Effector):
    """The floating hand at the pre-grasp of the grasp T (its frame), moved kinematically: the
    ``gripper`` as described to the planner, built as the ``cell`` has it (its force, friction
    and the fingers' real length, sim/cell.py)."""

    def __init__(self, cid: int, gripper, T: np.ndarray, *, approach_distance: float = 0.1,
                 lift: float = 0.2, cell: Cell = NOMINAL):
        p, _ = pybullet()
        self.p, self.cid = p, cid
        self.g = g = cell.real_gripper(gripper)
        self.force = cell.grip_force
        self.eased = cell.eased
        self.poses = stations(T, approach_distance, lift)
        self.tilts = tilts(self.poses[2], cell.tilt_shake) if cell.tilt_shake else []
        T = self.poses[0]
        o = g.max_opening
        z_base = g.tip_depth - g.finger_length
        palm_half = [g.palm_span / 2, g.palm_width / 2, g.palm_depth / 2]
        palm_c = [0.0, 0.0, z_base - g.palm_depth / 2]
        fing_half = [g.finger_width / 2, g.finger_thickness / 2, g.finger_length / 2]
        fz = g.tip_depth - g.finger_length / 2
        col = p.createCollisionShape
        vis = p.createVisualShape
        palm_col = col(p.GEOM_BOX, halfExtents=palm_half, collisionFramePosition=palm_c, physicsClientId=cid)
        palm_vis = vis(p.GEOM_BOX, halfExtents=palm_half, visualFramePosition=palm_c,
                       rgbaColor=[0.2, 0.2, 0.25, 1], physicsClientId=cid)
        fl = [-(o / 2 + g.finger_width / 2), 0.0, fz]
        fr = [o / 2 + g.finger_width / 2, 0.0, fz]
        grids = [_pad_spheres(g, side, fing_half, fz) for side in (-1.0, 1.0)]
        fcol = [_finger_shape(p, cid, g, side, fing_half, fz, grid[:MAX_COMPOUND - 1])
                for side, grid in zip((-1.0, 1.0), grids)]
        # the spheres past the finger's own compound: on child links, or lost (pads-15)
        rests = [grid[MAX_COMPOUND - 1:] if cell.full_pads else [] for grid in grids]
        fvis = [vis(p.GEOM_BOX, halfExtents=fing_half, visualFramePosition=c,
                    rgbaColor=[0.3, 0.3, 0.35, 1], physicsClientId=cid) for c in (fl, fr)]
        self.body = p.createMultiBody(
            baseMass=0.8, baseCollisionShapeIndex=palm_col, baseVisualShapeIndex=palm_vis,
            basePosition=T[:3, 3].tolist(), baseOrientation=quat_from_matrix(T[:3, :3]),
            physicsClientId=cid,
            **_finger_links(p, cid, (fcol, fvis, (fl, fr)), rests))
        self.joints, self.finger_links = _fingers(p, cid, self.body)
        for j in sum(self.finger_links, ()):       # each finger's links (a finger's joint first)
            limits = dict(jointLowerLimit=0.0, jointUpperLimit=o / 2) if j in self.joints else {}
            p.changeDynamics(self.body, j, lateralFriction=cell.friction, physicsClientId=cid,
                             **limits)
            if cell.torsion > 0:
                p.changeDynamics(self.body, j, spinningFriction=cell.torsion, physicsClientId=cid)
        p.changeDynamics(self.body, -1, lateralFriction=cell.friction, physicsClientId=cid)
        if cell.coupled:
            # the fingers move as one (the 2F-85's linkage, the Panda's mimic joint): a gear
            # between the two prismatic joints keeps their openings equal
            gear = p.createConstraint(self.body, self.joints[0], self.body, self.joints[1],
                                      p.JOINT_GEAR, [1, 0, 0],
                                      [0, 0, 0], [0, 0, 0], physicsClientId=cid)
            p.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=COUPLING_FORCE,
                               physicsClientId=cid)
        self.cons = p.createConstraint(self.body, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
                                       T[:3, 3].tolist(), childFrameOrientation=quat_from_matrix(T[:3, :3]),
                                       physicsClientId=cid)
        p.changeConstraint(self.cons, maxForce=MOVE_FORCE, physicsClientId=cid)
        self.T = T.copy()
        self.open()

    # ------------------------------------------------------------------ fingers
    def open(self) -> None:
        for j in self.joints:
            self.p.resetJointState(self.body, j, 0.0, physicsClientId=self.cid)
            self.p.setJointMotorControl2(self.body, j, self.p.POSITION_CONTROL, targetPosition=0.0,
                                         force=self.force, physicsClientId=self.cid)

    def close(self) -> None:
        for j in self.joints:
            self.p.setJointMotorControl2(self.body, j, self.p.VELOCITY_CONTROL,
                                         targetVelocity=CLOSE_SPEED, force=self.force,
                                         physicsClientId=self.cid)

    def opening(self) -> float:
        """The current distance between the finger pads, metres."""
        q = [self.p.getJointState(self.body, j, physicsClientId=self.cid)[0] for j in self.joints]
        return self.g.max_opening - q[0] - q[1]

    def finger_speed(self) -> float:
        return max(abs(self.p.getJointState(self.body, j, physicsClientId=self.cid)[1])
                   for j in self.joints)

    # ------------------------------------------------------------------ motion
    def move_to(self, T: np.ndarray, duration: float, on_step=None) -> None:
        """Move the hand's frame to T along a straight line (and slerp), in ``duration`` s: at
        constant speed from the first step, or starting and stopping at rest (the cell's
        ``eased``)."""
        steps = max(1, int(round(duration / TIME_STEP)))
        for k in range(1, steps + 1):
            Tk = between(self.T, T, eased(k / steps) if self.eased else k / steps)
            self.p.changeConstraint(self.cons, Tk[:3, 3].tolist(), quat_from_matrix(Tk[:3, :3]),
                                    maxForce=MOVE_FORCE, physicsClientId=self.cid)
            self.p.stepSimulation(physicsClientId=self.cid)
            if on_step is not None and on_step():
                break
        self.T = T.copy()

    def approach(self, duration: float, on_step=None) -> None:
        self.move_to(self.poses[1], duration, on_step)

    def lift(self, duration: float) -> None:
        self.move_to(self.poses[2], duration)

    def shake(self, turns: int, duration: float) -> None:
        """``turns`` turns about the vertical each way, then the cell's tilts, each followed by
        the way back to the lift pose."""
        for _ in range(turns):
            self.move_to(self.poses[3], duration)
            self.move_to(self.poses[4], duration)
        self.move_to(self.poses[2], duration)
        for k in range(0, len(self.tilts), 2):
            self.move_to(self.tilts[k], duration)
            self.move_to(self.tilts[k + 1], 2 * duration)
            self.move_to(self.poses[2], duration)

