"""Turning a PlanResult into the ``pairgrasp.plan/1`` JSON document and a printed table.

The schema is documented in docs/schema.md.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from ..method.grasps import GraspSet
from ..method.planner import PlanResult
from ..method.policy import Placement, Policy, far, tier_name
from ..method.scoring import combined_score
from .robot import lift_direction, robot_poses

SCHEMA = "pairgrasp.plan/1"
UNITS = {"length": "m", "angle": "rad", "score": "0-100 (the paper's scale)", "time": "ms"}


def _list(a) -> list:
    return np.asarray(a, dtype=float).tolist()


def _number(v) -> float | None:
    """A float for JSON, None for nan (not evaluated)."""
    return None if not np.isfinite(v) else float(v)


def _up(result, frame: str):
    """Against gravity in the plan's frame (robot.lift_direction): world +z, else the support
    plane's normal when the plan had one."""
    plane = getattr(result.obstacles, "plane", None) if result is not None else None
    return lift_direction(frame, plane)


def grasp_records(grasps: GraspSet, params=None, up=None) -> list[dict]:
    """One dict per grasp, best first, with the JSON schema's keys; with ``params`` (PlanParams)
    also the robot-side poses (output/robot.py: quaternion, pre-grasp, retreat (lifted along
    ``up`` when given), flange)."""
    out = []
    robot = robot_poses(grasps.poses, params, up) if params is not None else {}
    policy = Policy.of(params) if params is not None else None
    for k in range(len(grasps)):
        out.append({
            "rank": k + 1,
            "indices": [int(v) for v in grasps.indices[k]],
            "contacts": _list(grasps.contacts[k]),
            "normals": _list(grasps.normals[k]),
            "center": _list(grasps.centers[k]),
            "closing_axis": _list(grasps.closing_axes[k]),
            "approach_axis": _list(grasps.approach_axes[k]),
            "width": float(grasps.widths[k]),
            "theta": _list(grasps.thetas[k]),
            "centroid_distance": float(grasps.centroid_distances[k]),
            "score_angle": float(grasps.score_angle[k]),
            "score_centroid": float(grasps.score_centroid[k]),
            "score": float(grasps.scores[k]),
            "pose": _list(grasps.poses[k]),
            "approach_tilt": float(grasps.approach_tilts[k]),
            "mu_required": float(grasps.mu_required[k]),
            "depth_offset": float(grasps.depth_offsets[k]),
            "robustness": _number(grasps.robustness[k]),
            "pad_width": _number(grasps.pad_widths[k]),
            "moment_arm": _number(grasps.moment_arms[k]),
            "lever_arm": _number(grasps.lever_arms[k]),
            "pad_patch": _number(grasps.pad_patches[k]),
            "pad_inset": _number(grasps.pad_insets[k]),
            "landing_unseen": _number(grasps.landing_unseen[k]),
            "height_arm": _number(grasps.height_arms[k]),
            "tier": [int(t) for t in grasps.tiers[k]],
            **({"rank_reason": rank_reason(policy, grasps, k)} if policy is not None else {}),
            **{key: _list(v[k]) for key, v in robot.items()},
        })
    return out


def rank_reason(policy: Policy, grasps: GraspSet, k: int) -> str:
    """Why grasp k of an object's list came where it did (method/policy.py), one line."""
    return policy.reason(grasps.tiers[k], grasps.mu_required[k], grasps.landing_unseen[k],
                         grasps.pad_insets[k], grasps.pad_patches[k], grasps.scores[k],
                         Placement(grasps.lever_arms[k], tilt=grasps.approach_tilts[k],
                                   height=grasps.height_arms[k]))


