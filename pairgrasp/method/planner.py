"""The driver: from one object's point cloud to a ranked list of grasps, as named steps.

``plan``: validate -> ``_frame`` (frame.py: PCA, or the support-parallel plane) -> outline
(boundary.py) and ``_rings`` (its cross-sections, the boundary normals: normals.py) ->
``_candidates``: the pairs (pairs.py) scored A, B, C (scoring.py), ``_feasible`` (opposing
normals, contact angle, friction) -> ``select``: the candidates examined in the strategy's order,
each test filling its column of the candidate table (candidates.py: pose search, pads, landing,
touch), put in order by the one ranking policy (policy.py) -> a GraspSet. When a step leaves
nothing, ``_explain_no_grasp`` says why, with the counts of every step.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .._common import plane_heights
from ..config import STRATEGIES, PlanParams, default_params
from ..errors import InvalidCloud, InvalidParameter, NoGraspFound
from ..perception.cloud_io import MILLIMETRES, as_points, check_extent, finite_points
from ..perception.completion import mirror_completion
from ..perception.visibility import fill_below
from ..reach.collision import Obstacles
from ..reach.hold import centre_of_mass
from .boundary import Outline, extract_outline, min_outline_width
from .candidates import (CandidateTable, Context, PatchTest, Pool, grasp_set, min_width, toward,
                         walk)
from .frame import ObjectFrame, principal_frame, support_frame
from .grasps import GraspSet
from .normals import boundary_normals, cloud_normals
from .pairs import pair_blocks
from .policy import Policy, far, safe_friction, wedge_limit
from .scoring import PairScores, score_candidates

MIN_POINTS = 10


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
    table : candidates.CandidateTable, every candidate examined, with each test's column.
    context : what the candidates' tests shared (for :meth:`ranked`).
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
    table: CandidateTable | None = None
    context: Context | None = None

    @property
    def strategy(self) -> str:
        return self.params.scoring.strategy

    def ranked(self, strategy: str, k: int | None = None) -> GraspSet:
        """The best ``k`` grasps under another strategy, from the same candidates (no recomputation
        of the outline, normals or pair scores), chosen as :func:`plan` chooses them."""
        ctx = self.context
        params = self.params.replace(scoring={"strategy": strategy})
        ctx = dataclasses.replace(ctx, tried=set(), patches=PatchTest.wanted(
            self.cloud, params, strategy, self.obstacles))
        return select(ctx, params, strategy, k or self.params.top_k, {})[0]


@dataclass(frozen=True)
class Known:
    """What a caller knows about an object beyond its points (the scene driver: method/scene.py).

    obstacles : what the open gripper must not hit (reach.collision.Obstacles, cloud frame);
        default: the object's own points. Ignored when params.collision.enabled is False.
    centroid : (3,) the object's centroid O when known better than the points' mean (eq. 9),
        e.g. a recognised model's volume centroid; the principal axes still come from the points.
    labels : (N,) int, a segment label per point (perception/convexity.py): a pair's two contacts
        must carry the same label (so that a grasp never closes on two touching objects).
    whole_centre : (3,) the estimated centre of mass of the Euclidean cluster this object was
        cut from (touching objects split at concave creases; reach/hold.py centre_of_mass): the
        object may be a piece of one body, so the hold ranking's lever arm is also measured to it.
    """

    obstacles: Obstacles | None = None
    centroid: object = None
    labels: object = None
    whole_centre: object = None


def plan(points, *, max_opening: float | None = None, strategy: str | None = None,
         top_k: int | None = None, viewpoint=None, params: PlanParams | None = None,
         reach=None, known: Known | None = None) -> PlanResult:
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
    reach : callable, gripper pose T (4, 4), cloud frame -> bool: whether the robot can execute
        it (e.g. its inverse kinematics for the pre-grasp, grasp and lift poses). Approaches it
        rejects are skipped like colliding ones. Only used with the collision check on.
    known : :class:`Known`, the obstacles, a better centroid and segment labels, when known.

    Raises
    ------
    InvalidCloud : wrong shape, too few finite points, degenerate (collinear) cloud.
    InvalidParameter : a parameter out of range.
    NoGraspFound : no grasp survives (the message gives, per stage, how many candidates were
        rejected and why: too wide (with the object's smallest outline width), normals, friction,
        collision).
    """
    params = _merge(params or default_params(), max_opening, strategy, top_k, viewpoint)
    known = known or Known()
    obstacles, labels = known.obstacles, known.labels
    centroid = _checked_centroid(known.centroid)
    whole_centre = _checked_centroid(known.whole_centre, "whole_centre")
    if params.normals.source == "auto":
        params = params.replace(normals={"source": "cloud"})
    timer = _Timer()
    pts, index, diag = _validate(points, params)
    if labels is not None:
        labels = np.asarray(labels).reshape(-1)[index]
    timer.lap("validate")
    if params.boundary.mirror and centroid is None:
        pts, labels = _mirrored(pts, labels, obstacles, params, diag)
        timer.lap("mirror")
    frame = _frame(pts, params, obstacles, centroid, diag)
    timer.lap("frame")
    outline = _outline(pts, frame, params, obstacles, diag)
    timer.lap("boundary")
    outline, normals, point_normals = _rings(pts, frame, outline, params, obstacles, diag)
    timer.lap("normals")
    scores = _candidates(outline, normals, frame, params, diag, timer)
    if not params.collision.enabled:
        obstacles = None
    elif obstacles is None:
        obstacles = Obstacles.of(pts)
    robust = params.scoring.strategy == "robust"
    if point_normals is not None and (robust or params.collision.pad_check):
        point_normals = toward(point_normals, pts, np.asarray(params.viewpoint, dtype=float))
    mass_centres = _mass_centres(pts, centroid, whole_centre, obstacles) \
        if params.scoring.strategy == "hold" else None
    solid = None
    if obstacles is not None and obstacles.plane is not None and params.collision.widening:
        solid = np.concatenate([pts, fill_below(pts, obstacles.plane, obstacles.seen)[0]])
    ctx = Context(frame, outline, normals, scores, pts, obstacles, reach,
                  None if labels is None else labels[outline.index], point_normals,
                  PatchTest.wanted(pts, params, params.scoring.strategy, obstacles), solid,
                  mass_centres=mass_centres)
    grasps, table = select(ctx, params, params.scoring.strategy, params.top_k, diag)
    timer.lap("pose")
    timing = dict(timer.ms)
    timing["total"] = float(sum(timing.values()))
    if len(grasps) == 0:
        raise NoGraspFound(_explain_no_grasp("collision", params, diag, outline, reach=reach))
    return PlanResult(grasps=grasps, frame=frame, boundary=outline, boundary_normals=normals,
                      candidates=scores, params=params, diagnostics=diag, timing_ms=timing,
                      obstacles=obstacles, cloud=pts, reach=reach, table=table, context=ctx)


