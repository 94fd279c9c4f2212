"""Clutter frames to ranked grasps: 640x480 depth images of 5 pybullet_data objects dropped onto
each other (the clutter benchmark's "pile" rounds, first view), planned in one process after a
warm-up, median and 90th percentile over the frames, stage by stage. Compares, in the same run,
the default with touching objects not split (scene.split_touching = false), with each object's
four cross-sections (boundary.scene_sections = 4) and with the full
per-object search (collision.scene_max_pairs = 400), without the safe-friction tier
(scoring.safe_contact_angle = pi/2) and with the paper's combined ranking instead of hold.

Run:  python benchmarks/bench_clutter.py [--frames 12]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from pairgrasp.config import PlanParams
from pairgrasp.perception.camera import KINECT_V1
from pairgrasp.perception.scene_input import scene_from_depth
from pairgrasp.method.scene import plan_scene
from pairgrasp.sim.clutter import build_round, object_pool
from pairgrasp.sim.world import pybullet, random_camera, render


def frames(n: int, objects: int = 5):
    """n 640x480 depth frames (depth, T_world_camera, bodies placed) of ``objects`` dropped onto
    each other."""
    pool = object_pool()
    out = []
    for k in range(n):
        rng = np.random.default_rng([5000, k])
        names = [pool[i] for i in rng.choice(len(pool), size=objects, replace=False)]
        rng = np.random.default_rng(5000 + k)
        cid, _, bodies, _ = build_round(names, "pile", rng)
        T = random_camera(rng, [0.0, 0.0, 0.04])
        depth, _ = render(cid, T, seed=k)
        pybullet()[0].disconnect(cid)
        out.append((depth, T, len(bodies)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=12)
    args = ap.parse_args()
    data = frames(args.frames)
    variants = [("default", {}),
                ("no touch-inset tier", {"collision": {"min_touch_inset": 0.0}}),
                ("4 cross-sections per object", {"boundary": {"scene_sections": 4}}),
                ("touching objects not split", {"scene": {"split_touching": False}}),
                ("full search per object", {"collision": {"scene_max_pairs": 400}}),
                ("no safe-friction tier", {"scoring": {"safe_contact_angle": np.pi / 2}}),
                ("the paper's combined ranking", {"scoring": {"strategy": "combined"}})]
    plan_scene(scene_from_depth(data[0][0], KINECT_V1, data[0][1]))       # warm-up
    stages = ["valid", "plane", "voxel", "denoise", "cluster", "split", "plan", "target"]
    for label, change in variants:
        params = PlanParams().replace(**change)
        rows = []
        for depth, T, placed in data:
            t0 = time.perf_counter()
            sp = plan_scene(scene_from_depth(depth, KINECT_V1, T), params)
            total = 1000 * (time.perf_counter() - t0)
            ms = {r["stage"]: r["ms"] for r in sp.stages}
            rows.append({"total": total, "objects": len(sp.objects), "placed": placed,
                         "grasps": len(sp.grasps), **{s: ms.get(s, 0.0) for s in stages}})
        tot = sorted(r["total"] for r in rows)
        print(f"\n{label}: {len(rows)} frames of 5 objects, total median "
              f"{statistics.median(tot):.0f} ms, p90 {tot[int(0.9 * (len(tot) - 1))]:.0f} ms, "
              f"objects found median {statistics.median(r['objects'] for r in rows):.0f}")
        print("  median ms per stage: " + ", ".join(
            f"{s} {statistics.median(r[s] for r in rows):.1f}" for s in stages)
            + "  (plan: every object planned; target: the ranking across them)")


if __name__ == "__main__":
    main()
