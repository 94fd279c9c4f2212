"""Clutter removal (the protocol of VGN, Breyer et al. 2020): K objects on the table, a fresh depth
view before each grasp, the best grasp executed, a lifted object removed; a round ends when the
table is clear, when the planner finds no grasp, or after two failures in a row.

Scenarios: "pile" (objects dropped onto each other over a small central area) and "packed"
(objects stood upright side by side, 1-3 cm apart). Objects: pybullet_data's random_urdfs and its
mug, duck and teddy. Beside pairgrasp, in the same rounds (same objects, poses and cameras), a
naive baseline: a top-down grasp across the highest cluster's narrowest width at its centroid.

Outcomes of an attempt: "success" (exactly one object lifted and held through the shake), "no
grasp", "unreachable by IK" (arm mode), "collision on approach" (the open hand hit the table or
pushed the object it went for more than 2 cm), "neighbour hit" (the hand pushed another object
more than 2 cm on its way), "missed" (the fingers closed on nothing), "two objects grasped"
(more than one object came up), "dropped on lift", "dropped on shake". Told by pybullet's body
positions and contact points, the planned object by the camera's segmentation image.
"""
from __future__ import annotations

import statistics
import time
from collections import Counter
import dataclasses
from dataclasses import dataclass

import numpy as np

from .._common import frame_from_axes
from ..config import PlanParams
from ..errors import InvalidParameter, PairgraspError
from ..perception.camera import KINECT_V1
from ..perception.scene_input import scene_from_depth
from .cell import CAMERA_POSES, CLUTTER, NOMINAL, SECOND_VIEW_SEED, Cell, conditions
from .world import (FRICTION, TABLE_HALF, add_table, connect, footprint_width, opposite_camera,
                    pybullet, random_camera, render, settle, urdf_path)

SCENARIOS = ("pile", "packed")
METHODS = ("pairgrasp", "baseline")
OUTCOMES = ("success", "no grasp", "unreachable by IK", "collision on approach", "neighbour hit",
            "missed", "two objects grasped", "dropped on lift", "dropped on shake")
LIFT = 0.20              # m
PUSH_LIMIT = 0.02        # m
MAX_FAILURES = 2         # in a row: the round ends
PILE_RADIUS = 0.06       # m: the pile's objects are dropped within this of the table centre
PACKED_GAP = (0.01, 0.03)


def object_pool() -> list[str]:
    """The objects rounds draw from: pybullet_data's 1000 random_urdfs, its mug, duck and teddy."""
    return [f"random:{k}" for k in range(1000)] + ["mug", "duck", "teddy"]


def _load(cid: int, name: str, pos, orn) -> int:
    p, _ = pybullet()
    body = p.loadURDF(urdf_path(name), pos, orn, physicsClientId=cid)
    p.changeDynamics(body, -1, lateralFriction=FRICTION, physicsClientId=cid)
    return body


def _on_table(cid: int, body: int) -> bool:
    p, _ = pybullet()
    x, y, z = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0]
    return abs(x) < TABLE_HALF[0] - 0.02 and abs(y) < TABLE_HALF[1] - 0.02 and z > -0.01


