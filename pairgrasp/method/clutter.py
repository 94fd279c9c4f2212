"""Clutter: one ranked grasp list across the objects of a scene, in the order a person clearing a
pile would take them: objects on top and free of their neighbours first.

Each object gets (support plane known; scene frame, metres):

- ``covered``: the fraction of its points that have a point of another object above them
  (within ``COVER_RADIUS`` across the table, more than ``COVER_HEIGHT`` higher): an object
  under another is taken after it, since lifting it would drag the other along;
- ``height``: its highest point above the table.

Each grasp gets ``clearance``: the distance from its two fingers (open, at the grasp pose) to the
nearest point of any other object, capped at ``CLEARANCE_CAP``: a grasp with room around its
fingers tolerates pose error without touching a neighbour; and ``tilt``, its approach's angle
from straight down (support plane known): grasps from the side hold less often (measured in the
simulated cells: top-down grasps held in 90-98% of trials, grasps 30-45 degrees off vertical in
67%, more than 60 degrees off in 43-60%).

The scene score of a grasp is

    scene_score = score + CLEARANCE_WEIGHT * min(clearance, CLEARANCE_CAP) / CLEARANCE_CAP
                  - COVERED_WEIGHT * covered - TILT_WEIGHT * (1 - cos(tilt))

with ``score`` the strategy's (C, A or B, 0-100), and between objects a fully covered one loses
COVERED_WEIGHT points, a grasp with no room at all CLEARANCE_WEIGHT, one from the side (90
degrees) TILT_WEIGHT. Each object's own order (its planner's ranking, tiers and demotions: e.g. a
pad landing where the camera saw no free space) is kept: along it the scene score is capped by
the grasp before it, so the objects interleave but no grasp passes an earlier one of its object.
Measured (hold, single objects, seed 21, 218 trials; grasps[0] executed, as `pairgrasp plan`
returns it): nominal / fingers 10 mm shorter 92.2 / 73.9% when the scene score re-sorted each
object's grasps, 93.6 / 76.6% with each object's order kept (the object's own first grasp: 94.0 /
72.9%). Ties keep the objects' order.

A grasp whose pads would press on less seen surface than ``min_pad_patch`` (config.CollisionParams,
reach/hold.py pad_touch) comes after the scene's other grasps of its friction tier (each object's
own list is in that order too). A grasp whose pads first touch less than ``min_touch_inset``
inside their tips is demoted among the other grasps of its object only (planner.py, by
``thin_penalty``), not of the scene: with 6 mm, demoted across the scene, clutter removal
(hand, seed 3000, 100 rounds x 5) fell from 94.8 / 97.0% (pile / packed, setting off) to 93.2 /
94.3%; demoted within each object, 94.2 / 96.0% (a hard tier), 94.4 / 97.0% (the soft
thin_penalty, the default). A grasp that needs more
friction than ``tan(safe_contact_angle)`` (config.ScoreParams) comes after every grasp of the
scene that needs less.
A grasp whose contacts lie less than ``pad_overlap`` (config.CollisionParams) inside the
fingertips, the last resort of an object without any other grasp, comes after every other grasp
of the scene (in the simulated piles such grasps held 62% of 13 times, the others 91% of 187);
so does a grasp held scoring.arm_scale or more from its centre of mass (strategy hold), as in
its object's own depth tier: a single hammer that the split of touching objects cut in two
was otherwise taken far from its centre of mass on one piece before the near grasp of the other
(YCB, seed 64000: 3 of 200 trials won, none lost; the pile's 50 rounds 88.3 -> 88.2% of the
grasps held, two rounds changed, each one object fewer cleared).
"""
from __future__ import annotations

import dataclasses
import itertools

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .._common import plane_basis, plane_heights, plane_up
from .grasps import GraspSet
from .policy import (CLEARANCE_CAP, CLEARANCE_WEIGHT, COVERED_WEIGHT, TILT_WEIGHT,
                            capped_along, scene_order, scene_tiers)
