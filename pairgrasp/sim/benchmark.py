"""Many simulated trials: success rates per strategy with 95% Wilson intervals, failure reasons,
planning times; and the paper's Table 2 measured (the top-5 pairs of each strategy executed).

Trial t of a strategy uses object ``objects[t % len(objects)]`` and seed ``seed + t``, so every
strategy faces the same objects, poses and cameras, and the same seed gives the same numbers.
``run_against`` re-runs a stored report paired: only the trials whose grasp a change of the
planner's parameters moves are executed again (``pairgrasp benchmark --against``).
"""
from __future__ import annotations

import dataclasses
import math
import statistics
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

from ..app.parallel import Spread, map_jobs
from ..config import PlanParams
from .cell import NOMINAL, Cell
from . import ycb
from .trial import OUTCOMES, run_trial
from .world import NAMED_OBJECTS


def object_set(spec: str) -> list[str]:
    """A comma-separated list of: 'named' (pybullet_data's mug, duck, teddy and the generated
    objects and workpieces), 'random' (100 of pybullet_data's random_urdfs, every 10th),
    'default' (both), 'ycb:DIR' (every object folder of DIR in the pybullet-object-models
    layout, or DIR itself when it is one: sim/ycb.py), or object names."""
    randoms = [f"random:{k}" for k in range(0, 1000, 10)]
    groups = {"named": list(NAMED_OBJECTS), "random": randoms,
              "default": randoms + list(NAMED_OBJECTS)}
    groups["all"] = groups["default"]
    names = []
    for item in (s.strip() for s in spec.split(",")):
        if ycb.is_ycb(item):
            names += ycb.objects(item)
        elif item:
            names += groups.get(item, [item])
    return names


def moving(records) -> int:
    """How many trial or attempt records say their scene was still moving when the camera
    looked (``at_rest`` false; records from before it was kept count as at rest)."""
    return sum(r.get("at_rest", True) is False for r in records)