def build_round(names: list[str], scenario: str, rng):
    """A physics client with the table and ``names`` placed per ``scenario``, settled. Returns
    (client, table, {body: name}, at_rest): the objects resting on the table, and settle's
    verdict (sim/world.py: still for STILL_TIME before the camera looks)."""
    p, _ = pybullet()
    cid = connect()
    table = add_table(cid)
    bodies = {}
    if scenario == "pile":
        for k, name in enumerate(names):
            pos = [*rng.uniform(-PILE_RADIUS, PILE_RADIUS, 2), 0.12 + 0.06 * k]
            orn = p.getQuaternionFromEuler(rng.uniform(0, 2 * np.pi, 3).tolist())
            bodies[_load(cid, name, pos, orn)] = name
            for _ in range(120):                # let it fall a little before the next
                p.stepSimulation(physicsClientId=cid)
    elif scenario == "packed":
        placed = []                              # (x, y, radius)
        for name in names:
            orn = p.getQuaternionFromEuler([0.0, 0.0, float(rng.uniform(0, 2 * np.pi))])
            body = _load(cid, name, [0, 0, 0.5], orn)
            lo, hi = (np.asarray(v) for v in p.getAABB(body, physicsClientId=cid))
            radius = 0.5 * float(np.hypot(hi[0] - lo[0], hi[1] - lo[1]))
            centre_off = 0.5 * (lo[:2] + hi[:2]) - np.array([0.0, 0.0])
            xy = None
            for _ in range(300):
                if not placed:
                    cand = np.zeros(2)
                else:
                    x0, y0, r0 = placed[rng.integers(len(placed))]
                    a = rng.uniform(0, 2 * np.pi)
                    cand = np.array([x0, y0]) + (r0 + radius + rng.uniform(*PACKED_GAP)) * \
                        np.array([np.cos(a), np.sin(a)])
                if all(np.hypot(*(cand - [x, y])) >= r + radius + PACKED_GAP[0]
                       for x, y, r in placed) and np.abs(cand).max() < 0.2:
                    xy = cand
                    break
            if xy is None:
                p.removeBody(body, physicsClientId=cid)
                continue
            base = np.asarray(p.getBasePositionAndOrientation(body, physicsClientId=cid)[0])
            pos = [xy[0] + base[0] - centre_off[0], xy[1] + base[1] - centre_off[1],
                   base[2] - lo[2] + 0.002]
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=cid)
            placed.append((xy[0], xy[1], radius))
            bodies[body] = name
    else:
        raise PairgraspError(f"scenario must be one of {', '.join(SCENARIOS)}, got {scenario!r}")
    at_rest = settle(cid, list(bodies))
    for b in [b for b in bodies if not _on_table(cid, b)]:
        p.removeBody(b, physicsClientId=cid)
        del bodies[b]
    return cid, table, bodies, at_rest


# ---------------------------------------------------------------------------- the two planners
def pairgrasp_grasp(views, params: PlanParams, reach=None):
    """(T, why, grasp): pairgrasp's grasps[0] for the frame (the default scene-wide ranking) and
    its measures as a trial records them (trial.grasp_record, with its ``scene_tier``), or None,
    why and None; ``views``: each camera's (depth, T_world_camera), the first camera's first
    (trial.views_scene)."""
    from ..method.scene import plan_scene
    from .trial import grasp_record, views_scene

    try:
        sp = plan_scene(views_scene(views), params, reach=reach)
    except PairgraspError as exc:
        return None, str(exc), None
    g = sp.grasps
    if len(g) == 0:
        return None, "no grasp", None
    record = grasp_record(g, 0)
    if sp.ranking is not None and sp.ranking.scene_tiers is not None:
        record["scene_tier"] = [int(t) for t in sp.ranking.scene_tiers[0]]
    return g.poses[0], "", record


def baseline_grasp(views, params: PlanParams, reach=None):
    """The naive baseline: pairgrasp's segmentation (plane, voxel grid, denoising, Euclidean
    clusters, no splitting), then the highest cluster whose narrowest horizontal width (its 2nd
    to 98th percentile along the footprint's minor principal axis) fits the gripper, grasped top
    down across that width at its centroid, 2 cm below its top (at least 3 mm above the table
    with the fingertips). No collision check. The first camera's view only (``views`` as
    pairgrasp_grasp's; its grasp record is None)."""
    from ..method.scene import segment

    depth, T_cam = views[0]
    scene = scene_from_depth(depth, KINECT_V1, T_cam)
    try:
        seg = segment(scene, params.replace(scene={"split_touching": False}))
    except PairgraspError as exc:
        return None, str(exc), None
    g = params.gripper
    best = None
    for idx in seg.clusters:
        pts = seg.cloud[idx]
        xy = pts[:, :2] - pts[:, :2].mean(axis=0)
        _, _, vt = np.linalg.svd(xy, full_matrices=False)
        minor = vt[1]
        proj = xy @ minor
        width = float(np.percentile(proj, 98) - np.percentile(proj, 2))
        if width > g.max_width:
            continue
        top = float(pts[:, 2].max())
        if best is None or top > best[0]:
            z = max(top - 0.02, g.tip_depth + 0.003)
            centre = np.array([*pts[:, :2].mean(axis=0), z])
            best = (top, centre, np.array([minor[0], minor[1], 0.0]))
    if best is None:
        return None, "no cluster fits the gripper", None
    T = frame_from_axes(best[1], best[2], np.array([0.0, 0.0, -1.0]))[0]
    if reach is not None and not reach(T):
        return None, "the top-down grasp is out of the arm's reach", None
    return T, "", None


