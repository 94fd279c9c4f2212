"""The hidden side's completion (perception/completion.py, ``boundary.mirror``) held against the
true shapes: single views of each object folder of DIR (the pybullet-object-models layout),
dropped and seen as the benchmark's trials drop and see them (sim/trial.py, plan only, the
completion off), completed, and the added points compared with the object's true surface (its
URDF <visual> mesh, scaled and placed in the link frame, in the pose the simulation reports).

Prints, per object: the views, how many the completion took, the added points' distance to the
true surface (the median over the views of each view's median, and the worst view's 90th
percentile) and the seen points' (the camera's noise, for scale); then every taken view's
contradiction against its error, in bins, and the completion's time per view.

Run:  python benchmarks/bench_completion.py --objects DIR [--views 15 --seed 84000]
      [--condition camera-low]
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from pairgrasp.config import PlanParams
from pairgrasp.perception.completion import mirror_completion
from pairgrasp.recognition.database import _load_mesh_of
from pairgrasp.sim import ycb
from pairgrasp.sim.cell import NOMINAL, conditions
from pairgrasp.sim.trial import run_trial
from pairgrasp._common import sample_surface

SURFACE_POINTS = 40000          # samples of the true surface
BINS = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05)    # contradiction bins of the taken views
AGREE_BINS = (0.0, 0.3, 0.4, 0.5, 0.7)           # and agreement bins


def true_surface(name: str, T_world_link: np.ndarray, seed: int) -> np.ndarray:
    """(SURFACE_POINTS, 3) points on the object's visual mesh in the world frame."""
    v, f = _load_mesh_of(Path(name[len(ycb.PREFIX):]))
    pts = sample_surface(v, f, SURFACE_POINTS, seed=seed)
    return pts @ T_world_link[:3, :3].T + T_world_link[:3, 3]


def view(name: str, seed: int, cell=NOMINAL) -> dict | None:
    """One view's completion and its errors (m), or None when the view planned no object;
    ``cell``: where the camera is (sim/cell.py: nominal, camera-low, ...)."""
    params = PlanParams().replace(boundary={"mirror": False})
    _, extras = run_trial(name, seed, params=params, keep_images=True, execute_grasp=False,
                          cell=cell)
    plan = extras.get("plan")
    if plan is None or not plan.objects or plan.objects[0].result is None:
        return None
    result = plan.objects[0].result
    cloud, obstacles = result.context.cloud, result.context.obstacles
    t0 = time.perf_counter()
    found = mirror_completion(cloud, obstacles.plane, obstacles.seen, result.params.viewpoint)
    ms = 1000 * (time.perf_counter() - t0)
    if found is None:
        return None
    truth = cKDTree(true_surface(name, extras["T_world_link"], seed))
    out = {"taken": found.accepted, "contradiction": found.contradiction, "ms": ms,
           "agreement": found.agreement,
           "seen": float(np.median(truth.query(cloud)[0]))}
    if found.accepted and len(found.added):
        d = truth.query(found.added)[0]
        out.update(median=float(np.median(d)), p90=float(np.quantile(d, 0.9)))
    return out


def print_bins(rows: list, key: str, edges: tuple) -> None:
    """The taken views binned by ``key`` (between consecutive ``edges``): how many, and their
    added points' distance to the true surface (the median of the views' medians, the worst)."""
    print(f"taken views by {key}: views, their added->true median (median, worst)")
    for lo, hi in zip(edges, edges[1:]):
        b = [r for r in rows if lo <= r[key] < hi]
        if b:
            print(f"  [{lo:.2f}, {hi:.2f}): {len(b):3d}  "
                  f"{1000 * statistics.median(r['median'] for r in b):4.1f} mm, "
                  f"worst {1000 * max(r['median'] for r in b):4.1f} mm")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--objects", required=True, help="a folder of object folders (ycb:DIR's DIR)")
    ap.add_argument("--views", type=int, default=15, help="views (seeds) per object")
    ap.add_argument("--seed", type=int, default=84000, help="the first view's seed")
    ap.add_argument("--condition", default="nominal",
                    help="the cell whose camera looks (benchmark --conditions' names: camera-low, ...)")
    args = ap.parse_args()
    cell = conditions(args.condition)[0]
    rows, times = [], []
    print(f"{'object':18s} views taken  added->true median (worst p90)  seen->true  "
          "(views without a plan: no object or no grasp, skipped)")
    for name in ycb.objects(ycb.PREFIX + args.objects):
        done = [r for r in (view(name, args.seed + k, cell) for k in range(args.views)) if r]
        taken = [r for r in done if "median" in r]
        rows += taken
        times += [r["ms"] for r in done]
        err = (f"{1000 * statistics.median(r['median'] for r in taken):5.1f} mm "
               f"({1000 * max(r['p90'] for r in taken):5.1f} mm)" if taken else "      -")
        seen = 1000 * statistics.median(r["seen"] for r in done) if done else float("nan")
        print(f"{ycb.label(name):18s} {len(done):5d} {len(taken):5d}  {err:28s}  {seen:4.1f} mm"
              f"  ({args.views - len(done)} skipped)")
    print()
    print_bins(rows, "contradiction", BINS + (1.0,))
    print_bins(rows, "agreement", AGREE_BINS + (1.01,))
    if times:
        print(f"\ncompletion time per view: median {statistics.median(times):.1f} ms, "
              f"max {max(times):.1f} ms ({len(times)} views)")


if __name__ == "__main__":
    main()