def scene_reason(ranking, k: int) -> str:
    """Why grasp k of a scene's list came where it did: its scene tier and scene score."""
    last, slippery, thin = (int(t) for t in ranking.scene_tiers[k])
    arm = float(ranking.grasps.lever_arms[k])
    distant = bool(far(arm, ranking.arm_scale))
    what = [w for w, on in (("contacts on the fingertips", last and not distant),
                            (f"lever arm {1000 * arm:.0f} mm >= {1000 * ranking.arm_scale:.0f}",
                             distant),
                            ("needs more than the safe friction", slippery),
                            ("small pad patch", thin)) if on]
    return (f"scene tier {last}.{slippery}.{thin}" + (f" ({', '.join(what)})" if what else "")
            + f", scene score {ranking.scene_scores[k]:.2f} (clearance "
            f"{1000 * ranking.clearances[k]:.0f} mm)")


def plan_document(result: PlanResult, *, include_boundary: bool = False, frame: str = "cloud",
                  source: str | None = None) -> dict:
    """The ``pairgrasp.plan/1`` document for one planned object."""
    p = result.params
    doc = {
        "schema": SCHEMA,
        "source": source,
        "units": UNITS,
        "frame": frame,
        "viewpoint": list(p.viewpoint),
        "gripper": {**dataclasses.asdict(p.gripper), "max_width": p.gripper.max_width},
        "collision": {**dataclasses.asdict(p.collision), "checked": p.collision.enabled},
        "friction": p.scoring.friction,
        "max_contact_angle": p.scoring.contact_angle_limit,
        "strategy": p.scoring.strategy,
        "weights": {"angle": p.scoring.weight_angle, "centroid": p.scoring.weight_centroid},
        "object": {"centroid": _list(result.frame.centroid), "axes": _list(result.frame.axes),
                   "n_points": int(result.diagnostics.get("n_points", 0))},
        "candidates": {"count": int(len(result.candidates)),
                       "max_centroid_distance": float(result.candidates.d_max)},
        "grasps": grasp_records(result.grasps, p, _up(result, frame)),
        "diagnostics": result.diagnostics,
        "timing_ms": result.timing_ms,
    }
    if include_boundary:
        doc["boundary"] = {"points": _list(result.boundary.points),
                           "normals": _list(result.boundary_normals),
                           "cloud_index": [int(i) for i in result.boundary.index],
                           "parts": list(result.boundary.parts)}
    return doc


def _cluster(o) -> dict:
    return {"size": int(o.size), "bbox_min": _list(o.bbox_min), "bbox_max": _list(o.bbox_max),
            "centroid": _list(o.centroid)}