# ---------------------------------------------------------------------------- one attempt
def _positions(cid, bodies) -> dict:
    p, _ = pybullet()
    return {b: np.array(p.getBasePositionAndOrientation(b, physicsClientId=cid)[0]) for b in bodies}


def target_body(seg: np.ndarray, T: np.ndarray, T_cam: np.ndarray, bodies) -> int | None:
    """The object the grasp at T goes for: the segmentation image's most frequent body in a
    window around the grasp centre's pixel."""
    c = np.linalg.inv(T_cam) @ np.append(T[:3, 3], 1.0)
    if c[2] <= 0:
        return None
    K = KINECT_V1
    u, v = int(round(K.fx * c[0] / c[2] + K.cx)), int(round(K.fy * c[1] / c[2] + K.cy))
    win = seg[max(0, v - 6):v + 7, max(0, u - 6):u + 7].ravel()
    win = win[win >= 0] & ((1 << 24) - 1)          # the body id (links in the high bits)
    ids = [int(i) for i in win if int(i) in bodies]
    return Counter(ids).most_common(1)[0][0] if ids else None


def execute_in_clutter(cid, table, bodies, target, params: PlanParams, T: np.ndarray, *,
                       mode: str = "hand", cell: Cell = CLUTTER) -> tuple[str, str, list]:
    """Approach, close, lift and shake the grasp T among ``bodies``, the floating hand as
    ``cell`` has it (sim/cell.py: the clutter protocol's, or it eased). Returns (outcome,
    detail, the bodies lifted and held)."""
    from .arm import Arm, Unreachable
    from .hand import Hand

    p, _ = pybullet()
    d = params.collision.approach_distance
    try:
        hand = Arm(cid, params.gripper, T, table=table, approach_distance=d, lift=LIFT) \
            if mode == "arm" else Hand(cid, params.gripper, T, approach_distance=d, lift=LIFT,
                                        cell=cell)
    except Unreachable as exc:
        return "unreachable by IK", str(exc), []
    try:
        return _attempt(p, cid, table, bodies, target, params, hand, d)
    finally:
        if mode == "hand":
            p.removeConstraint(hand.cons, physicsClientId=cid)
        p.removeBody(hand.body, physicsClientId=cid)


def _attempt(p, cid, table, bodies, target, params, hand, d):
    if p.getClosestPoints(hand.body, table, 0.0, physicsClientId=cid) or any(
            p.getClosestPoints(hand.body, b, 0.0, physicsClientId=cid) for b in bodies):
        return "collision on approach", "the open hand overlaps the scene at the pre-grasp pose", []
    start = _positions(cid, bodies)
    hit = {"table": False}

    def check():
        if hand.touches(table):
            hit["table"] = True
            return True
        return False

    hand.approach(d / 0.1, on_step=check)
    if hit["table"]:
        return "collision on approach", "the hand hit the table", []
    now = _positions(cid, bodies)
    moved = {b: float(np.linalg.norm(now[b] - start[b])) for b in bodies}
    others = [b for b in bodies if b != target and moved[b] > PUSH_LIMIT]
    if others:
        return "neighbour hit", f"the hand pushed {bodies[others[0]]} {moved[others[0]]:.3f} m", []
    if target is not None and moved.get(target, 0.0) > PUSH_LIMIT:
        return "collision on approach", f"the hand pushed the object {moved[target]:.3f} m", []
    hand.close()
    hand.wait(1.5, until=lambda: hand.finger_speed() < 1e-3 and
              hand.opening() < params.gripper.max_opening - 0.004)
    hand.wait(0.3)
    if not any(any(hand.touching(b)) for b in bodies):
        return "missed", f"fingers closed to {hand.opening():.4f} m touching nothing", []
    z0 = {b: v[2] for b, v in _positions(cid, bodies).items()}

    def up():
        pos = _positions(cid, bodies)
        return [b for b in bodies if pos[b][2] - z0[b] > 0.5 * LIFT]

    hand.lift(1.5)
    hand.wait(0.5)
    rose = up()
    if not rose:
        return "dropped on lift", "no object came up", []
    if len(rose) > 1:
        return "two objects grasped", ", ".join(bodies[b] for b in rose), rose
    hand.shake(3, 0.25)
    hand.wait(0.5)
    held = up()
    if not held:
        return "dropped on shake", bodies[rose[0]], rose
    if len(held) > 1:
        return "two objects grasped", ", ".join(bodies[b] for b in held), held
    return "success", bodies[held[0]], held


