"""Scene-to-grasp speed: a 640x480 depth image (table + object, Kinect-like noise, 1% dropped
pixels) to a ranked grasp list, per stage and in total, median of repeated runs.

Stages: back-projection (+ extrinsic), then plan_scene's valid / workspace / voxel / plane /
denoise / cluster / target / plan. "segmentation" = everything before "plan".
Also compares, in the same run, voxel sizes, the default without the visibility ranking
(collision.unseen_landing = 1: no SeenSpace built, no landing zones checked), without the four
cross-sections (boundary.sections = 0), the robust
strategy (reach/hold.py) against the default combined one, and two cameras (the second one's depth
image fused, as ``pairgrasp plan --view``; "backproject" then counts both images).

Run:  python benchmarks/bench_scene.py [--repeats 21]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from pairgrasp.perception.camera import KINECT_V1
from pairgrasp.config import PlanParams
from pairgrasp.perception.scene_input import fuse_views
from pairgrasp.method.scene import plan_scene, scene_from_depth
from pairgrasp.synthetic.shapes import box, revolving_body
from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene


def scenes():
    """(name, depth, T_world_camera, the opposite camera's (depth, T_world_camera)) for a few
    objects and camera poses."""
    out = []
    for name, mesh in (("revolving body x0.6", revolving_body(0.6)),
                       ("box 5x6x12 cm", box((0.05, 0.06, 0.12)))):
        scene, _ = tabletop_scene([mesh], seed=1)
        for k, (dist, elev) in enumerate(((0.55, 40.0), (0.75, 65.0))):
            T = camera_on_sphere([0, 0, 0.05], dist, np.radians(elev), 0.5 + k)
            T2 = camera_on_sphere([0, 0, 0.05], dist, np.radians(elev), 0.5 + k + np.pi)
            out.append((f"{name}, {dist} m, {elev:.0f} deg", scene.render(T, seed=k), T,
                        (scene.render(T2, seed=k + 10), T2)))
    return out


def run_once(depth, T, params, second=None):
    """One frame planned (``second``: another camera's (depth, T), fused as plan --view)."""
    t0 = time.perf_counter()
    scene = scene_from_depth(depth, KINECT_V1, T)
    if second is not None:
        scene = fuse_views([scene, scene_from_depth(second[0], KINECT_V1, second[1])])
    t1 = time.perf_counter()
    sp = plan_scene(scene, params)
    t2 = time.perf_counter()
    stages = {"backproject": 1000 * (t1 - t0)}
    stages.update({r["stage"]: r["ms"] for r in sp.stages if r["stage"] != "input"})
    stages["total"] = 1000 * (t2 - t0)
    stages["segmentation"] = stages["total"] - stages["plan"]
    return stages, sp


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--only", help="run only the variants whose label contains this")
    args = ap.parse_args()
    data = scenes()
    run_once(data[0][1], data[0][2], PlanParams(), data[0][3])  # load the compiled kernels
    names = ["backproject", "valid", "workspace", "voxel", "plane", "denoise", "cluster", "split", "target",
             "segmentation", "plan", "total"]
    variants = [("voxel_size = 0.004 m (default)", {"scene": {"voxel_size": 0.004}}),
                ("voxel_size = 0.003 m", {"scene": {"voxel_size": 0.003}}),
                ("voxel_size = 0.006 m", {"scene": {"voxel_size": 0.006}}),
                ("default, no visibility ranking", {"collision": {"unseen_landing": 1.0}}),
                ("default, no cross-sections (boundary.sections = 0)", {"boundary": {"sections": 0}}),
                ("--strategy robust (pads' 3D contact, 12 neighbours, gravity)",
                 {"scoring": {"strategy": "robust"}}),
                ("default, two cameras (a second depth image opposite, plan --view)", "views")]
    for label, change in variants:
        if args.only and args.only not in label and "default)" not in label:
            continue
        params = PlanParams().replace(**change) if change != "views" else PlanParams()
        print(f"\n{label}  (median of {args.repeats} runs, ms)")
        print(f"{'scene':<36}" + "".join(f"{n[:8]:>9}" for n in names) + f"{'A1':>7}{'B1':>7}")
        for name, depth, T, second in data:
            runs = [run_once(depth, T, params, second if change == "views" else None)
                    for _ in range(args.repeats)]
            med = {n: statistics.median(r[0][n] for r in runs) for n in names}
            g = runs[-1][1].result.grasps
            print(f"{name:<36}" + "".join(f"{med[n]:>9.1f}" for n in names)
                  + f"{g.score_angle[0]:>7.1f}{g.score_centroid[0]:>7.1f}")


if __name__ == "__main__":
    main()