def wilson(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a success rate."""
    if n == 0:
        return 0.0, 1.0
    ph = successes / n
    den = 1 + z * z / n
    centre = (ph + z * z / (2 * n)) / den
    half = z * math.sqrt(ph * (1 - ph) / n + z * z / (4 * n * n)) / den
    # the ends exact where the rate is 0 or 1 (rounding would leave the rate outside its interval)
    return (0.0 if successes == 0 else max(0.0, centre - half),
            1.0 if successes == n else min(1.0, centre + half))


def _job(args):
    name, seed, strategy, mode, rank, params, cell, execute = args
    params = (params or PlanParams()).replace(scoring={"strategy": strategy})
    trial, _ = run_trial(name, seed, mode=mode, grasp_rank=rank, params=params, cell=cell,
                         execute_grasp=execute)
    out = trial.to_dict()
    out["condition"] = cell.name
    return out


@dataclass(frozen=True)
class Study:
    """What a benchmark runs: ``trials`` trials per strategy (trial t: object
    ``objects[t % len(objects)]``, seed ``seed + t``), per rank of ``ranks`` (0-based: the grasp
    executed) and per condition of ``cells`` (sim/cell.py), in ``mode`` (hand or arm)."""

    objects: list
    trials: int
    strategies: list
    seed: int = 0
    mode: str = "hand"
    ranks: tuple = (0,)
    cells: tuple = (NOMINAL,)


def run_benchmark(study: Study, *, params=None, spread: Spread = Spread()) -> dict:
    """Run the ``study`` (the same objects, poses and cameras in each condition) with the
    planner's ``params``, its trials spread as ``spread`` says. Returns the report dict; its
    summary has a row per condition, strategy and rank."""
    st = study
    jobs = [(st.objects[t % len(st.objects)], st.seed + t, s, st.mode, r, params, c, True)
            for c in st.cells for s in st.strategies for r in st.ranks for t in range(st.trials)]
    t0 = time.perf_counter()
    results = list(map_jobs(_job, jobs, workers=spread.workers, ray=spread.ray,
                            progress=spread.progress, unit="trials", chunksize=2))
    return _report(results, study, time.perf_counter() - t0, params)


def planned_hand(params=None) -> dict:
    """The hand the planner was told of (the configuration's [gripper], as a dict): what a
    report records, so that a paired run can tell when it plans with another."""
    import json

    return json.loads(json.dumps(dataclasses.asdict((params or PlanParams()).gripper)))


def _report(results, study: Study, wall: float, params=None) -> dict:
    objects, trials, strategies = study.objects, study.trials, study.strategies
    seed, mode, ranks, cells = study.seed, study.mode, study.ranks, study.cells
    summary = []
    for cell, s, r in ((c, s, r) for c in cells for s in strategies for r in ranks):
        rows = [x for x in results if x["strategy"] == s and x["grasp_rank"] == r
                and x["condition"] == cell.name]
        ok = sum(x["outcome"] == "success" for x in rows)
        lo, hi = wilson(ok, len(rows))
        times = [x["planning_ms"] for x in rows]
        fit = [x for x in rows if x.get("fits", True)]
        right = sum(right_answer(x) for x in rows)
        summary.append({
            "condition": cell.name, "strategy": s, "rank": r + 1, "trials": len(rows),
            "successes": ok, "success_rate": ok / len(rows) if rows else 0.0, "wilson95": [lo, hi],
            "failures": {o: n for o, n in Counter(x["outcome"] for x in rows).items()
                         if o != "success"},
            "planning_ms_median": statistics.median(times) if times else 0.0,
            "planning_ms_p90": sorted(times)[int(0.9 * (len(times) - 1))] if times else 0.0,
            # the trials whose object fit the opening across its middle in its rest pose
            "fits": len(fit), "fit_successes": sum(x["outcome"] == "success" for x in fit),
            "fit_success_rate": (sum(x["outcome"] == "success" for x in fit) / len(fit)
                                 if fit else 0.0),
            # a success, or "no grasp" where the object did not fit: the right answers
            "right": right, "right_rate": right / len(rows) if rows else 0.0,
            # the object still moved when the camera looked (world.settle gave up)
            "moving": moving(rows),
        })
    report = {"schema": "pairgrasp.benchmark/1", "mode": mode, "seed": seed, "objects": objects,
              "trials_per_strategy": trials, "strategies": strategies,
              "ranks": [r + 1 for r in ranks], "conditions": [c.to_dict() for c in cells],
              "summary": summary, "trials": results, "wall_time_s": wall,
              "outcomes": list(OUTCOMES), "gripper": planned_hand(params)}
    report["flips"] = condition_flips(report)
    report["by_object"] = by_object(results)
    if len(ranks) > 1:
        report["ceiling"] = ceiling(results)
    return report


def right_answer(trial: dict) -> bool:
    """A success, or "no grasp" on an object that did not fit the opening in its rest pose (a
    cracker box lying flat): the answer a user wants from the planner."""
    return trial["outcome"] == "success" or \
        (trial["outcome"] == "no grasp" and not trial.get("fits", True))


def by_object(results: list[dict]) -> list[dict]:
    """Success per object, condition, strategy and rank: rows {condition, strategy, rank,
    object, trials, successes, failures}."""
    groups: dict = {}
    for x in results:
        groups.setdefault((x["condition"], x["strategy"], x["grasp_rank"], x["object"]), []).append(x)
    return [{"condition": c, "strategy": s, "rank": r + 1, "object": o, "trials": len(rows),
             "successes": sum(x["outcome"] == "success" for x in rows),
             "failures": dict(Counter(x["outcome"] for x in rows if x["outcome"] != "success"))}
            for (c, s, r, o), rows in groups.items()]


def object_table(report: dict, most: int = 20) -> str:
    """The first condition's rank-1 success per object for each strategy (empty when the report
    has more than ``most`` objects)."""
    rows = [r for r in report.get("by_object", ())
            if r["rank"] == 1 and r["condition"] == report["summary"][0]["condition"]]
    if not rows or len({r["object"] for r in rows}) > most:
        return ""
    lines = [f"{'object':<22} {'strategy':<10} {'trials':>6} {'success':>8}  failures"]
    for r in sorted(rows, key=lambda r: (r["strategy"], ycb.label(r["object"]))):
        lines.append(f"{ycb.label(r['object']):<22} {r['strategy']:<10} {r['trials']:>6} "
                     f"{100 * r['successes'] / r['trials']:>7.1f}%  {failure_list(r['failures'])}")
    return "\n".join(lines)


POSE_TOL = 1e-9     # two trials' grasp poses closer than this (every entry) are the same grasp


def same_grasp(a: dict, b: dict) -> bool:
    """Whether two trial records (run_benchmark's) have the same executed grasp: neither has one,
    or both poses agree to POSE_TOL in every entry."""
    pa, pb = (a.get("grasp") or {}).get("pose"), (b.get("grasp") or {}).get("pose")
    if pa is None or pb is None:
        return pa is None and pb is None
    return bool(np.abs(np.subtract(pa, pb)).max() <= POSE_TOL)


def stored_cells(base: dict) -> list[Cell]:
    """The cells a stored report ``base`` ran in. A report written before the pads had every
    sphere (sessions 6-34) names no ``full_pads``: its trials ran with 15 of them (the cell
    pads-15), and so must the ones a paired re-run executes again."""
    stored = base.get("conditions") or [NOMINAL.to_dict()]
    return [Cell(**{"full_pads": False, **c}) for c in stored]


def run_against(base: dict, *, params=None, spread: Spread = Spread()) -> dict:
    """A paired re-run of a stored report ``base`` (run_benchmark's, loaded from its JSON) with
    the planner parameters ``params``: every trial is planned again in its own condition, and
    only the trials whose grasp changed (same_grasp) are executed; the others keep their stored
    outcome. A change's effect is then measured on the trials it touches, in minutes instead of
    a whole run (the simulation is deterministic: the same grasp has the same outcome).

    Returns a report like run_benchmark's (its planning times are this run's), with "against":
    {"changed": the number of changed trials, "rows": per summary row, its stored and new
    successes, the trials changed, won (failed before, succeed now) and lost}."""
    cells = stored_cells(base)
    by_name = {c.name: c for c in cells}
    mode = base["mode"]
    stored = base["trials"]

    def job(x, execute):
        return (x["object"], x["seed"], x["strategy"], mode, x["grasp_rank"], params,
                by_name[x.get("condition", NOMINAL.name)], execute)

    t0 = time.perf_counter()
    planned = list(map_jobs(_job, [job(x, False) for x in stored], workers=spread.workers,
                            ray=spread.ray, progress=spread.progress, unit="plans", chunksize=2))
    changed = [k for k, (x, y) in enumerate(zip(stored, planned)) if not same_grasp(x, y)]
    executed = list(map_jobs(_job, [job(stored[k], True) for k in changed],
                             workers=spread.workers, ray=spread.ray, progress=spread.progress,
                             unit="trials", chunksize=1))
    results = [dict(x, planning_ms=y["planning_ms"]) for x, y in zip(stored, planned)]
    for k, x in zip(changed, executed):
        results[k] = x
    study = Study(base["objects"], base["trials_per_strategy"], base["strategies"], base["seed"],
                  mode, tuple(r - 1 for r in base["ranks"]), tuple(cells))
    report = _report(results, study, time.perf_counter() - t0, params)
    # per summary row (condition, strategy, 0-based rank): before, after, changed, won, lost
    counts = {(r["condition"], r["strategy"], r["rank"] - 1): [0, 0, 0, 0, 0]
              for r in report["summary"]}
    moved = set(changed)
    for k, (x, y) in enumerate(zip(stored, results)):
        c = counts[(y["condition"], y["strategy"], y["grasp_rank"])]
        was, now = x["outcome"] == "success", y["outcome"] == "success"
        for i, v in enumerate((was, now, k in moved, now and not was, was and not now)):
            c[i] += v
    rows = [{"condition": cond, "strategy": s, "rank": r + 1,
             **dict(zip(("before", "after", "changed", "won", "lost"), c))}
            for (cond, s, r), c in counts.items()]
    report["against"] = {"changed": len(changed), "rows": rows}
    return report


def _condition_width(report: dict) -> int:
    """The condition column's width in the text tables: 13, or the longest name's."""
    return max([13] + [len(r.get("condition", NOMINAL.name)) for r in report["summary"]])


def paired_table(report: dict) -> str:
    """run_against's comparison as text: a row per condition, strategy and rank."""
    w = _condition_width(report)
    lines = [f"{'condition':<{w}} {'strategy':<10} {'rank':>4} {'trials':>6} {'before':>8} "
             f"{'after':>8} {'changed':>8} {'won':>4} {'lost':>4}"]
    n = {(r["condition"], r["strategy"], r["rank"]): r["trials"] for r in report["summary"]}
    for r in report["against"]["rows"]:
        t = n[(r["condition"], r["strategy"], r["rank"])]
        lines.append(f"{r['condition']:<{w}} {r['strategy']:<10} {r['rank']:>4} {t:>6} "
                     f"{100 * r['before'] / t:>7.1f}% {100 * r['after'] / t:>7.1f}% "
                     f"{r['changed']:>8} {r['won']:>4} {r['lost']:>4}")
    return "\n".join(lines)


def _key(x: dict) -> tuple:
    return x["object"], x["seed"], x["strategy"], x["grasp_rank"]


def _fits(x: dict) -> bool:
    """Whether a trial's object fit the opening (a record written before "fits" existed does)."""
    return x.get("fits", True) is not False


def flips(a: list[dict], b: list[dict]) -> dict:
    """How many paired outcomes differ between two sets of trial records (run_benchmark's): the
    trials of the same object, seed, strategy and rank are a pair (a trial of one without its
    pair in the other is left out). Returns {"pairs", "flipped", "share", "won": failed in a,
    succeeded in b, "lost": the other way}, and the same count over the pairs whose object fit
    the opening in a's trial ("pairs_fit", "flipped_fit", "share_fit"; a trial without "fits"
    counts as fitting): an object wider than the opening is held, if at all, by a narrower part
    far from its centre of mass, whose outcome a few millimetres turn."""
    other = {_key(x): x["outcome"] == "success" for x in b}
    pairs = [(x["outcome"] == "success", other[_key(x)], _fits(x))
             for x in a if _key(x) in other]
    won = sum(1 for u, v, _ in pairs if v and not u)
    lost = sum(1 for u, v, _ in pairs if u and not v)
    fit = [u != v for u, v, f in pairs if f]
    return {"pairs": len(pairs), "flipped": won + lost, "won": won, "lost": lost,
            "share": (won + lost) / len(pairs) if pairs else 0.0,
            "pairs_fit": len(fit), "flipped_fit": sum(fit),
            "share_fit": sum(fit) / len(fit) if fit else 0.0}


def condition_flips(report: dict, base: str = NOMINAL.name) -> dict:
    """flips() between the ``base`` condition's trials and each other condition's, for every
    other condition of the report that has a described hand (describe_error != 0): the share of
    outcomes that a hand measured a few millimetres differently turns. {condition: flips}."""
    trials = report["trials"]
    mine = [x for x in trials if x.get("condition") == base]
    return {c["name"]: flips(mine, [x for x in trials if x.get("condition") == c["name"]])
            for c in report.get("conditions", ()) if c.get("describe_error")} if mine else {}


def ceiling(trials: list[dict]) -> list[dict]:
    """With several ranks executed (``--top5``): how often the first grasp held against how often
    any executed grasp of the same frame held, per condition and strategy. The second is the most
    that any re-ranking of those grasps could reach, so it tells a ranking that chose badly from
    candidates that are all bad. A frame is one object, seed, strategy and condition; it fits when
    its first trial's object fit the opening (a record without "fits" fits). Rows {condition,
    strategy, ranks, frames, first, any, frames_fit, first_fit, any_fit}."""
    frames = {}
    for x in trials:
        frames.setdefault((x.get("condition", NOMINAL.name), x["strategy"], x["object"],
                           x["seed"]), []).append(x)
    rows = {}
    for (condition, strategy, _, _), xs in frames.items():
        xs.sort(key=lambda x: x["grasp_rank"])
        fits, first = _fits(xs[0]), xs[0]["outcome"] == "success"
        held = any(x["outcome"] == "success" for x in xs)
        row = rows.setdefault((condition, strategy), dict.fromkeys(
            ("ranks", "frames", "first", "any", "frames_fit", "first_fit", "any_fit"), 0))
        row["ranks"] = max(row["ranks"], len(xs))
        for key, v in (("frames", True), ("first", first), ("any", held)):
            row[key] += v
            row[key + "_fit"] += v and fits
    return [{"condition": c, "strategy": s, **row} for (c, s), row in rows.items()]


def failure_list(failures: dict) -> str:
    """'dropped on lift 7, missed 2': the failure counts, commonest first ('-' for none)."""
    return ", ".join(f"{k} {v}" for k, v in sorted(failures.items(), key=lambda kv: -kv[1])) or "-"


def summary_table(report: dict) -> str:
    """The summary as text: a row per condition, strategy and rank, the worst condition last."""
    w = _condition_width(report)
    lines = [f"{'condition':<{w}} {'strategy':<10} {'rank':>4} {'trials':>6} {'success':>8} "
             f"{'95% Wilson':>15} {'plan ms (median)':>16}  failures"]
    for row in report["summary"]:
        lo, hi = row["wilson95"]
        fails = failure_list(row["failures"])
        lines.append(f"{row.get('condition', 'nominal'):<{w}} {row['strategy']:<10} {row['rank']:>4} {row['trials']:>6} "
                     f"{100 * row['success_rate']:>7.1f}% {f'[{100 * lo:.1f}, {100 * hi:.1f}]':>15} "
                     f"{row['planning_ms_median']:>16.1f}  {fails}")
    for row in report["summary"]:
        n = row.get("fits", row["trials"])
        head = f"{row.get('condition', 'nominal')} {row['strategy']} #{row['rank']}: "
        if n == 0:
            lines.append(head + f"no object of the {row['trials']} trials fit the opening")
        elif n < row["trials"]:
            lines.append(head + f"{100 * row['fit_success_rate']:.1f}% of the {n} trials whose "
                         f"object fit the opening ({row['trials'] - n} did not); right "
                         f"{100 * row['right_rate']:.1f}% (a success, or no grasp where it did "
                         f"not fit)")
    for row in report["summary"]:
        if row.get("moving"):
            lines.append(f"{row.get('condition', 'nominal')} {row['strategy']} #{row['rank']}: "
                         f"in {row['moving']} of the {row['trials']} trials the object was still "
                         f"moving when the camera looked (at_rest false)")
    if len(report.get("conditions", ())) > 1:
        for s in report["strategies"]:
            rows = [r for r in report["summary"] if r["strategy"] == s and r["rank"] == 1]
            worst = min(rows, key=lambda r: r["success_rate"])
            lines.append(f"worst condition for {s}: {worst['condition']} "
                         f"{100 * worst['success_rate']:.1f}%")
    for row in report.get("ceiling", ()):
        fit = row["frames_fit"] < row["frames"]
        n, first, held = ((row["frames_fit"], row["first_fit"], row["any_fit"]) if fit else
                          (row["frames"], row["first"], row["any"]))
        lines.append(f"{row['condition']} {row['strategy']}: a grasp of the top {row['ranks']} held "
                     f"in {held} of the {n} {'fitting ' if fit else ''}trials "
                     f"({100 * held / max(n, 1):.1f}%), the first in {first} "
                     f"({100 * first / max(n, 1):.1f}%): the most a re-ranking of them reaches")
    for name, f in condition_flips(report).items():
        lines.append(f"flipped against nominal by {name}: {f['flipped']} of {f['pairs']} paired "
                     f"outcomes ({100 * f['share']:.1f}%; {f['won']} won, {f['lost']} lost)"
                     + (f"; {f['flipped_fit']} of the {f['pairs_fit']} whose object fit the opening "
                        f"({100 * f['share_fit']:.1f}%)" if f["pairs_fit"] < f["pairs"] else ""))
    return "\n".join(lines)


def bar_chart(report: dict, path) -> None:
    """A PNG bar chart of the success rates with their 95% intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = report["summary"]
    several = len(report.get("conditions", ())) > 1
    labels = [(f"{r['condition']}\n" if several else "")
              + (f"{r['strategy']}\n#{r['rank']}" if len(report["ranks"]) > 1 else r["strategy"])
              for r in rows]
    rates = [100 * r["success_rate"] for r in rows]
    err = [[100 * (r["success_rate"] - r["wilson95"][0]) for r in rows],
           [100 * (r["wilson95"][1] - r["success_rate"]) for r in rows]]
    fig, ax = plt.subplots(figsize=(max(5, 0.9 * len(rows) + 2), 4), dpi=120)
    colors = {"angle": "#4C72B0", "centroid": "#DD8452", "combined": "#55A868"}
    ax.bar(range(len(rows)), rates, yerr=err, capsize=4,
           color=[colors.get(r["strategy"], "#888888") for r in rows])
    for k, v in enumerate(rates):
        ax.text(k, v + 1, f"{v:.0f}%", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(range(len(rows)), labels, fontsize=8)
    ax.set_ylim(0, 105)
    ax.set_ylabel("grasp success [%] (95% Wilson interval)")
    ax.set_title(f"{report['trials_per_strategy']} trials per strategy, {report['mode']} mode, "
                 f"seed {report['seed']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