# ---------------------------------------------------------------------------- one round
def run_round(names: list[str], scenario: str, seed: int, *, method: str = "pairgrasp",
              mode: str = "hand", params: PlanParams | None = None, cameras: int = 1,
              cell: Cell = CLUTTER) -> dict:
    """One round of clutter removal; the same ``seed`` and ``names`` give the same placement and
    cameras for either method (``cameras`` 2: a second one opposite the first, whose view
    pairgrasp gets too; the baseline keeps to the first; ``cell``: the hand's, execute_in_clutter).
    Returns the round's record (JSON-ready)."""
    from .trial import for_the_panda

    p, _ = pybullet()
    rng = np.random.default_rng(seed)
    params = params or PlanParams()
    if mode == "arm":
        params = for_the_panda(params)
    cid, table, bodies, at_rest = build_round(names, scenario, rng)
    T_cam = random_camera(rng, [0.0, 0.0, 0.04], cell.camera_distance, cell.camera_elevation)
    # the second camera is pairgrasp's only: the baseline plans from the first (no second render)
    cams = [T_cam] + ([opposite_camera(T_cam, [0.0, 0.0, 0.04])]
                      if cameras == 2 and method == "pairgrasp" else [])
    plan = pairgrasp_grasp if method == "pairgrasp" else baseline_grasp
    reach = None
    if mode == "arm":
        from .arm import Reach

        reach = Reach(params.collision.approach_distance, LIFT)
    # which objects fit the opening across their middle in the pose they came to rest in
    fits = {b: footprint_width(cid, b) <= params.gripper.max_opening for b in bodies}
    record = {"scenario": scenario, "method": method, "mode": mode, "seed": seed,
              "objects": [bodies[b] for b in bodies], "placed": len(bodies), "attempts": [],
              "camera": T_cam.tolist(), "cameras": [T.tolist() for T in cams],
              "placed_fit": sum(fits.values()), "removed_fit": 0}
    failures = 0
    try:
        step = 0
        while bodies and failures < MAX_FAILURES:
            shots = [render(cid, Tc, seed=seed * 100 + step + k * SECOND_VIEW_SEED,
                            segmentation=True) for k, Tc in enumerate(cams)]
            step += 1
            t0 = time.perf_counter()
            T, why, grasp = plan([(d, Tc) for (d, _, _), Tc in zip(shots, cams)], params, reach)
            ms = 1000.0 * (time.perf_counter() - t0)
            if T is None:
                record["attempts"].append({"outcome": "no grasp", "detail": why, "planning_ms": ms,
                                       "at_rest": at_rest})
                break
            # the object it goes for: as the first camera sees it, else the second
            target = next((b for b in (target_body(seg, T, Tc, bodies)
                                       for (_, _, seg), Tc in zip(shots, cams)) if b is not None), None)
            outcome, detail, lifted = execute_in_clutter(cid, table, bodies, target, params, T,
                                                         mode=mode, cell=cell)
            record["attempts"].append({"outcome": outcome, "detail": detail, "planning_ms": ms,
                                       "at_rest": at_rest, "object": bodies.get(target),
                                       "pose": T.tolist(),
                                       **({"grasp": grasp} if grasp else {})})
            if outcome == "success":
                record["removed_fit"] += sum(fits.get(b, False) for b in lifted)
            for b in lifted + [b for b in bodies if not _on_table(cid, b)]:
                if b in bodies:
                    p.removeBody(b, physicsClientId=cid)
                    del bodies[b]
            at_rest = settle(cid, list(bodies), max_steps=2400)
            failures = 0 if outcome == "success" else failures + 1
    finally:
        if reach is not None:
            reach.close()
        p.disconnect(cid)
    record["removed"] = sum(a["outcome"] == "success" for a in record["attempts"])
    record["left"] = len(bodies)
    return record


def _round_job(job):
    names, scenario, seed, method, mode, params, cameras, cell = job
    return run_round(names, scenario, seed, method=method, mode=mode, params=params,
                     cameras=cameras, cell=cell)