NEIGHBOUR_GAP = 0.005   # m: a mirror image point this near another object's point is dropped


def _mirrored(pts: np.ndarray, labels, obstacles, params: PlanParams, diag: dict):
    """The points completed by their mirror image (boundary.mirror, perception/completion.py),
    with the labels of the points each image came from; diag["mirror"] says what was found.
    In a scene, no image point is kept within NEIGHBOUR_GAP of another object."""
    if obstacles is None:
        return pts, labels
    found = mirror_completion(pts, obstacles.plane, obstacles.seen, params.viewpoint)
    if found is None:
        return pts, labels
    diag["mirror"] = {"accepted": found.accepted, "added": int(len(found.added)),
                      "agreement": found.agreement, "contradiction": found.contradiction}
    if not found.accepted:
        return pts, labels
    added, source = found.added, found.source
    if obstacles.has_others and len(added):
        # an image point next to another object is where that one stands, not this one's
        # hidden side (the camera may not see between them)
        d, i = obstacles.tree.query(added, distance_upper_bound=NEIGHBOUR_GAP)
        clash = d <= NEIGHBOUR_GAP
        clash[clash] = ~obstacles.exempt[i[clash]]
        added, source = added[~clash], source[~clash]
        diag["mirror"]["added"] = int(len(added))
    if labels is not None:
        labels = np.concatenate([labels, labels[source]])
    return np.concatenate([pts, added]), labels


