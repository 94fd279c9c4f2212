"""One simulated grasp trial: settle an object on the table, look at it with a random eye-to-hand
depth camera, plan from the depth image alone (in the two-cameras cell, from it and a second
camera's depth image fused, each camera's rays kept), execute, and name the outcome.

Outcomes: "success", or a failure: "no grasp" (the planner found none), "unreachable by IK" (arm
mode: the Panda cannot put its hand at the pre-grasp, grasp or lift pose), "collision on approach"
(the open hand hit the table, or pushed the object more than 2 cm, before closing), "missed" (the
fingers closed on nothing), "dropped on lift", "dropped on shake".
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ..perception.camera import KINECT_V1
from ..config import PlanParams
from ..errors import PairgraspError
from ..perception.scene_input import fuse_views, scene_from_depth
from ..method.scene import plan_scene
from .arm import Arm, Reach, Unreachable
from .cell import NOMINAL, SECOND_VIEW_SEED, Cell
from .hand import GRIP_FORCE, Hand
from .world import (DENSITY, GRAVITY, build_world, footprint_width, link_pose, opposite_camera,
                    pybullet, random_camera, render)

OUTCOMES = ("success", "no grasp", "unreachable by IK", "collision on approach", "missed",
            "dropped on lift", "dropped on shake")
NOT_EXECUTED = "not executed"   # run_trial's outcome when asked to plan only
LIFT = 0.25            # m
PUSH_LIMIT = 0.02      # m the object may move during the approach


@dataclass
class Trial:
    """A trial's record (JSON-ready)."""

    object: str
    seed: int
    strategy: str
    mode: str
    outcome: str
    detail: str = ""
    planning_ms: float = 0.0
    reach_checks: int = 0
    grasp_rank: int = 0
    camera: list = field(default_factory=list)
    second_camera: list = field(default_factory=list)
    grasp: dict = field(default_factory=dict)
    object_mass: float = 0.0
    object_width: float = 0.0       # m across its middle from above (world.footprint_width)
    fits: bool = True               # object_width <= the real hand's opening
    object_com: list = field(default_factory=list)  # its centre of mass at rest, world frame, m
    true_lever_arm: float | None = None     # m: the grasp centre to object_com, horizontally
    at_rest: bool = True            # the object was still before the camera looked (world.settle)
    physics: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.outcome == "success"

    def to_dict(self) -> dict:
        """The record; ``grasp_rank`` is 0-based (an index into the plan's grasps), ``rank`` the
        same 1-based, as in the benchmark's summary and the plan JSON."""
        return {**asdict(self), "rank": self.grasp_rank + 1}


def physics_summary(mass: float, cell: Cell = NOMINAL, mode: str = "hand") -> dict:
    return {"gravity": GRAVITY, "lateral_friction": cell.friction,
            "contact_friction": cell.contact_friction,
            "grip_force_per_finger_N": cell.grip_force if mode == "hand" else GRIP_FORCE,
            "condition": cell.to_dict(),
            "object_mass_kg": mass, "generated_object_density": DENSITY,
            "glue": "none: the object is held by contact friction only"}


def for_the_panda(params: PlanParams) -> PlanParams:
    """The planner's parameters for arm mode: the Panda hand's geometry (the hand that will
    execute), with the pair choices (width margin, minimum width) as configured."""
    g = params.gripper
    return params.replace(gripper={"name": "franka", "width_margin": g.width_margin,
                                   "min_width": g.min_width})


def run_trial(object_name: str, seed: int, *, mode: str = "hand", params: PlanParams | None = None,
              grasp_rank: int = 0, keep_images: bool = False, cell: Cell = NOMINAL,
              execute_grasp: bool = True):
    """Run one trial in the condition ``cell`` (sim/cell.py; arm mode: the Panda's own hand at
    GRIP_FORCE, the cell's friction), planned with ``params`` (its scoring.strategy ranks).
    Returns (Trial, extras) with extras holding the depth and colour images and the plan when
    ``keep_images``. ``execute_grasp`` False: plan only (the outcome is NOT_EXECUTED unless
    there is no grasp)."""
    if mode not in ("hand", "arm"):
        raise PairgraspError(f"mode must be hand or arm, got {mode!r}")
    p, _ = pybullet()
    rng = np.random.default_rng(seed)
    params = (params or PlanParams()).replace(top_k=max(5, grasp_rank + 1))
    strategy = params.scoring.strategy
    if mode == "arm":
        params = for_the_panda(params)
    world = build_world(object_name, rng, cell.friction)
    cid = world.client
    try:
        pos0 = np.array(p.getBasePositionAndOrientation(world.obj, physicsClientId=cid)[0])
        target = [pos0[0], pos0[1], 0.04]
        T_cam = random_camera(rng, target, cell.camera_distance, cell.camera_elevation)
        depth, rgb = render(cid, T_cam, seed=seed)
        width = footprint_width(cid, world.obj) if execute_grasp else 0.0  # (plan-only: unused)
        trial = Trial(object=object_name, seed=seed, strategy=strategy, mode=mode, outcome="",
                      grasp_rank=grasp_rank, camera=T_cam.tolist(), object_mass=world.object_mass,
                      object_width=width, fits=width <= params.gripper.max_opening,
                      object_com=pos0.tolist(), at_rest=world.at_rest,
                      physics=physics_summary(world.object_mass, cell, mode))
        extras = {"depth": depth, "rgb": rgb, "T_world_camera": T_cam,
                  "T_world_link": link_pose(cid, world.obj)} if keep_images else {}
        views = [(depth, T_cam)]
        if cell.cameras == 2:
            T_two = opposite_camera(T_cam, target)
            views.append((render(cid, T_two, seed=seed + SECOND_VIEW_SEED)[0], T_two))
            trial.second_camera = T_two.tolist()
        # arm mode: the planner checks each grasp against the Panda's inverse kinematics, as a
        # cell would against its robot (hand mode: a floating hand reaches everything)
        reach = Reach(params.collision.approach_distance, LIFT) if mode == "arm" else None
        # the planner is told of the hand as the cell describes it (hand-2mm: a few mm off)
        told = params if cell.describe_error == 0.0 else \
            params.replace(gripper=dataclasses.asdict(cell.described(params.gripper)))
        t0 = time.perf_counter()
        try:
            sp = plan_scene(views_scene(views), told, reach=reach)
        except PairgraspError as exc:
            trial.planning_ms = 1000 * (time.perf_counter() - t0)
            trial.outcome, trial.detail = "no grasp", str(exc)
            return trial, extras
        finally:
            if reach is not None:
                trial.reach_checks = reach.calls
                reach.close()
        trial.planning_ms = 1000 * (time.perf_counter() - t0)
        # what `pairgrasp plan` returns as "grasps": the scene's one list (one object or several)
        grasps = sp.grasps
        if keep_images:
            extras["plan"] = sp
        if len(grasps) <= grasp_rank:
            trial.outcome = "no grasp"
            trial.detail = f"only {len(grasps)} grasps, rank {grasp_rank + 1} asked"
            return trial, extras
        T = grasps.poses[grasp_rank]
        trial.grasp = grasp_record(grasps, grasp_rank)
        trial.true_lever_arm = float(np.hypot(*(pos0 - T[:3, 3])[:2]))
        if not execute_grasp:
            trial.outcome = NOT_EXECUTED
            return trial, extras
        trial.outcome, trial.detail = execute(world, params, T, mode=mode, cell=cell)
        return trial, extras
    finally:
        p.disconnect(cid)