def scene_document(sp, *, include_boundary: bool = False, source: str | None = None,
                   all_objects: bool = False) -> dict:
    """The ``pairgrasp.plan/1`` document for a scene.

    ``grasps``: the grasps to execute, best first, each with ``object`` (its index in
    ``objects``); with target "best" every object's, ranked across the scene (``scene_score``,
    ``clearance``: clutter.py), else the target's. The target's own plan fills the other top-level
    keys (as for a single object). ``scene``: mode, stages with points kept and milliseconds,
    plane, clusters, the target's index and how it was chosen. ``objects`` (with target "best",
    or with all_objects): one entry per object, its cluster, why it has no grasp, ``covered`` and
    ``height``; with all_objects also its own plan (object, candidates, grasps, diagnostics).
    """
    target = sp.objects[sp.target]
    ref = target.result             # the plan that fills the top-level keys
    if ref is not None:
        doc = plan_document(ref, include_boundary=include_boundary, frame=sp.frame, source=source)
    else:  # all_objects, and the target itself has no grasp: its error is in objects[target]
        ref = next(o.result for o in sp.objects if o.result is not None)
        doc = plan_document(ref, frame=sp.frame, source=source)
        doc.update(grasps=[], object={"n_points": int(target.size)}, error=target.error,
                   candidates={"count": 0, "max_centroid_distance": 0.0})
        doc.pop("boundary", None)
    if sp.params is not None:
        # the values as configured under their own keys; what each object was planned with
        # (a scene's shorter search, its per-object count) under *_per_object
        used = ref.params
        doc["collision"].update(max_pairs=sp.params.collision.max_pairs,
                                max_pairs_per_object=used.collision.max_pairs)
        doc["top_k"] = sp.params.top_k
        doc["top_k_per_object"] = used.top_k
    ranked = sp.how == "best" and sp.ranking is not None
    records = grasp_records(sp.grasps, ref.params, sp.retreat_up) \
        if (ranked or target.result is not None) else []
    for k, rec in enumerate(records):
        rec["object"] = int(sp.grasp_objects[k])
        if ranked:
            rec["scene_score"] = float(sp.ranking.scene_scores[k])
            rec["clearance"] = float(sp.ranking.clearances[k])
            rec["scene_tier"] = [int(t) for t in sp.ranking.scene_tiers[k]]
            rec["rank_reason"] = scene_reason(sp.ranking, k) + "; object: " + rec["rank_reason"]
    doc["grasps"] = records
    doc["object"]["cluster"] = _cluster(target)
    if target.recognition is not None:
        doc["object"]["recognition"] = target.recognition
    doc["scene"] = {
        "mode": sp.mode, "frame": sp.frame, "camera_position": _list(sp.camera_position),
        "n_clusters": sp.n_clusters, "n_objects": len(sp.objects), "target_index": sp.target,
        "target": sp.how,
        "plane": None if sp.plane is None else {
            "coefficients": _list(sp.plane.plane) if np.isfinite(sp.plane.plane).all() else None,
            "support": sp.plane.support, "reason": sp.plane.reason,
            "n_inliers": sp.plane.n_inliers},
        "timing_ms": sp.timing_ms,
    }
    doc["diagnostics"]["stages"] = sp.stages
    doc["warnings"] = list(sp.warnings)
    if ranked or all_objects:
        objs = []
        for k, o in enumerate(sp.objects):
            entry = {"index": k, "target": k == sp.target, "cluster": _cluster(o),
                     "euclidean_cluster": int(o.cluster), "planned": o.planned, "error": o.error,
                     "recognition": o.recognition}
            if sp.ranking is not None:
                entry["covered"] = float(sp.ranking.covered[k])
                h = float(sp.ranking.heights[k])
                entry["height"] = h if np.isfinite(h) else None
            if all_objects and o.result is not None:
                sub = plan_document(o.result, include_boundary=include_boundary, frame=sp.frame)
                for key in ("object", "candidates", "grasps", "diagnostics", "timing_ms", "boundary"):
                    if key in sub:
                        entry[key] = sub[key]
                for rec in entry["grasps"]:
                    rec["object"] = k
            objs.append(entry)
        doc["objects"] = objs
    return doc


def json_text(doc: dict) -> str:
    """``doc`` as the JSON text pairgrasp writes."""
    return json.dumps(doc, indent=2, default=_default) + "\n"


def json_line(doc: dict) -> str:
    """``doc`` as one line of JSON Lines (no newline)."""
    return json.dumps(doc, default=_default)


