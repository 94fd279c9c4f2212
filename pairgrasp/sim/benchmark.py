"""Many simulated trials: success rates per strategy with 95% Wilson intervals, failure reasons,
planning times; and the paper's Table 2 measured (the top-5 pairs of each strategy executed).

Trial t of a strategy uses object ``objects[t % len(objects)]`` and seed ``seed + t``, so every
strategy faces the same objects, poses and cameras, and the same seed gives the same numbers.
"""
from __future__ import annotations

import math
import statistics
import time
from collections import Counter

from ..parallel import map_jobs
from .cell import NOMINAL
from .trial import OUTCOMES, run_trial
from .world import NAMED_OBJECTS


def object_set(name: str) -> list[str]:
    """'named' (pybullet_data's mug, duck, teddy and the generated objects and workpieces),
    'random' (100 of pybullet_data's random_urdfs, every 10th), 'default' (both), or a
    comma-separated list of object names."""
    randoms = [f"random:{k}" for k in range(0, 1000, 10)]
    if name == "named":
        return list(NAMED_OBJECTS)
    if name == "random":
        return randoms
    if name in ("default", "all"):
        return randoms + list(NAMED_OBJECTS)
    return [n.strip() for n in name.split(",") if n.strip()]


def wilson(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a success rate."""
    if n == 0:
        return 0.0, 1.0
    ph = successes / n
    den = 1 + z * z / n
    centre = (ph + z * z / (2 * n)) / den
    half = z * math.sqrt(ph * (1 - ph) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def _job(args):
    name, seed, strategy, mode, rank, params, cell = args
    trial, _ = run_trial(name, seed, strategy=strategy, mode=mode, grasp_rank=rank, params=params,
                         cell=cell)
    out = trial.to_dict()
    out["condition"] = cell.name
    return out


def run_benchmark(objects: list[str], trials: int, strategies: list[str], *, seed: int = 0,
                  mode: str = "hand", workers: int = 1, ranks=(0,), params=None,
                  progress: bool = True, cells=(NOMINAL,), ray: str | None = None) -> dict:
    """Run ``trials`` trials per strategy (and per rank in ``ranks``) in each condition of
    ``cells`` (sim/cell.py: the same objects, poses and cameras in each). Returns the report
    dict; its summary has a row per condition, strategy and rank."""
    jobs = [(objects[t % len(objects)], seed + t, s, mode, r, params, c)
            for c in cells for s in strategies for r in ranks for t in range(trials)]
    t0 = time.perf_counter()
    results = list(map_jobs(_job, jobs, workers=workers, ray=ray, progress=progress,
                            unit="trials", chunksize=2))
    summary = []
    for cell, s, r in ((c, s, r) for c in cells for s in strategies for r in ranks):
        rows = [x for x in results if x["strategy"] == s and x["grasp_rank"] == r
                and x["condition"] == cell.name]
        ok = sum(x["outcome"] == "success" for x in rows)
        lo, hi = wilson(ok, len(rows))
        times = [x["planning_ms"] for x in rows]
        summary.append({
            "condition": cell.name, "strategy": s, "rank": r + 1, "trials": len(rows),
            "successes": ok, "success_rate": ok / len(rows) if rows else 0.0, "wilson95": [lo, hi],
            "failures": {o: n for o, n in Counter(x["outcome"] for x in rows).items()
                         if o != "success"},
            "planning_ms_median": statistics.median(times) if times else 0.0,
            "planning_ms_p90": sorted(times)[int(0.9 * (len(times) - 1))] if times else 0.0,
        })
    return {"schema": "pairgrasp.benchmark/1", "mode": mode, "seed": seed, "objects": objects,
            "trials_per_strategy": trials, "strategies": strategies, "ranks": [r + 1 for r in ranks],
            "conditions": [c.to_dict() for c in cells],
            "summary": summary, "trials": results, "wall_time_s": time.perf_counter() - t0,
            "outcomes": list(OUTCOMES)}


def failure_list(failures: dict) -> str:
    """'dropped on lift 7, missed 2': the failure counts, commonest first ('-' for none)."""
    return ", ".join(f"{k} {v}" for k, v in sorted(failures.items(), key=lambda kv: -kv[1])) or "-"


def summary_table(report: dict) -> str:
    """The summary as text: a row per condition, strategy and rank, the worst condition last."""
    lines = [f"{'condition':<13} {'strategy':<10} {'rank':>4} {'trials':>6} {'success':>8} "
             f"{'95% Wilson':>15} {'plan ms (median)':>16}  failures"]
    for row in report["summary"]:
        lo, hi = row["wilson95"]
        fails = failure_list(row["failures"])
        lines.append(f"{row.get('condition', 'nominal'):<13} {row['strategy']:<10} {row['rank']:>4} {row['trials']:>6} "
                     f"{100 * row['success_rate']:>7.1f}% {f'[{100 * lo:.1f}, {100 * hi:.1f}]':>15} "
                     f"{row['planning_ms_median']:>16.1f}  {fails}")
    if len(report.get("conditions", ())) > 1:
        for s in report["strategies"]:
            rows = [r for r in report["summary"] if r["strategy"] == s and r["rank"] == 1]
            worst = min(rows, key=lambda r: r["success_rate"])
            lines.append(f"worst condition for {s}: {worst['condition']} "
                         f"{100 * worst['success_rate']:.1f}%")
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