def _checked_centroid(centroid, name: str = "centroid"):
    if centroid is None:
        return None
    try:
        c = np.asarray(centroid, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        c = np.zeros(0)
    if c.shape != (3,) or not np.isfinite(c).all():
        raise InvalidParameter(f"{name} must be 3 finite numbers (metres), got {centroid!r}")
    return c


def _rings(pts: np.ndarray, frame: ObjectFrame, outline: Outline, params: PlanParams, obstacles,
           diag: dict):
    """The outline and its cross-sections as one Outline of rings, the normals at their vertices
    (each ring's outward side its own) and the cloud's normals (None when not estimated)."""
    point_normals = None
    if params.scoring.strategy == "robust" or params.normals.source == "cloud":
        point_normals = cloud_normals(pts, k=params.normals.k)
    rings = [outline, *_sections(pts, frame, params, obstacles)]
    nk = params.normals
    normals = np.concatenate([boundary_normals(pts, ring, frame, source=nk.source, k=nk.k,
                                               outline_k=nk.outline_k, point_normals=point_normals)
                              for ring in rings])
    if len(rings) > 1:
        diag["n_sections"] = len(rings) - 1
        outline = Outline.joined(rings)
    return outline, normals, point_normals


def _candidates(outline: Outline, normals: np.ndarray, frame: ObjectFrame, params: PlanParams,
                diag: dict, timer: "_Timer") -> PairScores:
    """Every pair of one ring no wider than the gripper allows (eqs. 1-2; each ring is paired on
    its own: a pair's two contacts lie on one ring), scored (eqs. 3-15), with the counts of why
    pairs were dropped; NoGraspFound when none fits or none is feasible."""
    g = params.gripper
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
    return scores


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


def _mass_centres(pts: np.ndarray, centroid, whole_centre, obstacles) -> np.ndarray:
    """(k, 3) the centres of mass a grasp of this object may have to hold (reach/hold.py
    centre_of_mass): the object's own (``centroid``, a recognised model's, when known) and, for
    a piece cut from a cluster, the whole cluster's (``whole_centre``)."""
    plane = None if obstacles is None else obstacles.plane
    own = centre_of_mass(pts, plane) if centroid is None else centroid
    return np.array([own] if whole_centre is None else [own, whole_centre])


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
                      scores: PairScores | None = None, *, reach=None) -> str:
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
    n_full = diag["n_collision_checked"]
    if n_full == 0 and (diag.get("n_rejected_far") or diag.get("n_rejected_wedge")):
        return (f"no grasp that would hold: {diag['n_candidates']} pairs fit the gripper "
                f"({diag['n_rejected_width']} too wide), {diag['n_feasible']} have opposing "
                f"normals within the contact-angle / friction limit, and every one examined "
                + " or ".join(_unsearched(params, diag)))
    cp = params.collision
    extra = tuple(o for o in cp.shallow_fallback if o not in cp.depth_offsets)
    return (f"no collision-free grasp: {diag['n_candidates']} pairs fit the gripper "
            f"({diag['n_rejected_width']} too wide), {diag['n_feasible']} have opposing normals "
            f"within the contact-angle / friction limit, and the {n_full} best of them "
            f"collide with the scene{' or are out of reach' if reach is not None else ''}"
            f"{' or their pads would meet a slope, an edge or nothing' if params.scoring.strategy == 'robust' else ''} at every "
            f"one of the {len(params.collision.tilts)} approach directions tried"
            + (f" (the {diag.get('n_collision_checked_fallback', 0)} best also up to "
               f"{-min(extra):.3f} m shallower"
               + (f", the fingertips down to {cp.flat_tip_clearance:.3f} m above the table"
                  if diag.get("flat_pass") else "") + ")"
               if diag.get("shallow_fallback") else "")
            + f" ({diag.get('closest_miss', '')})" + _far_note(params, diag))


