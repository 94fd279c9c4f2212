"""The candidate table: every candidate grasp of one object that was examined, one row each, one
column per test, in the order the pairs were examined (the strategy's, best first).

The pairs are examined in the strategy's order (scoring.best_pairs) in *pools*: with the
safe-friction tier on, first the pairs within scoring.safe_contact_angle, then the others; when
none of those has a pose, the shallow fallback and the flat pass (policy.py's ``depth`` tier).
Each examined pair is one row, and each test is a named function that fills its columns for the
row it is given:

- :func:`test_unsearched`: the rejects known before the pose search, for a round's pairs at
  once (:func:`unsearched`): its contacts on two segments (touching objects); (strategy hold)
  held scoring.arm_scale or more from the centre of mass on contacts needing more than the safe
  friction (policy.Policy.hopeless, "far"); both contacts sloping the same way along the pads by
  a mean angle above scoring.wedge_angle (policy.wedge_friction, "wedge"). A far pair or a
  wedge uses up a pose search of the pool's budget all the same, so the walk stays as long;
- :func:`test_pose` (collision): the first collision-free approach of the pose search
  (reach/collision.py), searched ahead in batches (``_Lookahead``): tilt, pose, depth offset;
- :func:`test_pads` (strategy robust): the pads' 3D contact must pass (reach/hold.py); the
  score becomes C x robustness x gravity factor;
- :func:`test_landing`: the unseen share of the pads' landing zones (perception/visibility.py),
  rejected when a neighbour hides it;
- :func:`test_patch`: where the pads first touch (reach/hold.py pad_touch): patch and inset.

A pool's walk stops when nothing later can come first (``want`` rows of its first tier), when
collision.demoted_pool x ``want`` demoted poses are in hand (better touches are not coming), or
when collision.max_pairs pose searches are spent. policy.py orders the rows.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .._common import median, plane_heights, plane_up
from ..config import PlanParams
from ..reach.collision import Obstacles, PoseSearch
from ..reach.hold import Holding, centre_of_mass, pad_touch
from .boundary import Outline
from .frame import ObjectFrame
from .grasps import GraspSet
from .normals import cloud_normals, side_normals
from .policy import Policy, wedge_friction
from .pose import approach_direction, grasp_poses
from .scoring import (PairScores, RankRule, angle_score, best_pairs, centroid_score,
                      lever_arms)

LOOKAHEAD = 16      # pairs pose-searched in one compiled call at most (speed only: same answers)
# points: an object cloud this small is tested whole by PatchTest.touch (speed only: its k-d
# tree's look-up and gather cost more than testing every point, 116 against 62 us at 1000)
TOUCH_WHOLE = 4000
MIN_WIDTH_VOXELS = 1.5      # pairs narrower than this many voxels are never returned

# the table's columns: name -> (dtype, value of a row that never got there)
COLUMNS = {
    "candidate": (np.int64, -1),          # index into the PairScores
    "pool": (object, ""),                 # which walk examined it
    "depth_pass": (np.int64, 0),          # 0 full depth, 1 shallow fallback, 2 flat pass
    "theta_i": (np.float64, np.nan), "theta_j": (np.float64, np.nan),
    "mu_required": (np.float64, np.nan),  # tan(max(theta_i, theta_j))
    "mu_wedge": (np.float64, np.nan),     # policy.wedge_friction: 0 unless a wedge
    "width": (np.float64, np.nan),        # |PiPj|, m
    "score": (np.float64, np.nan),        # the strategy's (robust: weighed)
    "status": (object, ""),               # "" or the hard reject (policy.REJECTS)
    "tilt": (np.float64, np.nan), "offset": (np.float64, np.nan),
    "robustness": (np.float64, np.nan), "pad_width": (np.float64, np.nan),
    "moment_arm": (np.float64, np.nan),
    "lever_arm": (np.float64, np.nan),        # hold: grasp centre to centre of mass, m
    "height_arm": (np.float64, np.nan),       # hold: the pose's centre above or below it, m
    "landing_unseen": (np.float64, np.nan),   # share of a pad's landing zone not seen free
    "pad_patch": (np.float64, np.nan), "pad_inset": (np.float64, np.nan),
    "pads_reason": (object, ""),
}
_MISSING = {name: missing for name, (_, missing) in COLUMNS.items()}
_NO_POSE = np.full((4, 4), np.nan)      # a row's pose until one is found (replaced, never written)
_NO_POSE.flags.writeable = False


class CandidateTable:
    """One row per examined candidate (see the module docstring); columns as numpy arrays
    (``table.score`` ...), poses in ``table.pose`` (n, 4, 4; NaN where none was found)."""

    def __init__(self):
        self._cols = {name: [] for name in COLUMNS}
        self._poses: list = []
        self._arrays: dict | None = None

    def __len__(self) -> int:
        return len(self._poses)

    def add(self, pose=None, **values) -> int:
        """A new row (the columns not given take their 'never got there' value); its index."""
        if not values.keys() <= _MISSING.keys():
            raise KeyError(f"no such column: {sorted(values.keys() - _MISSING.keys())}")
        row = {**_MISSING, **values}
        for name, col in self._cols.items():
            col.append(row[name])
        self._poses.append(_NO_POSE if pose is None else pose)
        self._arrays = None
        return len(self._poses) - 1

    def set(self, row: int, **values) -> None:
        for name, v in values.items():
            self._cols[name][row] = v
        self._arrays = None

    def set_pose(self, row: int, pose: np.ndarray) -> None:
        self._poses[row] = pose
        if self._arrays is not None:
            self._arrays.pop("pose", None)

    def __getattr__(self, name: str) -> np.ndarray:
        if name.startswith("_") or name not in COLUMNS and name != "pose":
            raise AttributeError(name)
        if self._arrays is None:
            self._arrays = {n: np.array(v, dtype=COLUMNS[n][0]) for n, v in self._cols.items()}
        if name == "pose" and "pose" not in self._arrays:       # stacked only when asked for
            self._arrays["pose"] = (np.stack(self._poses) if self._poses
                                    else np.zeros((0, 4, 4)))
        return self._arrays[name]

    def count(self, pool: str | None = None, **where) -> int:
        """How many rows (of ``pool``) have the given column values."""
        ok = np.ones(len(self), dtype=bool) if pool is None else self.pool == pool
        for name, v in where.items():
            ok &= getattr(self, name) == v
        return int(np.count_nonzero(ok))


def min_width(params: PlanParams) -> float:
    """The narrowest pair returned (m): gripper.min_width, and at least MIN_WIDTH_VOXELS voxels
    of the scene's voxel grid (the resolution the object is seen at: a narrower 'pair' can be two
    samples of one surface, or noise)."""
    return max(params.gripper.min_width, MIN_WIDTH_VOXELS * params.scene.voxel_size)


def toward(normals: np.ndarray, points: np.ndarray, viewpoint: np.ndarray) -> np.ndarray:
    """``normals`` turned to face ``viewpoint`` (the camera sees the outside of a surface)."""
    flip = np.einsum("ij,ij->i", normals, viewpoint - points) < 0
    out = normals.copy()
    out[flip] *= -1.0
    return out


@dataclass
class Context:
    """What every pool's walk over one object shares: the object's frame, outline (all rings),
    its normals and pair scores, the finite cloud, the obstacles (None: no collision check), the
    robot's reach test, per outline vertex a segment label (or None), the cloud's normals facing
    the camera (or None), the patch test (or None), the pose searches built so far (by gripper
    and collision parameters) and the pairs examined so far."""

    frame: ObjectFrame
    outline: Outline
    normals: np.ndarray
    scores: PairScores
    cloud: np.ndarray
    obstacles: Obstacles | None = None
    reach: object = None
    labels: np.ndarray | None = None
    point_normals: np.ndarray | None = None
    patches: "PatchTest | None" = None
    solid: np.ndarray | None = None
    searches: dict = field(default_factory=dict)
    tried: set = field(default_factory=set)
    mass_centres: np.ndarray | None = None
    _hold: PairScores | None = field(default=None, repr=False)
    _sides: dict = field(default_factory=dict, repr=False)

    def sides(self, span: float) -> np.ndarray:
        """normals.side_normals of the outline over ``span`` (m), computed once per span."""
        if span not in self._sides:
            self._sides[span] = side_normals(self.outline, self.frame, span)
        return self._sides[span]

    def ranking_scores(self, strategy: str, arm_scale: float) -> PairScores:
        """The pair scores the strategy ranks by: for hold, the pairs' lever arms to the
        centres of mass (scoring.lever_arms) on the fixed scale ``arm_scale`` in place of eq.
        10's distance; else the paper's."""
        if strategy != "hold":
            return self.scores
        if self._hold is None or self._hold.d_scale != arm_scale:
            centres = self.frame.centroid[None] if self.mass_centres is None else self.mass_centres
            arms = lever_arms(self.outline.points, self.scores.pairs, centres,
                              self.frame.plane_normal)
            self._hold = self.scores.with_distances(arms, arm_scale)
        return self._hold


@dataclass(frozen=True)
class Pool:
    """One walk: its name, the parameters it examines pairs under, its depth tier, how many
    grasps it looks for and how many pose searches it may spend."""

    name: str
    params: PlanParams
    depth_pass: int
    k: int
    max_checks: int


# ---- the tests, each filling its columns of one row ------------------------------------------

def test_unsearched(status: str, table: CandidateTable, row: int) -> bool:
    """Whether the pair is rejected before its pose search, and why (``status``, "" or one of
    "two segments", "far", "wedge": :func:`unsearched` of the round's pairs)."""
    if status:
        table.set(row, status=str(status))
    return bool(status)


def unsearched(ctx: Context, policy: Policy, arms, mu_required, mu_wedge, ij) -> np.ndarray:
    """(n,) the rejects known before the pose search, for a round's pairs ``ij`` (n, 2; their
    lever arms, None: not measured; their friction needed and their wedge's): "two segments"
    (the contacts carry two segment labels: touching objects), else "far"
    (policy.Policy.hopeless), else "wedge" (policy.Policy.wedged), else ""."""
    two = np.zeros(len(ij), dtype=bool) if ctx.labels is None \
        else ctx.labels[ij[:, 0]] != ctx.labels[ij[:, 1]]
    far = policy.hopeless(np.full(len(ij), np.nan) if arms is None else arms, mu_required)
    return np.select([two, far, policy.wedged(mu_wedge)], ["two segments", "far", "wedge"], "")


def height_arm(T: np.ndarray, centres: np.ndarray, plane) -> float:
    """How far the grasp centre of pose T lies above or below the farthest of the ``centres`` of
    mass (k, 3), measured from the support ``plane`` (m, >= 0): a shake tilts the closing line,
    and gravity then turns the object about it with part of this height as its arm
    (scoring.vertical_arm counts it in the ranking; off by default)."""
    h = plane_heights(np.vstack([np.asarray(centres).reshape(-1, 3), T[:3, 3]]), plane)
    return float(np.max(np.abs(h[:-1] - h[-1])))


def test_pose(found, table: CandidateTable, row: int) -> bool:
    """The pose search's answer for the row (``_Lookahead.found``): tilt, pose and depth offset,
    or the collision reject."""
    if found is None:
        table.set(row, status="collision")
        return False
    T, tilt, back = found
    table.set(row, tilt=tilt, offset=back)
    table.set_pose(row, T)
    return True


def test_pads(hold: Holding, table: CandidateTable, row: int, contacts, contact_normals) -> bool:
    """The robust strategy's pads test (reach/hold.py): the score weighed by robustness and the
    gravity factor, or the pads reject."""
    T, offset = table._poses[row], table._cols["offset"][row]
    pads, r_share, factor, arm = hold.evaluate(T, contacts + offset * T[:3, 2], contact_normals)
    if not pads.ok:
        table.set(row, status="pads", pads_reason=pads.reason)
        return False
    table.set(row, score=table._cols["score"][row] * r_share * factor, robustness=r_share,
              pad_width=pads.width, moment_arm=arm)
    return True


WIDEN_TOL = 0.003      # m: the object may be this much wider below the fingertips
WIDEN_SLICE = 0.005    # m: the depth of one slice whose width is measured


def widens(solid: np.ndarray, T: np.ndarray, gripper, tol: float = WIDEN_TOL) -> bool:
    """Whether the object (``solid``: its seen points and the unseen space under them,
    visibility.fill_below) is wider along the closing axis somewhere below the fingertips of
    pose T than anywhere between the pads: the pads would then close on a taper (a can lying
    down taken above its widest line, a ball above its equator) and squeeze it down out of the
    grasp. Widths are measured in the pads' band (|y| within half the pad's width), in slices
    WIDEN_SLICE deep along the approach (an object leaning in the gripper's frame keeps its
    width slice by slice)."""
    q = (solid - T[:3, 3]) @ T[:3, :3]
    g = gripper
    q = q[(np.abs(q[:, 1]) <= g.finger_thickness / 2) & (q[:, 2] >= g.tip_depth - g.finger_length)]
    if len(q) == 0:
        return False
    k = np.floor((q[:, 2] - g.tip_depth) / WIDEN_SLICE).astype(np.int64)  # < 0: between the pads
    order = np.argsort(k, kind="stable")
    k, x = k[order], q[order, 0]
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    width = np.maximum.reduceat(x, starts) - np.minimum.reduceat(x, starts)
    inside = k[starts] < 0
    if not inside.any() or inside.all():
        return False
    return bool(width[~inside].max() > width[inside].max() + tol)


def test_widening(solid: np.ndarray, gripper, table: CandidateTable, row: int) -> bool:
    """The object below the fingertips (:func:`widens`): the widens reject."""
    if widens(solid, table._poses[row], gripper):
        table.set(row, status="widens")
        return False
    return True


def test_landing(ctx: Context, gripper, table: CandidateTable, row: int, contacts) -> bool:
    """The pads' landing zones (visibility.py): the unseen share, or the hidden reject (a
    neighbour hides the space a fingertip goes down into)."""
    seen = ctx.obstacles.seen
    others = ctx.obstacles.others_within if ctx.obstacles.has_others else None
    T, back = table._poses[row], table._cols["offset"][row]
    behind, unseen_part = seen.landing(T, contacts + back * T[:3, 2], gripper, others)
    if behind:
        table.set(row, status="hidden")
        return False
    table.set(row, landing_unseen=unseen_part)
    return True


def test_patch(patch: "PatchTest", tip_clearance: float, table: CandidateTable, row: int) -> None:
    """Where the pads first touch, the fingers ``tip_clearance`` shorter: patch and inset."""
    area, inset = patch.touch(table._poses[row], tip_clearance)
    table.set(row, pad_patch=area, pad_inset=inset)


# ---- one pool's walk --------------------------------------------------------------------------

@dataclass
class _Walk:
    """The per-pool state of :func:`walk`: the tests it runs and what it has counted."""

    robust: bool
    search: PoseSearch | None
    hold: Holding | None
    seen: bool
    patch: "PatchTest | None"
    want: int
    approach: np.ndarray        # the approach before any tilt (pose.approach_direction)
    first: int = 0          # rows of the pool's first tier (no demotion)
    demoted_thin: int = 0
    checked: int = 0        # pose searches
    skipped: int = 0        # pairs not searched: two segments, or examined by an earlier pool
    arms: np.ndarray | None = None      # strategy hold: every pair's lever arm
    plane: np.ndarray | None = None     # strategy hold: the support plane heights are taken from


def _tests(ctx: Context, pool: Pool, robust: bool) -> _Walk:
    params = pool.params
    cp = params.collision
    search = hold = None
    if robust or (ctx.obstacles is not None and cp.pad_check):
        # the pads' 3D contact as a test of every pose (robust: instead of the closing sweep;
        # pad_check: beside it, the ranking staying the strategy's)
        hold = holding(ctx.cloud, ctx.point_normals, ctx.obstacles, params)
    if ctx.obstacles is not None:
        accept = ctx.reach
        if hold is not None:
            pads_ok = hold.pads_ok
            accept = pads_ok if ctx.reach is None else (lambda T: pads_ok(T) and ctx.reach(T))
        # an earlier pool's search serves when it checks the same (no pad test of its own)
        key = (params.gripper, params.collision)
        search = ctx.searches.get(key) if hold is None else None
        if search is None:
            search = pose_search(ctx.obstacles, params.replace(collision={"closing_sweep": False})
                                 if robust else params, ctx.cloud, accept)
            if hold is None:
                ctx.searches[key] = search
        if robust:
            hold = dataclasses.replace(hold, search=search)
    # the landing zones: the hidden reject always, the unseen share for the landing tier
    seen = ctx.obstacles is not None and ctx.obstacles.seen is not None
    patch = ctx.patches if search is not None else None
    k = pool.k
    approach = approach_direction(ctx.frame.plane_normal, ctx.frame.centroid,
                                  np.asarray(params.viewpoint))
    return _Walk(robust, search, hold, seen, patch,
                 max(k, params.scoring.robust_pool) if robust else k, approach)


def walk(ctx: Context, pool: Pool, strategy: str, table: CandidateTable, policy: Policy) -> None:
    """Examine the pool's pairs in the strategy's order, one row each, until its stop rule (the
    module docstring)."""
    sc = pool.params.scoring
    robust = strategy == "robust"
    order = "combined" if robust else strategy
    rule = RankRule(sc.weight_angle, sc.weight_centroid, sc.contact_angle_limit)
    ranked_by = ctx.ranking_scores(order, sc.arm_scale)
    w = _tests(ctx, pool, robust)
    if order == "hold":
        w.arms = ranked_by.d
        if ctx.obstacles is not None and ctx.mass_centres is not None:
            w.plane = ctx.obstacles.plane
    m = w.want if w.search is None else min(max(4 * w.want, 40), pool.max_checks)
    done = 0            # of this round's ``best``, the pairs examined in an earlier round
    while True:
        ranked = best_pairs(ranked_by, ctx.outline.points, ctx.normals, ctx.frame.centroid,
                            order, m, rule)
        if _round(ctx, pool, w, ranked, done, table, policy):
            return
        done = len(ranked[0])
        if len(ranked[0]) < m or done - w.skipped >= pool.max_checks \
                or (w.search is not None and w.checked >= pool.max_checks):
            return
        m *= 4          # pairs skipped (two segments, examined before) do not count: grow fast


def _round(ctx: Context, pool: Pool, w: _Walk, ranked, done: int, table: CandidateTable,
           policy: Policy) -> bool:
    """One round of :func:`walk` over ``ranked[done:]``; True when the pool's walk is over."""
    best, th_i, th_j, ranking = ranked
    new = best[done:]
    ij = ctx.scores.pairs[new]                  # the new pairs' poses, in one go
    pair_points, pair_normals = ctx.outline.points[ij], ctx.normals[ij]        # (n, 2, 3) each
    poses = grasp_poses(pair_points[:, 0], pair_points[:, 1], w.approach, ctx.frame.axes[:2])
    ahead = _Lookahead(w.search, poses, pair_points, pair_normals)

    if math.isfinite(policy.wedge_limit):
        mu_wedge = wedge_friction(ctx.sides(pool.params.gripper.finger_thickness / 2)[ij],
                                  poses["closing_axes"], poses["approach_axes"])
    else:           # no wedge reject (the paper's plain ranking): nothing to measure it for
        mu_wedge = np.full(len(ij), np.nan)
    status = unsearched(ctx, policy, None if w.arms is None else w.arms[new],
                        np.tan(np.maximum(th_i[done:], th_j[done:])), mu_wedge, ij)
    # the pairs the loop will search: not examined by an earlier pool and not rejected (the
    # round's own pairs are distinct, so what it examines changes neither)
    will_search = np.fromiter((int(c) not in ctx.tried for c in new), dtype=bool,
                              count=len(new)) & (status == "")

    for r in range(done, len(best)):
        if w.search is not None and w.checked >= pool.max_checks:
            return True
        c = int(best[r])
        if c in ctx.tried:
            w.skipped += 1      # examined by an earlier pool: skipped like a two-segment pair
            continue
        p = r - done
        if w.search is not None and will_search[p] and not ahead.knows(p):
            # the pairs from here on that this loop will search, in one compiled call up to the
            # first that has a pose
            n = max(1, min(pool.max_checks - w.checked, LOOKAHEAD))
            ahead.search((p + np.flatnonzero(will_search[p:])[:n]).tolist())
        ctx.tried.add(c)
        row = table.add(candidate=c, pool=pool.name, depth_pass=pool.depth_pass,
                        theta_i=th_i[r], theta_j=th_j[r],
                        mu_required=math.tan(max(th_i[r], th_j[r])), mu_wedge=mu_wedge[p],
                        width=poses["widths"][p], score=ranking[r],
                        lever_arm=np.nan if w.arms is None else float(w.arms[c]),
                        pose=None if w.search is not None else poses["poses"][p],
                        **({} if w.search is not None else {"tilt": 0.0, "offset": 0.0}))
        if test_unsearched(status[p], table, row):
            if status[p] == "two segments":
                w.skipped += 1  # across two segments: skipped without using up the checks
            else:
                w.checked += 1  # far or a wedge: unsearched, but it uses up its search's check
            continue
        if _examine(ctx, pool, w, table, row, ahead.found(p) if w.search is not None else (),
                    (pair_points[p], pair_normals[p]), policy):
            return True
    return False


def _examine(ctx: Context, pool: Pool, w: _Walk, table: CandidateTable, row: int, found,
             pair: tuple, policy: Policy) -> bool:
    """The tests after the segments' on one row (``pair``: its contacts and their normals, (2, 3)
    each); True when the pool has what it looks for."""
    contacts, contact_normals = pair
    if w.search is not None:
        w.checked += 1
        if not test_pose(found, table, row):
            return False
        if w.plane is not None:
            table.set(row, height_arm=height_arm(table._poses[row], ctx.mass_centres, w.plane))
        if ctx.solid is not None and not test_widening(ctx.solid, pool.params.gripper, table, row):
            return False
    if w.robust:
        if not test_pads(w.hold, table, row, contacts, contact_normals):
            return False
    if w.seen:
        if not test_landing(ctx, pool.params.gripper, table, row, contacts):
            return False
        if policy.unseen(table._cols["landing_unseen"][row], table._cols["width"][row]):
            return False
    if w.patch is not None:
        test_patch(w.patch, pool.params.collision.tip_clearance, table, row)
        if policy.thin(table._cols["pad_patch"][row], table._cols["pad_inset"][row]):
            w.demoted_thin += 1
            return w.demoted_thin >= pool.params.collision.demoted_pool * w.want
    w.first += 1
    return w.first == w.want


class _Lookahead:
    """The pose search of a batch of pairs (rows p of ``poses``, ``pair_points``,
    ``pair_normals``) run ahead of the walk: ``search(rows)`` searches the rows in turn, up to
    the first that has a pose; ``knows(p)``, whether row p's answer is known since; ``found(p)``,
    that answer (PoseSearch.first's)."""

    def __init__(self, search, poses: dict, pair_points: np.ndarray, pair_normals: np.ndarray):
        self.pose_search = search
        self.arrays = (poses["centers"], poses["closing_axes"], poses["approach_axes"],
                       pair_points, pair_normals)
        self.answers: dict = {}

    def knows(self, p: int) -> bool:
        return p in self.answers

    def search(self, rows) -> None:
        rows = list(rows)
        q, found = self.pose_search.first(*self.arrays, np.array(rows, dtype=np.int64))
        last = q if q >= 0 else len(rows) - 1
        self.answers.update((p, None) for p in rows[:last + 1])
        if q >= 0:
            self.answers[rows[q]] = found

    def found(self, p: int):
        return self.answers[p]


@dataclass(frozen=True)
class PatchTest:
    """Where the pads of an object's poses first touch it (reach/hold.py pad_touch): its
    points, their k-d tree and spacing (the median distance to the nearest other point, over a
    sample), the gripper and the radius around a pose's centre that holds its pads."""

    points: np.ndarray
    tree: cKDTree
    spacing: float
    gripper: object
    reach: float

    @classmethod
    def wanted(cls, cloud: np.ndarray, params: PlanParams, strategy: str,
               obstacles) -> "PatchTest | None":
        """The test when the poses are searched (obstacles), collision.min_pad_patch or
        min_touch_inset is on and the strategy is not robust (which weighs the pads itself);
        else None."""
        cp = params.collision
        if obstacles is None or strategy == "robust" or (cp.min_pad_patch <= 0
                                                         and cp.min_touch_inset <= 0):
            return None
        return cls.of(cloud, params.gripper)

    @classmethod
    def of(cls, cloud: np.ndarray, gripper) -> "PatchTest":
        tree = cKDTree(cloud)
        d, _ = tree.query(cloud[::max(1, len(cloud) // 500)], k=2)
        reach = math.hypot(gripper.max_opening / 2, gripper.finger_thickness / 2,
                           max(gripper.tip_depth, gripper.finger_length - gripper.tip_depth))
        return cls(cloud, tree, median(d[:, 1]), gripper, reach)

    def touch(self, T: np.ndarray, shorter: float) -> tuple[float, float]:
        """(smaller pad patch m^2, smaller inset m) at pose T, the fingers ``shorter`` m
        shorter (pad_touch)."""
        pts = self.points
        if len(pts) > TOUCH_WHOLE:        # only what lies within reach of the pads
            pts = pts[self.tree.query_ball_point(T[:3, 3], self.reach)]
        return pad_touch(pts, T, self.gripper, spacing=self.spacing, shorter=shorter)


def holding(cloud: np.ndarray, point_normals: np.ndarray, obstacles: Obstacles | None,
            params: PlanParams) -> Holding:
    """What the robust strategy's hold test of this object's grasps shares (reach/hold.py)."""
    plane = None if obstacles is None else obstacles.plane
    up = None if plane is None else plane_up(plane)
    if point_normals is None:
        point_normals = toward(cloud_normals(cloud, k=params.normals.k), cloud,
                               np.asarray(params.viewpoint, dtype=float))
    g = params.gripper
    pad_kw = dict(max_angle=params.scoring.contact_angle_limit, min_width=min_width(params),
                  max_width=g.max_width)
    return Holding(cloud, point_normals, cKDTree(cloud), centre_of_mass(cloud, plane), up, g,
                   pad_kw)


def pose_search(obstacles: Obstacles, params: PlanParams, cloud: np.ndarray, reach) -> PoseSearch:
    cp = params.collision
    # the cloud's k-d tree is only needed to keep shallower re-posed grasps on the object
    shallower = any(o < 0 for o in cp.depth_offsets)
    up = None if obstacles.plane is None else plane_up(obstacles.plane)
    return PoseSearch(obstacles, params.gripper, cp, cKDTree(cloud) if shallower else None,
                      reach, up)


def grasp_set(ctx: Context, table: CandidateTable, rows: np.ndarray, policy: Policy) -> GraspSet:
    """The table's ``rows`` (grasps, in order) as a GraspSet, each with its tier."""
    if len(rows) == 0:
        return GraspSet.empty()
    scores, outline, normals = ctx.scores, ctx.outline, ctx.normals
    cidx = table.candidate[rows]
    th_i, th_j = table.theta_i[rows], table.theta_j[rows]
    poses = table.pose[rows]
    idx = scores.pairs[cidx]
    offsets = table.offset[rows]
    moved = offsets[:, None] * poses[:, :3, 2]         # re-posed grasps carry their contacts along
    p_i, p_j = outline.points[idx[:, 0]] + moved, outline.points[idx[:, 1]] + moved
    return GraspSet(
        indices=idx, contacts=np.stack([p_i, p_j], axis=1),
        normals=np.stack([normals[idx[:, 0]], normals[idx[:, 1]]], axis=1),
        centers=poses[:, :3, 3].copy(), closing_axes=poses[:, :3, 0].copy(),
        approach_axes=poses[:, :3, 2].copy(), widths=np.linalg.norm(p_j - p_i, axis=1),
        thetas=np.stack([th_i, th_j], axis=1), centroid_distances=scores.d[cidx],
        score_angle=angle_score(th_i + th_j),
        score_centroid=centroid_score(scores.d[cidx], scores.d_max),
        scores=table.score[rows], poses=poses,
        approach_tilts=table.tilt[rows], depth_offsets=offsets,
        mu_required=np.tan(np.maximum(th_i, th_j)),
        robustness=table.robustness[rows], pad_widths=table.pad_width[rows],
        moment_arms=table.moment_arm[rows], lever_arms=table.lever_arm[rows],
        pad_patches=table.pad_patch[rows],
        pad_insets=table.pad_inset[rows], landing_unseen=table.landing_unseen[rows],
        tiers=policy.tiers(table)[rows], height_arms=table.height_arm[rows],
    )