@dataclass(frozen=True)
class Rounds:
    """What clutter removal runs: ``rounds`` rounds of ``per_round`` objects drawn from ``pool``
    (default object_pool()) in ``scenario`` ("pile" or "packed"), for each of ``methods`` (the
    same objects, placements and cameras), in ``mode`` (hand or arm); ``cameras`` 2: a second
    camera opposite the first, for pairgrasp; ``cell``: the floating hand's (sim/cell.py CLUTTER,
    or ``variant(CLUTTER, EASED)``: its moves starting and stopping at rest; hand mode) and where
    the camera is drawn (``clutter_cell``: CLUTTER with a camera pose's range)."""

    scenario: str
    rounds: int
    per_round: int = 5
    seed: int = 0
    mode: str = "hand"
    methods: tuple = METHODS
    cameras: int = 1
    pool: tuple | None = None
    cell: Cell = CLUTTER


def clutter_cell(condition: str) -> Cell:
    """The rounds' cell for ``--conditions`` (one name, as sim/cell.py ``conditions`` reads it):
    the rounds keep their own protocol (CLUTTER), and take from the cell named only what it
    changes of the nominal cell's easing and camera (eased; camera-high, camera-low,
    camera-far). Raises InvalidParameter naming the choices."""
    carried = ("eased", "camera_distance", "camera_elevation")
    try:
        (cell,) = conditions(condition)
    except ValueError:
        cell = None
    if cell is None or dataclasses.replace(
            cell, name=NOMINAL.name, **{f: getattr(NOMINAL, f) for f in carried}) != NOMINAL:
        raise InvalidParameter("clutter rounds take --conditions nominal, eased (the hand's "
                               "moves starting and stopping at rest) or one camera pose ("
                               + ", ".join(c.name for c in CAMERA_POSES) + f"), got {condition!r}")
    if all(getattr(cell, f) == getattr(NOMINAL, f) for f in carried):
        return CLUTTER
    return dataclasses.replace(CLUTTER, name=f"{CLUTTER.name}+{cell.name}",
                               **{f: getattr(cell, f) for f in carried})


def run_clutter(spec: Rounds, *, params=None, spread=None) -> dict:
    """Run the rounds of ``spec`` with the planner's ``params``, spread as ``spread``
    (app.parallel.Spread) says. Returns the report: per method the grasp success rate
    (successes / attempts, 95% Wilson interval), the declutter rate (removed / placed, and of
    the objects that fit the opening in their rest pose), failure reasons, planning times."""
    from ..app.parallel import Spread, map_jobs

    spread = spread or Spread()
    pool = list(spec.pool) if spec.pool else object_pool()
    if len(pool) < spec.per_round:
        raise PairgraspError(f"{spec.per_round} objects per round need at least as many objects "
                             f"to draw from, got {len(pool)}")
    jobs = []
    for r in range(spec.rounds):
        rng = np.random.default_rng([spec.seed, r])
        names = [pool[k] for k in rng.choice(len(pool), size=spec.per_round, replace=False)]
        for m in spec.methods:
            jobs.append((names, spec.scenario, spec.seed * 100003 + r, m, spec.mode, params,
                         spec.cameras, spec.cell))
    t0 = time.perf_counter()
    results = list(map_jobs(_round_job, jobs, workers=spread.workers, ray=spread.ray,
                            progress=spread.progress, unit="rounds"))
    return {"schema": "pairgrasp.clutter/1", "scenario": spec.scenario, "mode": spec.mode,
            "seed": spec.seed, "pool": len(pool), "rounds": spec.rounds,
            "per_round": spec.per_round, "methods": list(spec.methods), "cameras": spec.cameras,
            "eased": spec.cell.eased, "condition": spec.cell.name,
            "summary": [_method_row(m, [x for x in results if x["method"] == m])
                        for m in spec.methods],
            "rounds_detail": results, "wall_time_s": time.perf_counter() - t0,
            "outcomes": list(OUTCOMES)}