from ..reach.gripper import gripper_boxes

COVER_RADIUS = 0.01        # m, across the table
COVER_HEIGHT = 0.01        # m, above


@dataclass(frozen=True)
class SceneRanking:
    """The scene's grasps, best first: ``grasps`` (all objects'), ``objects`` (G,) the object of
    each, ``scene_scores`` (G,), ``clearances`` (G,) metres; per object ``covered`` (K,) and
    ``heights`` (K,) metres (NaN without a support plane); ``scene_tiers`` (G, 3) int, each
    grasp's (last resort, friction, thin patch) tier across the scene (method/policy.py)."""

    grasps: GraspSet
    objects: np.ndarray
    scene_scores: np.ndarray
    clearances: np.ndarray
    covered: np.ndarray
    heights: np.ndarray
    scene_tiers: np.ndarray | None = None
    arm_scale: float = np.inf          # m: a lever arm this long or longer is a last resort

    def __len__(self) -> int:
        return len(self.grasps)

    def first(self, k: int) -> "SceneRanking":
        """The ``k`` best grasps of the scene (the per-object figures kept)."""
        return dataclasses.replace(
            self, grasps=self.grasps[:k], objects=self.objects[:k],
            scene_scores=self.scene_scores[:k], clearances=self.clearances[:k],
            scene_tiers=None if self.scene_tiers is None else self.scene_tiers[:k])


def object_layers(clouds: list[np.ndarray], plane: np.ndarray | None):
    """(covered (K,), heights (K,)) of each object's points (see the module docstring)."""
    k = len(clouds)
    if plane is None or k == 0:
        return np.zeros(k), np.full(k, np.nan)
    a, b = plane_basis(np.asarray(plane[:3], dtype=float))
    clouds = [np.asarray(c, dtype=float).reshape(-1, 3) for c in clouds]
    uvs = [np.column_stack([c @ a, c @ b]) for c in clouds]
    heights = [plane_heights(c, plane) for c in clouds]
    trees = [cKDTree(uv) if len(uv) else None for uv in uvs]
    under = [np.zeros(len(c), dtype=bool) for c in clouds]
    # the pairs of points of two objects within COVER_RADIUS across the table (one k-d tree
    # pass per pair of objects whose footprints come that close): a point is covered when the
    # other object's point of such a pair lies more than COVER_HEIGHT above it
    for i, j in itertools.combinations(range(k), 2):
        if trees[i] is None or trees[j] is None \
                or (trees[i].mins > trees[j].maxes + COVER_RADIUS).any() \
                or (trees[j].mins > trees[i].maxes + COVER_RADIUS).any():
            continue
        near = trees[i].sparse_distance_matrix(trees[j], COVER_RADIUS, output_type="ndarray")
        p, q = near["i"], near["j"]
        h_p, h_q = heights[i][p], heights[j][q]
        under[i][p[h_q > h_p + COVER_HEIGHT]] = True
        under[j][q[h_p > h_q + COVER_HEIGHT]] = True
    covered = np.array([u.mean() if len(u) else 0.0 for u in under])
    return covered, np.array([h.max() if len(h) else np.nan for h in heights])