def grasp_record(grasps, k: int) -> dict:
    """Grasp ``k`` of a GraspSet as a trial records it (JSON-ready)."""
    g = grasps[k]
    optional = (("lever_arm", g.lever_arms), ("pad_inset", g.pad_insets),
                ("pad_patch", g.pad_patches), ("landing_unseen", g.landing_unseen),
                ("height_arm", g.height_arms))
    return {"pose": g.poses[0].tolist(), "width": float(g.widths[0]), "score": float(g.scores[0]),
            "score_angle": float(g.score_angle[0]), "score_centroid": float(g.score_centroid[0]),
            "approach_tilt": float(g.approach_tilts[0]), "mu_required": float(g.mu_required[0]),
            "centroid_distance": float(g.centroid_distances[0]),
            **{name: float(v[0]) for name, v in optional if v is not None},
            **({"tier": [int(t) for t in g.tiers[0]]} if g.tiers is not None else {})}


def views_scene(views):
    """What the planner is given from the simulated cameras' (depth, T_world_camera), the first
    camera's first: the one depth image, or every view's depth image fused (fuse_views: their
    points together, each camera's rays kept), as ``pairgrasp plan --view`` gets them."""
    return fuse_views([scene_from_depth(d, KINECT_V1, T) for d, T in views])


def execute(world, params: PlanParams, T: np.ndarray, *, mode: str = "hand",
            cell: Cell = NOMINAL) -> tuple[str, str]:
    """Pre-grasp, straight approach, close, lift, shake. Returns (outcome, detail)."""
    try:
        return _execute(world, params, T, mode, cell)
    except Unreachable as exc:
        return "unreachable by IK", str(exc)


def _execute(world, params, T, mode, cell):
    p, _ = pybullet()
    cid, obj = world.client, world.obj
    d = params.collision.approach_distance
    hand = Arm(cid, params.gripper, T, table=world.table, approach_distance=d, lift=LIFT) \
        if mode == "arm" else Hand(cid, params.gripper, T, approach_distance=d, lift=LIFT, cell=cell)
    start = np.array(p.getBasePositionAndOrientation(obj, physicsClientId=cid)[0])

    def obj_pos():
        return np.array(p.getBasePositionAndOrientation(obj, physicsClientId=cid)[0])

    if p.getClosestPoints(hand.body, world.table, 0.0, physicsClientId=cid) or \
            p.getClosestPoints(hand.body, obj, 0.0, physicsClientId=cid):
        return "collision on approach", "the open hand overlaps the scene at the pre-grasp pose"
    hit = {"table": False}

    def check():
        if hand.touches(world.table):
            hit["table"] = True
            return True
        return False

    hand.approach(d / 0.1, on_step=check)
    if hit["table"]:
        return "collision on approach", "the hand hit the table"
    pushed = float(np.linalg.norm(obj_pos() - start))
    if pushed > PUSH_LIMIT:
        return "collision on approach", f"the hand pushed the object {pushed:.3f} m"
    hand.close()
    hand.wait(1.5, until=lambda: hand.finger_speed() < 1e-3 and hand.opening() < params.gripper.max_opening - 0.004)
    hand.wait(0.3)
    left, right = hand.touching(obj)
    if not (left and right):
        return "missed", f"fingers closed to {hand.opening():.4f} m touching {'left' if left else 'right' if right else 'nothing'}"
    z0 = obj_pos()[2]
    hand.lift(1.5)
    hand.wait(0.5)
    if obj_pos()[2] - z0 < 0.5 * LIFT or not any(hand.touching(obj)):
        return "dropped on lift", f"object rose {obj_pos()[2] - z0:.3f} m"
    hand.shake(3, 0.25)  # three fast turns about the vertical, each way, and back
    hand.wait(0.5)
    if obj_pos()[2] - z0 < 0.5 * LIFT or not any(hand.touching(obj)):
        return "dropped on shake", f"object at {obj_pos()[2] - z0:.3f} m above its start"
    return "success", ""