def _unsearched(params: PlanParams, diag: dict) -> list[str]:
    """What the far and the wedge rejects (policy.Policy.hopeless, .wedged) left unsearched:
    '(N) would be held ...', '(M) is a wedge ...', those that did."""
    mu = safe_friction(params)
    out = []
    if diag.get("n_rejected_far"):
        out.append(f"({diag['n_rejected_far']}) would be held {params.scoring.arm_scale:.3f} m "
                   f"(scoring.arm_scale) or more from the object's estimated centre of mass on "
                   f"contacts needing more than mu = {mu:.2f}, which never held")
    if diag.get("n_rejected_wedge"):
        out.append(f"({diag['n_rejected_wedge']}) is a wedge: both contacts slope the same way "
                   f"along the pads by more than mu = {wedge_limit(params):.2f} "
                   f"(scoring.wedge_angle), and the squeeze would push the object out between "
                   f"the pads")
    return out


def _far_note(params: PlanParams, diag: dict) -> str:
    """'; N more were not searched: ...' when the far or the wedge reject left pairs
    unsearched."""
    note = ""
    if diag.get("n_rejected_far"):
        note += (f"; {diag['n_rejected_far']} more were not searched: held "
                 f"{params.scoring.arm_scale:.3f} m (scoring.arm_scale) or more from the centre "
                 f"of mass on contacts needing more than mu = {safe_friction(params):.2f}, which "
                 f"never held")
    if diag.get("n_rejected_wedge"):
        note += (f"; {diag['n_rejected_wedge']} more were not searched: wedges, both contacts "
                 f"sloping the same way along the pads by more than mu = "
                 f"{wedge_limit(params):.2f} (scoring.wedge_angle)")
    return note


UNIT_HINT_WIDTH = 2.0   # m: an object's smallest width beyond this is a cloud in millimetres


def _too_wide(width: float, g) -> str:
    unit = f" (an object {width:.0f} m across: {MILLIMETRES})" if width > UNIT_HINT_WIDTH else ""
    return (f"object too wide for the gripper: its smallest outline width is {width:.4f} m, but "
            f"pairs must be at most (1 - {g.width_margin:g}) x u = {g.max_width:.4f} m wide "
            f"(u = {g.max_opening:g} m){unit}")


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