def finger_clearance(poses: np.ndarray, widths: np.ndarray, gripper, others: list) -> np.ndarray:
    """(G,) distance (metres, capped at CLEARANCE_CAP) from the fingers of each grasp pose
    (G, 4, 4), opened to its width + 2 x CLEARANCE_CAP (at most the gripper's opening), to the
    nearest point of ``others``: the other objects' k-d trees."""
    if not others or len(poses) == 0:
        return np.full(len(poses), CLEARANCE_CAP)
    poses = np.asarray(poses, dtype=float)
    opening = np.minimum(gripper.max_opening, np.asarray(widths, dtype=float) + 2 * CLEARANCE_CAP)
    fingers = gripper_boxes(gripper, opening)[:, :2]          # (G, 2, [min, max], 3)
    f_min, f_max = fingers[:, :, None, 0], fingers[:, :, None, 1]
    pts = (f_min + _FINGER_GRID * (f_max - f_min)).reshape(len(poses), -1, 3)
    world = (np.einsum("gpj,gij->gpi", pts, poses[:, :3, :3]) + poses[:, None, :3, 3]).reshape(-1, 3)
    lo, hi = world.min(axis=0) - CLEARANCE_CAP, world.max(axis=0) + CLEARANCE_CAP
    # an object whose box lies farther than the cap from the fingers' box is farther from each
    near = [t for t in others if (t.maxes >= lo).all() and (t.mins <= hi).all()]
    if not near:
        return np.full(len(poses), CLEARANCE_CAP)
    dist = np.min([t.query(world, k=1, distance_upper_bound=CLEARANCE_CAP)[0] for t in near],
                  axis=0)
    return np.minimum(dist.reshape(len(poses), -1).min(axis=1), CLEARANCE_CAP)


# points on each finger box where the clearance is measured: a 3 x 3 x 5 grid
_FINGER_GRID = np.array([[x, y, z] for x in np.linspace(0.0, 1.0, 3)
                         for y in np.linspace(0.0, 1.0, 3) for z in np.linspace(0.0, 1.0, 5)])


def rank_scene(results: list, clouds: list[np.ndarray], plane: np.ndarray | None, gripper,
               pad_overlap: float = 0.0, safe_friction: float = np.inf,
               min_pad_patch: float = 0.0, arm_scale: float = np.inf) -> SceneRanking:
    """The grasps of every planned object (``results``: PlanResult or None per object; ``clouds``:
    each object's points) in one list, best first by scene score; grasps whose pads' patch
    (GraspSet.pad_patches) is smaller than ``min_pad_patch`` (m^2) after the others, grasps that
    need a friction coefficient above ``safe_friction`` after those, and grasps whose contacts
    lie less than ``pad_overlap`` (m) inside the fingertips after all of them."""
    covered, heights = object_layers(clouds, plane)
    sets, owners, clear = [], [], []
    trees = [cKDTree(np.asarray(c, dtype=float).reshape(-1, 3)) if len(c) else None
             for c in clouds]                   # each object's, built once
    for k, r in enumerate(results):
        if r is None or len(r.grasps) == 0:
            continue
        others = [t for j, t in enumerate(trees) if j != k and t is not None]
        sets.append(r.grasps)
        owners.append(np.full(len(r.grasps), k))
        clear.append(finger_clearance(r.grasps.poses, r.grasps.widths, gripper, others))
    if not sets:
        empty = np.zeros(0)
        return SceneRanking(GraspSet.empty(), np.zeros(0, dtype=np.int64), empty, empty, covered,
                            heights, np.zeros((0, 3), dtype=np.int64))
    grasps = GraspSet.concatenate(sets)
    owners = np.concatenate(owners)
    clear = np.concatenate(clear)
    scene = (grasps.scores + CLEARANCE_WEIGHT * np.minimum(clear, CLEARANCE_CAP) / CLEARANCE_CAP
             - COVERED_WEIGHT * covered[owners])
    if plane is not None:
        down = -plane_up(plane)
        scene = scene - TILT_WEIGHT * (1.0 - np.clip(grasps.approach_axes @ down, -1.0, 1.0))
    # each object's own order (its planner's: tiers, demotions, ranking) is kept
    scene = capped_along(scene, owners)
    tiers = scene_tiers(grasps, pad_overlap, safe_friction, min_pad_patch, gripper, arm_scale)
    order = scene_order(tiers, scene)
    return SceneRanking(grasps[order], owners[order], scene[order], clear[order], covered, heights,
                        tiers[order], arm_scale)