def write_json(path: str | Path, doc: dict) -> None:
    """Write ``doc`` as JSON, atomically (write_text_atomic)."""
    write_text_atomic(path, json_text(doc))


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, renamed over it only when complete (a
    failed write never leaves half a file or destroys the earlier one; a symlink at ``path`` is
    replaced, never written through)."""
    from .._common import write_atomic

    path = Path(path)
    if not (path.parent if str(path.parent) else Path(".")).is_dir():
        from ..errors import InvalidParameter

        raise InvalidParameter(f"cannot write {path}: no folder {path.parent}")
    write_atomic(path, text.encode())


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def grasp_table(grasps: GraspSet, *, title: str | None = None, objects=None,
                scene_scores=None) -> str:
    """A ranked text table: pair, theta (rad), A, d (m), B, score, width (m), the friction the
    grasp needs, the approach's tilt (rad) from the principal plane's normal, the grasp centre
    (x, y, z, m), the approach axis (unit) in the plan's frame and its tier under the ranking
    policy (depth.friction.landing.pads, method/policy.py; --explain says why); with ``objects``
    (and ``scene_scores``) also each grasp's object (and scene score) in front."""
    head = f"{'rank':>4}  {'pair':>11}  {'theta_i':>7} {'theta_j':>7}  {'A':>6}  {'d [m]':>7}  " \
           f"{'B':>6}  {'score':>6}  {'width [m]':>9}  {'mu req':>6}  {'tilt':>6}  " \
           f"{'centre x y z [m]':>26}  {'approach x y z':>20}  {'tier':>7}"
    if objects is not None:
        head = f"{'obj':>3}  " + (f"{'scene':>6}  " if scene_scores is not None else "") + head
    lines = [title] if title else []
    lines += [head, "-" * len(head)]
    for k in range(len(grasps)):
        i, j = grasps.indices[k]
        front = "" if objects is None else f"{int(objects[k]):>3}  " + (
            f"{scene_scores[k]:6.2f}  " if scene_scores is not None else "")
        lines.append(
            front + f"{k + 1:>4}  {f'({i}, {j})':>11}  {grasps.thetas[k, 0]:7.4f} {grasps.thetas[k, 1]:7.4f}  "
            f"{grasps.score_angle[k]:6.2f}  {grasps.centroid_distances[k]:7.4f}  "
            f"{grasps.score_centroid[k]:6.2f}  {grasps.scores[k]:6.2f}  {grasps.widths[k]:9.4f}  "
            f"{grasps.mu_required[k]:6.3f}  {grasps.approach_tilts[k]:6.2f}  "
            + " ".join(f"{v:8.4f}" for v in grasps.centers[k]) + "  "
            + " ".join(f"{v:6.3f}" for v in grasps.approach_axes[k])
            + f"  {tier_name(grasps.tiers[k]):>7}"
        )
    return "\n".join(lines)


def compare_table(result: PlanResult, k: int = 5) -> str:
    """The paper's Table 2 for this cloud: the top k pairs of each strategy with A, B and C."""
    sc = result.params.scoring
    blocks = []
    for strategy in ("angle", "centroid", "combined"):
        g = result.ranked(strategy, k)
        c = combined_score(g.score_angle, g.score_centroid, weight_angle=sc.weight_angle,
                           weight_centroid=sc.weight_centroid)
        head = f"{'rank':>4}  {'pair':>11}  {'A':>6}  {'B':>6}  {'C':>6}  {'width [m]':>9}"
        lines = [f"strategy: {strategy}", head, "-" * len(head)]
        for r in range(len(g)):
            i, j = g.indices[r]
            lines.append(f"{r + 1:>4}  {f'({i}, {j})':>11}  {g.score_angle[r]:6.2f}  "
                         f"{g.score_centroid[r]:6.2f}  {c[r]:6.2f}  {g.widths[r]:9.4f}")
        lines.append(f"{'mean':>17}  {g.score_angle.mean():6.2f}  {g.score_centroid.mean():6.2f}  "
                     f"{c.mean():6.2f}")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


def explain(result: PlanResult, *, top: int = 5, title: str = "") -> str:
    """For one object: why its first ``top`` grasps came first and which test decided against the
    best ``top`` candidates that were rejected or demoted (the candidate table, policy.py)."""
    table, policy = result.table, Policy.of(result.params)
    if table is None:
        return ""
    order = policy.order(table)
    lines = [title or "why these grasps:"]
    for n, r in enumerate(order[:top]):
        i, j = result.candidates.pairs[table.candidate[r]]
        lines.append(f"  {n + 1:>3}. pair ({i}, {j}) [{table.pool[r]}]: "
                     f"{policy.row_reason(table, r)}")
    shown = set(order[:top].tolist())
    others = [r for r in range(len(table)) if r not in shown]
    others.sort(key=lambda r: -table.score[r])
    if others:
        lines.append(f"  the best of the {len(others)} other candidates examined "
                     f"({len(table)} in all):")
    for r in others[:top]:
        i, j = result.candidates.pairs[table.candidate[r]]
        lines.append(f"       pair ({i}, {j}) score {table.score[r]:.2f} [{table.pool[r]}]: "
                     f"{policy.row_reason(table, r)}")
    return "\n".join(lines)