def select(ctx: Context, params: PlanParams, strategy: str, k: int,
           diag: dict) -> tuple[GraspSet, CandidateTable]:
    """The k best grasps of one object under ``strategy``: its candidate pairs examined pool by
    pool (candidates.py), the rows put in order by the ranking policy (policy.py). Fills
    ``diag`` with the counts of every test; returns the grasps, best first, and the table."""
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    policy = Policy.of(params)
    table = CandidateTable()
    sc, cp = params.scoring, params.collision
    if ctx.obstacles is not None and sc.safe_contact_angle < sc.contact_angle_limit:
        # first the pairs that hold with half the friction (config.ScoreParams)
        safe = params.replace(scoring={"max_contact_angle": sc.safe_contact_angle})
        walk(ctx, Pool("safe friction", safe, 0, k, cp.max_pairs), strategy, table, policy)
    n_safe = _n_grasps(table)
    if n_safe < k:
        # then the others, after them, within what is left of the search (the pairs examined are
        # not examined again)
        left = max(1, cp.max_pairs - table.count(pool="safe friction") +
                   table.count(pool="safe friction", status="two segments"))
        walk(ctx, Pool("all", params, 0, k - n_safe, left), strategy, table, policy)
    extra = tuple(o for o in cp.shallow_fallback if o not in cp.depth_offsets)
    for depth, (name, tips) in enumerate(_fallbacks(params), start=1):
        if _n_near(table, sc.arm_scale) or ctx.obstacles is None or not extra:
            break
        # none at full depth within arm_scale of the centre of mass: shallower grasps (less of
        # the pads on the object, the tips nearer the table) beat none or only far ones; an
        # object flatter than that: the fingertips just above the table
        diag[name] = True
        shallow = params.replace(collision={
            "depth_offsets": cp.depth_offsets + extra,
            "pad_overlap": min(cp.pad_overlap, cp.fallback_pad_overlap),
            "tip_clearance": min(cp.tip_clearance, tips)})
        walk(dataclasses.replace(ctx, tried=set()),
             Pool(name, shallow, depth, k, max(1, cp.max_pairs // 4)), strategy, table, policy)
    _count(table, ctx, params, policy, diag)
    rows = policy.order(table)[:k]
    grasps = grasp_set(ctx, table, rows, policy)
    diag["n_safe_friction_grasps"] = int(np.count_nonzero(grasps.tiers[:, 1] == 0))
    return grasps, table


def _fallbacks(params: PlanParams) -> list[tuple[str, float]]:
    """The fallback pools and their fingertips' clearance: the shallow fallback, then (with
    collision.flat_pass) the flat pass."""
    cp = params.collision
    out = [("shallow_fallback", cp.fallback_tip_clearance)]
    if cp.flat_pass:
        out.append(("flat_pass", cp.flat_tip_clearance))
    return out


def _n_grasps(table: CandidateTable) -> int:
    return table.count(status="")


def _n_near(table: CandidateTable, arm_scale: float) -> int:
    """The grasps not held ``arm_scale`` or more from the centre of mass (policy.far): those
    that stay in their depth tier."""
    return int(np.count_nonzero((table.status == "") & ~far(table.lever_arm, arm_scale)))


def _count(table: CandidateTable, ctx: Context, params: PlanParams, policy: Policy,
           diag: dict) -> None:
    """Each test's counts over the table, into ``diag``."""
    searched = np.isin(table.status, ["", "collision", "hidden", "pads"]) if ctx.obstacles \
        is not None else np.zeros(len(table), dtype=bool)
    full = table.depth_pass == 0
    diag["n_collision_checked"] = int(np.count_nonzero(searched & full))
    diag["n_rejected_collision"] = table.count(status="collision")
    if not full.all():
        diag["n_collision_checked_fallback"] = int(np.count_nonzero(searched & ~full))
    ok = table.status == ""
    if ctx.patches is not None and ctx.obstacles is not None:
        diag["n_small_pad_patch"] = int(np.count_nonzero(
            ok & policy.thin(table.pad_patch, table.pad_inset)))
    if ctx.obstacles is not None and ctx.obstacles.seen is not None:
        if policy.grades_landing:
            diag["n_unseen_landing"] = int(np.count_nonzero(
                ok & policy.unseen(table.landing_unseen, table.width)))
        if ctx.obstacles.has_others:
            diag["n_rejected_hidden"] = table.count(status="hidden")
    if ctx.labels is not None:
        diag["n_rejected_two_segments"] = table.count(status="two segments")
    if params.scoring.strategy == "hold" and ctx.obstacles is not None:
        # pairs, not rows: the fallback pools examine a pair again
        diag["n_rejected_far"] = int(len(np.unique(table.candidate[table.status == "far"])))
    if ctx.obstacles is not None:
        diag["n_rejected_wedge"] = int(len(np.unique(table.candidate[table.status == "wedge"])))
    if params.scoring.strategy == "robust":
        reasons = table.pads_reason[table.status == "pads"]
        diag["n_rejected_pads"] = int(len(reasons))
        diag["pad_failures"] = {str(r): int(n) for r, n in zip(*np.unique(reasons, return_counts=True))}
    missed = np.flatnonzero(table.status == "collision")
    if len(missed):
        r = missed[0]
        i, j = ctx.scores.pairs[table.candidate[r]]
        diag["closest_miss"] = (f"the best of them, pair ({i}, {j}) with score "
                                f"{table.score[r]:.2f}, width {table.width[r]:.4f} m")