def _method_row(method: str, rows: list[dict]) -> dict:
    """One method's summary row over its rounds' records."""
    from .benchmark import moving, wilson

    attempts = [a for x in rows for a in x["attempts"]]
    tried = [a for a in attempts if a["outcome"] != "no grasp"]
    ok = sum(a["outcome"] == "success" for a in tried)
    placed = sum(x["placed"] for x in rows)
    removed = sum(x["removed"] for x in rows)
    placed_fit = sum(x.get("placed_fit", x["placed"]) for x in rows)
    removed_fit = sum(x.get("removed_fit", x["removed"]) for x in rows)
    lo, hi = wilson(ok, len(tried))
    times = [a["planning_ms"] for a in attempts]
    return {
        "method": method, "rounds": len(rows), "placed": placed, "removed": removed,
        "declutter_rate": removed / placed if placed else 0.0,
        # of the objects that fit the opening in the pose they came to rest in
        "placed_fit": placed_fit, "removed_fit": removed_fit,
        "declutter_fit_rate": removed_fit / placed_fit if placed_fit else 0.0,
        "attempts": len(tried), "successes": ok,
        "success_rate": ok / len(tried) if tried else 0.0, "wilson95": [lo, hi],
        "failures": dict(Counter(a["outcome"] for a in attempts if a["outcome"] != "success")),
        "rounds_ended_by_no_grasp": sum(1 for x in rows if x["attempts"]
                                        and x["attempts"][-1]["outcome"] == "no grasp"
                                        and x["left"] > 0),
        "planning_ms_median": statistics.median(times) if times else 0.0,
        # attempts whose scene was still moving when the camera looked (settle's verdict)
        "moving": moving(attempts),
    }


def clutter_table(report: dict) -> str:
    from .benchmark import failure_list

    lines = [f"{report['scenario']}, {report['mode']} mode, {report['rounds']} rounds of "
             f"{report['per_round']} objects, seed {report['seed']}"
             + (", two cameras for pairgrasp" if report.get("cameras", 1) == 2 else ""),
             f"{'method':<10} {'grasp success':>14} {'95% Wilson':>15} {'declutter':>10} "
             f"{'plan ms':>8}  failures"]
    for row in report["summary"]:
        lo, hi = row["wilson95"]
        fails = failure_list(row["failures"])
        lines.append(f"{row['method']:<10} {100 * row['success_rate']:>6.1f}% ({row['successes']}/"
                     f"{row['attempts']}) {f'[{100 * lo:.1f}, {100 * hi:.1f}]':>15} "
                     f"{100 * row['declutter_rate']:>6.1f}% ({row['removed']}/{row['placed']}) "
                     f"{row['planning_ms_median']:>6.0f}  {fails}")
    for row in report["summary"]:
        if row.get("placed_fit", row["placed"]) < row["placed"]:
            lines.append(f"{row['method']}: declutter {100 * row['declutter_fit_rate']:.1f}% "
                         f"({row['removed_fit']}/{row['placed_fit']}) of the objects that fit "
                         f"the opening in their rest pose ({row['placed'] - row['placed_fit']} "
                         "did not)")
        if row.get("moving"):
            lines.append(f"{row['method']}: in {row['moving']} of its attempts the scene was "
                         "still moving when the camera looked (at_rest false)")
    return "\n".join(lines)


def clutter_chart(reports: list[dict], path) -> None:
    """Grasp success and declutter rate per scenario and method, with Wilson intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .benchmark import wilson

    fig, axes = plt.subplots(1, 2, figsize=(9, 4), dpi=120)
    colors = {"pairgrasp": "#55A868", "baseline": "#8C8C8C"}
    for ax, key, label in ((axes[0], "success", "grasp success [%]"),
                           (axes[1], "declutter", "declutter rate [%]")):
        xs, hs, errs, cs, names = [], [], [[], []], [], []
        for i, rep in enumerate(reports):
            for j, row in enumerate(rep["summary"]):
                if key == "success":
                    rate, (lo, hi) = row["success_rate"], row["wilson95"]
                else:
                    rate = row["declutter_rate"]
                    lo, hi = wilson(row["removed"], row["placed"])
                xs.append(i * (len(rep["summary"]) + 1) + j)
                hs.append(100 * rate)
                errs[0].append(100 * (rate - lo))
                errs[1].append(100 * (hi - rate))
                cs.append(colors.get(row["method"], "#4C72B0"))
                names.append(f"{rep['scenario']}\n{row['method']}")
        ax.bar(xs, hs, yerr=errs, capsize=4, color=cs)
        for x, h, up in zip(xs, hs, errs[1]):
            ax.text(x, h + up + 1, f"{h:.0f}%", ha="center", va="bottom", fontsize=8)
        ax.set_xticks(xs, names, fontsize=7)
        ax.set_ylim(0, 105)
        ax.set_ylabel(label)
    fig.suptitle(f"clutter removal, {reports[0]['mode']} mode, {reports[0]['rounds']} rounds of "
                 f"{reports[0]['per_round']} objects per scenario, seed {reports[0]['seed']}",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
