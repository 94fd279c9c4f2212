"""The driver: from one object's point cloud to a ranked list of grasps, as named steps.

``plan``: validate -> ``_frame`` (frame.py: PCA, or the support-parallel plane) -> outline
(boundary.py) -> boundary normals (normals.py) -> candidate pairs (pairs.py) -> scores A, B, C
(scoring.py) -> ``_feasible`` (opposing normals, contact angle, friction) -> ``_select``: the best
pairs in rank order, each posed (pose.py) and checked for reachability (reach/collision.py),
with the shallow fallback -> a GraspSet. When a step leaves nothing, ``_explain_no_grasp`` says
why, with the counts of every step.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .._common import plane_heights
from ..config import STRATEGIES, PlanParams
from ..errors import InvalidCloud, InvalidParameter, NoGraspFound
from ..perception.cloud_io import as_points, check_extent, finite_points
from ..reach.collision import Obstacles, PoseSearch
from ..reach.hold import Holding, centre_of_mass, pad_touch
from .boundary import Outline, extract_outline, min_outline_width
from .frame import ObjectFrame, principal_frame, support_frame
from .grasps import GraspSet
from .normals import boundary_normals, cloud_normals
from .pairs import pair_blocks
from .pose import approach_direction, grasp_poses
from .scoring import (PairScores, angle_score, best_angle, best_pairs, centroid_score,
                      score_candidates)

MIN_POINTS = 10
MIN_WIDTH_VOXELS = 1.5      # pairs narrower than this many voxels are never returned
ROBUST_POOL = 12            # the robust strategy weighs at least this many reachable grasps
# the last pass for an object without any grasp: shallower poses with less of the pads on it
MIN_PAD_OVERLAP = 0.004     # m, its collision.pad_overlap
MIN_TIP_CLEARANCE = 0.005   # m, its collision.tip_clearance
FLAT_TIP_CLEARANCE = 0.002  # m, the same for an object that pass finds nothing on either
                            # (collision.flat_pass): flatter than the fingertips' clearance
THIN_POOL = 2               # reachable poses with small pad patches, per grasp asked for, after
                            # which the search stops looking for larger ones


def safe_friction(params: PlanParams) -> float:
    """The friction coefficient above which a grasp comes after the others (the safe-friction
    tier, config.ScoreParams): tan(scoring.safe_contact_angle) with the collision check on, no
    limit with it off (the paper's plain ranking)."""
    return math.tan(params.scoring.safe_contact_angle) if params.collision.enabled else math.inf


def min_width(params: PlanParams) -> float:
    """The narrowest pair returned (m): gripper.min_width, and at least 1.5 voxels of the scene's
    voxel grid (the resolution the object is seen at: a narrower 'pair' can be two samples of
    one surface, or noise)."""
    return max(params.gripper.min_width, MIN_WIDTH_VOXELS * params.scene.voxel_size)


def _toward(normals: np.ndarray, points: np.ndarray, viewpoint: np.ndarray) -> np.ndarray:
    """``normals`` turned to face ``viewpoint`` (the camera sees the outside of a surface)."""
    flip = np.einsum("ij,ij->i", normals, viewpoint - points) < 0
    out = normals.copy()
    out[flip] *= -1.0
    return out


class _Timer:
    def __init__(self):
        self.ms: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.ms[name] = self.ms.get(name, 0.0) + 1000.0 * (now - self._t)
        self._t = now


@dataclass(frozen=True)
class PlanResult:
    """What :func:`plan` found.

    grasps : GraspSet, best first (cloud frame).
    frame : ObjectFrame, the object's centroid and principal axes.
    boundary : Outline, the boundary points (``boundary.points``, (n, 3)).
    boundary_normals : (n, 3) float64, unit normals at the boundary points.
    candidates : PairScores, every candidate pair with theta and d.
    params : PlanParams used.
    obstacles : what the collision check tested against (None when it is off).
    cloud : (N, 3) the finite points planned on.
    reach : the reachability test the grasps passed (None: none).
    diagnostics : dict of counts (points, outline vertices, pairs considered / rejected ...).
    timing_ms : dict, milliseconds per stage and ``total``.
    """

    grasps: GraspSet
    frame: ObjectFrame
    boundary: Outline
    boundary_normals: np.ndarray
    candidates: PairScores
    params: PlanParams
    diagnostics: dict = field(default_factory=dict)
    timing_ms: dict = field(default_factory=dict)
    obstacles: Obstacles | None = None
    cloud: np.ndarray | None = None
    reach: object = None

    @property
    def strategy(self) -> str:
        return self.params.scoring.strategy

    def ranked(self, strategy: str, k: int | None = None) -> GraspSet:
        """The best ``k`` grasps under another strategy, from the same candidates (no recomputation
        of the outline, normals or pair scores)."""
        return _select(self.frame, self.boundary, self.boundary_normals, self.candidates,
                       self.params, strategy, k or self.params.top_k, self.obstacles, {},
                       self.cloud, self.reach,
                       patches=_PatchTest.wanted(self.cloud, self.params, strategy, self.obstacles))


def plan(points, *, max_opening: float | None = None, strategy: str | None = None,
         top_k: int | None = None, viewpoint=None, params: PlanParams | None = None,
         obstacles: Obstacles | None = None, centroid=None, reach=None,
         labels=None) -> PlanResult:
    """Plan parallel-gripper grasps on one object's point cloud (the paper's method).

    Parameters
    ----------
    points : (N, 3) float, metres, any frame (the "cloud" frame). Rows with NaN/inf are dropped
        and counted in the diagnostics.
    max_opening : float, metres. The gripper's maximum opening u (overrides params.gripper).
    strategy : "combined" | "angle" | "centroid" (overrides params.scoring.strategy).
    top_k : int, how many grasps to return (overrides params.top_k).
    viewpoint : (3,) float, metres, cloud frame: where the sensor is (default: the origin).
    params : PlanParams, every other tuning parameter.
    obstacles : what the open gripper must not hit (reach.collision.Obstacles, cloud frame);
        default: the object's own points. Ignored when params.collision.enabled is False.
    centroid : (3,) the object's centroid O when known better than the points' mean (eq. 9),
        e.g. a recognised model's volume centroid; the principal axes still come from the points.
    reach : callable, gripper pose T (4, 4), cloud frame -> bool: whether the robot can execute
        it (e.g. its inverse kinematics for the pre-grasp, grasp and lift poses). Approaches it
        rejects are skipped like colliding ones. Only used with the collision check on.
    labels : (N,) int, a segment label per point (perception/convexity.py): a pair's two contacts
        must carry the same label (so that a grasp never closes on two touching objects).

    Raises
    ------
    InvalidCloud : wrong shape, too few finite points, degenerate (collinear) cloud.
    InvalidParameter : a parameter out of range.
    NoGraspFound : no grasp survives (the message gives, per stage, how many candidates were
        rejected and why: too wide (with the object's smallest outline width), normals, friction,
        collision).
    """
    params = _merge(params or PlanParams(), max_opening, strategy, top_k, viewpoint)
    if centroid is not None:
        try:
            c = np.asarray(centroid, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            c = np.zeros(0)
        if c.shape != (3,) or not np.isfinite(c).all():
            raise InvalidParameter(f"centroid must be 3 finite numbers (metres), got {centroid!r}")
        centroid = c
    if params.normals.source == "auto":
        params = params.replace(normals={"source": "cloud"})
    timer = _Timer()
    pts, index, diag = _validate(points, params)
    if labels is not None:
        labels = np.asarray(labels).reshape(-1)[index]
    timer.lap("validate")
    frame = _frame(pts, params, obstacles, centroid, diag)
    timer.lap("frame")
    outline = _outline(pts, frame, params, obstacles, diag)
    timer.lap("boundary")
    robust = params.scoring.strategy == "robust"
    point_normals = None
    if robust or params.normals.source == "cloud":
        point_normals = cloud_normals(pts, k=params.normals.k)
    rings = [outline, *_sections(pts, frame, params, obstacles)]
    nk = params.normals
    normals = np.concatenate([boundary_normals(pts, ring, frame, source=nk.source, k=nk.k,
                                               outline_k=nk.outline_k, point_normals=point_normals)
                              for ring in rings])    # each ring's outward side is its own
    if len(rings) > 1:
        diag["n_sections"] = len(rings) - 1
        outline = Outline.joined(rings)
    timer.lap("normals")
    g = params.gripper
    # a pair's two contacts lie on one ring (the outline, or one section): each ring is paired
    # on its own
    slices = outline.rings()
    blocks = [pair_blocks(outline.points[r], g.max_width, min_width=min_width(params))
              for r in slices]
    timer.lap("pairs")
    n_total = sum((r.stop - r.start) * (r.stop - r.start - 1) // 2 for r in slices)
    count = sum(b.count for b in blocks)
    diag.update({"n_outline_vertices": len(outline), "hull": params.boundary.hull,
                 "normal_source": params.normals.source, "n_pairs_considered": n_total,
                 "n_candidates": count, "n_rejected_width": int(n_total - count)})
    if count == 0:
        raise NoGraspFound(_explain_no_grasp("width", params, diag, outline))
    scores = PairScores.concatenate(
        [score_candidates(outline.points[r], normals[r], frame.centroid, b)
         for r, b in zip(slices, blocks)], [r.start for r in slices])
    _feasible(scores, params, diag)
    timer.lap("scoring")
    if diag["n_feasible"] == 0:
        raise NoGraspFound(_explain_no_grasp("normals", params, diag, outline, scores))
    if not params.collision.enabled:
        obstacles = None
    elif obstacles is None:
        obstacles = Obstacles.of(pts)
    vertex_labels = None if labels is None else labels[outline.index]
    if point_normals is not None and (robust or params.collision.pad_check):
        point_normals = _toward(point_normals, pts, np.asarray(params.viewpoint, dtype=float))
    sc = params.scoring
    grasps, tried, budget = GraspSet.empty(), set(), params.collision.max_pairs
    searches: dict = {}
    patches = _PatchTest.wanted(pts, params, sc.strategy, obstacles)
    tiered = obstacles is not None and sc.safe_contact_angle < sc.contact_angle_limit
    if tiered:
        # first the pairs that hold with half the friction (config.ScoreParams)
        grasps = _select(frame, outline, normals, scores,
                         params.replace(scoring={"max_contact_angle": sc.safe_contact_angle}),
                         sc.strategy, params.top_k, obstacles, diag, pts, reach,
                         labels=vertex_labels, max_checks=budget, point_normals=point_normals,
                         tried=tried, patches=patches, searches=searches)
        diag["n_safe_friction_grasps"] = len(grasps)
    if len(grasps) < params.top_k:
        # then the others, after them, within what is left of the search (the pairs checked are
        # not checked again)
        n_safe = diag.get("n_collision_checked", 0) if tiered else 0
        collided = diag.get("n_rejected_collision", 0) if tiered else 0
        rest = _select(frame, outline, normals, scores, params, sc.strategy,
                       params.top_k - len(grasps), obstacles, diag, pts, reach,
                       labels=vertex_labels, max_checks=max(1, budget - n_safe),
                       point_normals=point_normals, tried=tried, patches=patches,
                       searches=searches)
        grasps = GraspSet.concatenate([grasps, rest]) if len(grasps) else rest
        diag["n_collision_checked"] += n_safe
        diag["n_rejected_collision"] += collided
    cp = params.collision
    extra = tuple(o for o in cp.shallow_fallback if o not in cp.depth_offsets)
    passes = [("shallow_fallback", MIN_TIP_CLEARANCE)]
    if cp.flat_pass:
        passes.append(("flat_pass", FLAT_TIP_CLEARANCE))
    for flag, tip_clearance in passes:
        if len(grasps) or obstacles is None or not extra:
            break
        # none at full depth: shallower grasps (less of the pads on the object, the tips nearer
        # the table) beat none; an object flatter than that: the fingertips just above the table
        diag.setdefault("n_collision_checked_full_depth", diag["n_collision_checked"])
        diag[flag] = True
        grasps = _select(frame, outline, normals, scores,
                         params.replace(collision={"depth_offsets": cp.depth_offsets + extra,
                                                   "pad_overlap": min(cp.pad_overlap,
                                                                      MIN_PAD_OVERLAP),
                                                   "tip_clearance": min(cp.tip_clearance,
                                                                        tip_clearance)}),
                         params.scoring.strategy, params.top_k, obstacles, diag, pts, reach,
                         max_checks=max(1, params.collision.max_pairs // 4), labels=vertex_labels,
                         point_normals=point_normals, patches=patches)
    timer.lap("pose")
    timing = dict(timer.ms)
    timing["total"] = float(sum(timing.values()))
    if len(grasps) == 0:
        raise NoGraspFound(_explain_no_grasp("collision", params, diag, outline, reach=reach,
                                             extra=extra))
    diag.pop("n_collision_checked_full_depth", None)
    return PlanResult(grasps=grasps, frame=frame, boundary=outline, boundary_normals=normals,
                      candidates=scores, params=params, diagnostics=diag, timing_ms=timing,
                      obstacles=obstacles, cloud=pts, reach=reach)


def _validate(points, params: PlanParams) -> tuple[np.ndarray, np.ndarray, dict]:
    """The finite points (M, 3), their rows in the input (M,), and the first diagnostics;
    InvalidCloud when too few are left."""
    raw = as_points(points)
    finite = finite_points(raw)
    pts = finite.points
    need = max(MIN_POINTS, params.normals.k if params.normals.source == "cloud" else 0)
    if len(pts) < need:
        dropped = f" ({finite.n_dropped} dropped as NaN/inf)" if finite.n_dropped else ""
        raise InvalidCloud(f"too few points: {len(pts)} finite points{dropped}; the outline and "
                           f"normals need at least {need}")
    check_extent(pts, what="the object cloud")
    return pts, finite.index, {"n_input_points": int(len(raw)),
                               "n_nonfinite_dropped": finite.n_dropped, "n_points": int(len(pts))}


def _lowest_tip(params: PlanParams) -> float:
    """The lowest the fingertips go above the support plane (m): collision.tip_clearance plus the
    boxes' clearance."""
    return params.collision.tip_clearance + params.collision.clearance


def _outline(pts: np.ndarray, frame: ObjectFrame, params: PlanParams, obstacles,
             diag: dict) -> Outline:
    """The object's outline (boundary.py); with boundary.reachable_only and a support plane, of
    the points no lower above it than the fingertips may go (collision.tip_clearance plus the
    clearance): what lies below them the pads never touch. All points when fewer than
    MIN_POINTS are that high (a part flatter than the fingertips' clearance)."""
    b = params.boundary
    plane = None if obstacles is None else obstacles.plane
    if b.reachable_only and plane is not None and params.collision.enabled:
        keep = np.flatnonzero(plane_heights(pts, plane) >= _lowest_tip(params))
        if MIN_POINTS <= len(keep) < len(pts):
            try:
                part = extract_outline(pts[keep], frame, hull=b.hull, concave_ratio=b.concave_ratio)
            except InvalidCloud:
                part = None
            if part is not None:
                diag["n_outline_points_below_tips"] = int(len(pts) - len(keep))
                return dataclasses.replace(part, index=keep[part.index])
    return extract_outline(pts, frame, hull=b.hull, concave_ratio=b.concave_ratio)


SECTION_POINTS = 30         # a cross-section needs at least this many points


def _sections(pts: np.ndarray, frame: ObjectFrame, params: PlanParams, obstacles) -> list[Outline]:
    """boundary.sections cross-sections of the object (support plane known, outline_plane
    "support"): the outline of the points within boundary.section_thickness / 2 of each of
    ``sections`` heights above the table, spread evenly from the lowest the fingertips go
    (collision.tip_clearance + clearance) to the object's top, each vertex snapped to the point
    nearest its section's plane (boundary.py), so that a pair on a section closes at that height:
    a bottle's neck, a handle, a rim that the footprint outline hides. Sections with fewer than
    SECTION_POINTS points or no area are left out."""
    b = params.boundary
    plane = None if obstacles is None else obstacles.plane
    if b.sections <= 0 or plane is None or b.outline_plane != "support":
        return []
    h = plane_heights(pts, plane)
    lowest = _lowest_tip(params)
    top = float(np.percentile(h, 99))
    half = b.section_thickness / 2
    if top - lowest <= 2 * half:
        return []
    h_c = float(plane_heights(frame.centroid[None], plane)[0])
    # the section planes share the frame's axes; only its centroid moves along the normal
    axis_sign = 1.0 if frame.axes[2] @ plane[:3] >= 0 else -1.0
    out = []
    for z in lowest + half + (top - lowest - 2 * half) * (np.arange(b.sections) + 0.5) / b.sections:
        keep = np.flatnonzero(np.abs(h - z) <= half)
        if len(keep) < SECTION_POINTS:
            continue
        at = ObjectFrame(centroid=frame.centroid + axis_sign * (z - h_c) * frame.axes[2],
                         axes=frame.axes, variances=frame.variances)
        try:
            ring = extract_outline(pts[keep], at, hull=b.hull, concave_ratio=b.concave_ratio)
        except InvalidCloud:
            continue
        out.append(dataclasses.replace(ring, index=keep[ring.index]))
    return out


def _frame(pts: np.ndarray, params: PlanParams, obstacles, centroid, diag: dict) -> ObjectFrame:
    """The object's frame: the plane parallel to the support plane (when known and asked for) or
    the PCA principal plane, with the given centroid O if any."""
    support = obstacles.plane if obstacles is not None else None
    if params.boundary.outline_plane == "support" and support is not None:
        frame = support_frame(pts, support[:3])
        diag["outline_plane"] = "support"
    else:
        frame = principal_frame(pts)
        diag["outline_plane"] = "principal"
    if centroid is not None:
        frame = ObjectFrame(centroid=np.asarray(centroid, dtype=np.float64).reshape(3),
                            axes=frame.axes, variances=frame.variances)
    return frame


def _feasible(scores: PairScores, params: PlanParams, diag: dict) -> None:
    """Count the pairs that can be grasped at all (normals opposed, within the contact angle and
    friction limits) and why the others cannot, into ``diag``."""
    sc = params.scoring
    theta_max = scores.theta_max
    n_same_way = int(np.count_nonzero(np.isinf(theta_max)))
    n_normals = int(np.count_nonzero(np.isfinite(theta_max) & (theta_max > sc.max_contact_angle)))
    n_feasible = int(np.count_nonzero(theta_max <= sc.contact_angle_limit))
    diag["n_rejected_not_opposed"] = n_same_way
    diag["n_rejected_contact_angle"] = n_normals
    diag["n_rejected_friction"] = int(len(scores.pairs) - n_feasible - n_same_way - n_normals)
    diag["n_feasible"] = n_feasible


def _explain_no_grasp(stage: str, params: PlanParams, diag: dict, outline: Outline,
                      scores: PairScores | None = None, *, reach=None, extra=()) -> str:
    """The one-line reason that ``stage`` ("width", "normals" or "collision") left no grasp, with
    the counts of every step before it."""
    g = params.gripper
    n = diag["n_outline_vertices"]
    if stage in ("width", "normals"):
        width = min_outline_width(outline.plane_coords)
        diag["min_outline_width"] = width
        if width > g.max_width:
            return _too_wide(width, g)
    if stage == "width":
        return (f"no candidate pair among {n} outline vertices within {g.max_width:.4f} m "
                f"(the outline is too sparse; smallest outline width {width:.4f} m)")
    if stage == "normals":
        best = float(scores.theta_max.min())
        closest = (f"closest: {best:.3f} rad, needing mu = {np.tan(best):.2f}" if np.isfinite(best)
                   else "none has opposing normals")
        return (f"no graspable pair: of the {len(scores.pairs)} pairs that fit the gripper "
                f"({diag['n_rejected_width']} were too wide), {diag['n_rejected_not_opposed']} have "
                f"normals that do not oppose, {diag['n_rejected_contact_angle']} a contact normal "
                f"more than max_contact_angle = {params.scoring.max_contact_angle:.3f} rad from the "
                f"closing line and {diag['n_rejected_friction']} need more friction than mu = "
                f"{params.scoring.friction} ({closest}); smallest outline width {width:.4f} m")
    n_full = diag.get("n_collision_checked_full_depth", diag["n_collision_checked"])
    return (f"no collision-free grasp: {diag['n_candidates']} pairs fit the gripper "
            f"({diag['n_rejected_width']} too wide), {diag['n_feasible']} have opposing normals "
            f"within the contact-angle / friction limit, and the {n_full} best of them "
            f"collide with the scene{' or are out of reach' if reach is not None else ''}"
            f"{' or their pads would meet a slope, an edge or nothing' if params.scoring.strategy == 'robust' else ''} at every "
            f"one of the {len(params.collision.tilts)} approach directions tried"
            + (f" (the {diag['n_collision_checked']} best also up to {-min(extra):.3f} m shallower"
               + (f", the fingertips down to {FLAT_TIP_CLEARANCE:.3f} m above the table"
                  if diag.get("flat_pass") else "") + ")"
               if diag.get("shallow_fallback") else "")
            + f" ({diag.get('closest_miss', '')})")


def _too_wide(width: float, g) -> str:
    return (f"object too wide for the gripper: its smallest outline width is {width:.4f} m, but "
            f"pairs must be at most (1 - {g.width_margin:g}) x u = {g.max_width:.4f} m wide "
            f"(u = {g.max_opening:g} m)")


def _merge(params: PlanParams, max_opening, strategy, top_k, viewpoint) -> PlanParams:
    changes: dict = {}
    if max_opening is not None:
        changes["gripper"] = {"max_opening": max_opening}
    if strategy is not None:
        changes["scoring"] = {"strategy": strategy}
    if top_k is not None:
        changes["top_k"] = top_k
    if viewpoint is not None:
        changes["viewpoint"] = tuple(np.asarray(viewpoint, dtype=float).ravel())
    return params.replace(**changes) if changes else params


MAX_COLLISION_CHECKS = 400


@dataclass(frozen=True)
class _Selected:
    """One selected pair: its index in the candidates, exact contact angles (rad), ranking score,
    approach tilt (rad), pose T (4, 4) and depth offset along the approach (m)."""

    candidate: int
    theta_i: float
    theta_j: float
    score: float
    tilt: float
    pose: np.ndarray
    offset: float
    robustness: float = float("nan")
    pad_width: float = float("nan")
    moment_arm: float = float("nan")
    pad_patch: float = float("nan")
    pad_inset: float = float("nan")


def _select(frame: ObjectFrame, outline: Outline, normals: np.ndarray, scores: PairScores,
            params: PlanParams, strategy: str, k: int, obstacles: Obstacles | None,
            diag: dict, cloud: np.ndarray, reach=None,
            max_checks: int = MAX_COLLISION_CHECKS, labels: np.ndarray | None = None,
            point_normals: np.ndarray | None = None, tried: set | None = None,
            patches: "_PatchTest | None" = None, searches: dict | None = None) -> GraspSet:
    """The k best pairs under ``strategy`` that the gripper can reach, as a GraspSet with poses.

    Pairs are taken in rank order; with obstacles, each one's approach directions are tried in
    the configured order and the first collision-free one is used; pairs with none are skipped.
    Pairs whose pads would land on ground the camera did not see free come after all the others;
    poses whose pads would first touch near the fingertips or on a small patch (``patches``:
    collision.min_touch_inset, min_pad_patch) lose collision.thin_penalty points of their score
    (0: after all the others).
    labels : (n,) a segment label per outline vertex, or None: pairs across two segments are
    skipped (two touching objects). tried : candidate indices already checked by an earlier
    call (skipped, not counted); every pair checked here is added to it. searches : the pose
    searches of earlier calls on this object (by gripper and collision parameters), reused.
    strategy "robust": pairs are taken in the order of C, and each reachable one is weighed by
    reach/hold.py (its pads' contact in 3D must pass; score = C x robustness x gravity factor)
    among at least ROBUST_POOL of them; ``point_normals`` (N, 3) are the cloud's, facing the camera.
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    sc, cp = params.scoring, params.collision
    robust = strategy == "robust"
    order = "combined" if robust else strategy
    approach = approach_direction(frame.plane_normal, frame.centroid, np.asarray(params.viewpoint))
    kwargs = dict(weight_angle=sc.weight_angle, weight_centroid=sc.weight_centroid,
                  max_contact_angle=sc.contact_angle_limit)
    want = max(k, ROBUST_POOL) if robust else k
    m = want if obstacles is None else min(max(4 * want, 40), max_checks)
    search = hold = None
    if robust or (obstacles is not None and cp.pad_check):
        # the pads' 3D contact as a test of every pose (robust: instead of the closing sweep;
        # pad_check: beside it, the ranking staying the strategy's)
        hold = _holding(cloud, point_normals, obstacles, params)
    if obstacles is not None:
        accept = reach
        if hold is not None:
            pads_ok = hold.pads_ok
            accept = pads_ok if reach is None else (lambda T: pads_ok(T) and reach(T))
        # an earlier tier's search serves when it checks the same (no pad test of its own)
        shared = searches if hold is None else None
        key = (params.gripper, params.collision)
        search = None if shared is None else shared.get(key)
        if search is None:
            search = _pose_search(obstacles, params.replace(collision={"closing_sweep": False})
                                  if robust else params, cloud, accept)
            if shared is not None:
                shared[key] = search
        if robust:
            hold = dataclasses.replace(hold, search=search)
    if order == "hold":         # A*, the same for every round below
        kwargs["a_best"] = best_angle(scores, outline.points, normals, sc.contact_angle_limit)
    pad_fail: dict[str, int] = {}
    seen = obstacles.seen if obstacles is not None and cp.unseen_landing < 1.0 else None
    # in a scene of several objects: the others' points, to tell space hidden behind them
    others = None if seen is None or not obstacles.has_others else obstacles.others_within
    rows: list[_Selected] = []
    unseen: list[_Selected] = []
    thin: list[_Selected] = []          # small pad patches or insets: demoted (thin_penalty)
    patch = patches if search is not None else None
    checked = collided = n_checked = two = hidden = again = 0

    def skipped(q: int) -> str | None:
        """Why the loop below skips pair q (of this round's ``best``) without a search: "again"
        (checked by an earlier call), "two" (its contacts on two segments), or None."""
        if tried is not None and best[q] in tried:
            return "again"
        a, b = scores.pairs[best[q]]
        return "two" if labels is not None and labels[a] != labels[b] else None

    while True:
        best, th_i, th_j, ranking = best_pairs(scores, outline.points, normals, frame.centroid,
                                               order, m, **kwargs)
        ij = scores.pairs[best[checked:]]          # the new pairs' poses, in one go
        pair_points, pair_normals = outline.points[ij], normals[ij]        # (n, 2, 3) each
        poses = grasp_poses(pair_points[:, 0], pair_points[:, 1], approach, frame.axes[:2])
        ahead = _Lookahead(search, poses, pair_points, pair_normals)
        for r in range(checked, len(best)):
            if search is not None and n_checked >= max_checks:
                break
            why = skipped(r)
            if why == "again":
                again += 1          # checked by an earlier call: skipped like a two-segment pair
                continue
            p = r - checked
            if search is not None and why is None and not ahead.knows(p):
                # the pairs from here on that this loop will search, in one compiled call up to
                # the first that has a pose
                ahead.search(itertools.islice(
                    (q - checked for q in range(r, len(best)) if skipped(q) is None),
                    max(1, min(max_checks - n_checked, LOOKAHEAD))))
            if tried is not None:
                tried.add(int(best[r]))
            if why == "two":
                two += 1            # across two segments: skipped without using up the checks
                continue
            i, j = scores.pairs[best[r]]
            contacts = pair_points[p]
            if search is not None:
                n_checked += 1
                found = ahead.found(p)
                if found is None:
                    collided += 1
                    if "closest_miss" not in diag:
                        diag["closest_miss"] = (f"the best of them, pair ({i}, {j}) with score "
                                                f"{ranking[r]:.2f}, width {poses['widths'][p]:.4f} m")
                    continue
                T, tilt, back = found
                row = _Selected(int(best[r]), th_i[r], th_j[r], ranking[r], tilt, T, back)
            else:
                row = _Selected(int(best[r]), th_i[r], th_j[r], ranking[r], 0.0,
                                poses["poses"][p], 0.0)
            if robust and hold is not None:
                at = contacts + row.offset * row.pose[:3, 2]
                pads, r_share, factor, arm = hold.evaluate(row.pose, at, pair_normals[p])
                if not pads.ok:
                    pad_fail[pads.reason] = pad_fail.get(pads.reason, 0) + 1
                    continue
                row = dataclasses.replace(row, score=row.score * r_share * factor,
                                          robustness=r_share, pad_width=pads.width, moment_arm=arm)
            if search is not None:
                if seen is not None:
                    behind, unseen_part = seen.landing(T, contacts + back * T[:3, 2],
                                                       params.gripper, others)
                    if behind:      # a fingertip would go down where a neighbour hides the space
                        hidden += 1
                        continue
                    if unseen_part > cp.unseen_landing:
                        unseen.append(row)
                        continue
            if patch is not None:
                area, inset = patch.touch(T, cp.tip_clearance)
                row = dataclasses.replace(row, pad_patch=area, pad_inset=inset)
                if area < cp.min_pad_patch or inset < cp.min_touch_inset:
                    thin.append(row)
                    if len(thin) >= THIN_POOL * want:
                        break       # enough to fall back on: better touches are not coming
                    continue
            rows.append(row)
            if len(rows) == want:
                break
        checked = len(best)
        if len(rows) == want or len(best) < m or checked - two - again >= max_checks \
                or (search is not None and n_checked >= max_checks) \
                or len(thin) >= THIN_POOL * want:
            break
        m *= 4          # pairs skipped above (two segments, checked before) do not count: grow fast
    if robust:
        rows = sorted(rows, key=lambda r: -r.score)[:k]
        unseen = sorted(unseen, key=lambda r: -r.score)
        diag["n_rejected_pads"] = int(sum(pad_fail.values()))
        diag["pad_failures"] = pad_fail
    n_thin = len(thin)
    if cp.thin_penalty > 0 and thin:
        # a soft tier: each such pose comes after the others scoring less than the penalty
        # below it, before those lower still (stable: the order within each kind is kept)
        keyed = [(r.score, r) for r in rows] + [(r.score - cp.thin_penalty, r) for r in thin]
        rows, thin = [r for _, r in sorted(keyed, key=lambda e: -e[0])][:k], []
    rows += (thin + unseen)[:k - len(rows)]
    diag["n_collision_checked"] = n_checked
    if patch is not None:
        diag["n_small_pad_patch"] = n_thin
    if seen is not None:
        diag["n_unseen_landing"] = len(unseen)
    diag["n_rejected_collision"] = collided
    if labels is not None:
        diag["n_rejected_two_segments"] = two
    if others is not None:
        diag["n_rejected_hidden"] = hidden
    return _grasp_set(rows, outline, normals, scores)


LOOKAHEAD = 16      # pairs searched in one compiled call at most (the next call goes on)


class _Lookahead:
    """The pose search of a batch of pairs (rows p of ``poses``, ``pair_points``,
    ``pair_normals``) run ahead of _select's loop: ``search(rows)`` searches the rows in
    turn, up to the first that has a pose; ``knows(p)``, whether row p's
    answer is known since; ``found(p)``, that answer (PoseSearch.find's)."""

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
class _PatchTest:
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
               obstacles) -> "_PatchTest | None":
        """The test when the poses are searched (obstacles), collision.min_pad_patch or
        min_touch_inset is on and the strategy is not robust (which weighs the pads itself);
        else None."""
        cp = params.collision
        if obstacles is None or strategy == "robust" or (cp.min_pad_patch <= 0
                                                         and cp.min_touch_inset <= 0):
            return None
        return cls.of(cloud, params.gripper)

    @classmethod
    def of(cls, cloud: np.ndarray, gripper) -> "_PatchTest":
        tree = cKDTree(cloud)
        d, _ = tree.query(cloud[::max(1, len(cloud) // 500)], k=2)
        reach = math.hypot(gripper.max_opening / 2, gripper.finger_thickness / 2,
                           max(gripper.tip_depth, gripper.finger_length - gripper.tip_depth))
        return cls(cloud, tree, float(np.median(d[:, 1])), gripper, reach)

    def touch(self, T: np.ndarray, shorter: float) -> tuple[float, float]:
        """(smaller pad patch m^2, smaller inset m) at pose T, the fingers ``shorter`` m
        shorter (pad_touch)."""
        idx = self.tree.query_ball_point(T[:3, 3], self.reach)
        return pad_touch(self.points[idx], T, self.gripper, spacing=self.spacing, shorter=shorter)


def _holding(cloud: np.ndarray, point_normals: np.ndarray, obstacles: Obstacles | None,
             params: PlanParams) -> Holding:
    """What the robust strategy's hold test of this object's grasps shares (reach/hold.py)."""
    plane = None if obstacles is None else obstacles.plane
    up = None if plane is None else plane[:3] / np.linalg.norm(plane[:3])
    if point_normals is None:
        point_normals = _toward(cloud_normals(cloud, k=params.normals.k), cloud,
                                np.asarray(params.viewpoint, dtype=float))
    g = params.gripper
    pad_kw = dict(max_angle=params.scoring.contact_angle_limit, min_width=min_width(params),
                  max_width=g.max_width)
    return Holding(cloud, point_normals, cKDTree(cloud), centre_of_mass(cloud, up, plane), up, g,
                   pad_kw)


def _pose_search(obstacles: Obstacles, params: PlanParams, cloud: np.ndarray, reach) -> PoseSearch:
    cp = params.collision
    # the cloud's k-d tree is only needed to keep shallower re-posed grasps on the object
    shallower = any(o < 0 for o in cp.depth_offsets)
    up = None if obstacles.plane is None else obstacles.plane[:3] / np.linalg.norm(obstacles.plane[:3])
    return PoseSearch(obstacles, params.gripper, cp, cKDTree(cloud) if shallower else None,
                      reach, up)


def _grasp_set(rows: list[_Selected], outline: Outline, normals: np.ndarray,
               scores: PairScores) -> GraspSet:
    if not rows:
        return GraspSet.empty()
    cidx = np.array([r.candidate for r in rows])
    th_i = np.array([r.theta_i for r in rows])
    th_j = np.array([r.theta_j for r in rows])
    poses = np.stack([r.pose for r in rows])
    idx = scores.pairs[cidx]
    offsets = np.array([r.offset for r in rows])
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
        scores=np.array([r.score for r in rows]), poses=poses,
        approach_tilts=np.array([r.tilt for r in rows]), depth_offsets=offsets,
        mu_required=np.tan(np.maximum(th_i, th_j)),
        robustness=np.array([r.robustness for r in rows]),
        pad_widths=np.array([r.pad_width for r in rows]),
        moment_arms=np.array([r.moment_arm for r in rows]),
        pad_patches=np.array([r.pad_patch for r in rows]),
        pad_insets=np.array([r.pad_inset for r in rows]),
    )
