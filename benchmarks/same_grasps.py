"""Same inputs, same grasps: a text digest of what the planner returns on fixed inputs, for ``cmp``
between two versions of the code (timings and added keys left out).

The inputs: the built-in revolving body under every strategy (collision check on and off), the
demo's depth scene, and N pile frames (5 pybullet_data objects dropped onto each other, the clutter
benchmark's first view, as benchmarks/bench_clutter.py renders them) under hold, combined and
robust. Each grasp is written as its object, score, scene score, width, tilt, depth offset and
pose, to 17 significant digits.

Run:  python benchmarks/same_grasps.py --frames 20 > new.txt
      PYTHONPATH=/path/to/old/checkout python benchmarks/same_grasps.py --frames 20 > old.txt
      cmp old.txt new.txt
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import pairgrasp  # noqa: E402
from pairgrasp.config import PlanParams  # noqa: E402
from pairgrasp.errors import PairgraspError  # noqa: E402


def _fmt(a) -> str:
    return " ".join(f"{v:.17g}" for v in np.asarray(a, dtype=float).ravel())


def _grasps(out, label: str, g, objects=None, scene_scores=None) -> None:
    out.write(f"{label}: {len(g)} grasps\n")
    for k in range(len(g)):
        who = "" if objects is None else f"obj {int(objects[k])} scene {scene_scores[k]:.17g} "
        out.write(f"  {who}score {g.scores[k]:.17g} width {g.widths[k]:.17g} tilt "
                  f"{g.approach_tilts[k]:.17g} offset {g.depth_offsets[k]:.17g} pose "
                  f"{_fmt(g.poses[k][:3])}\n")


def single_objects(out) -> None:
    from pairgrasp.synthetic.shapes import revolving_body_cloud

    cloud = revolving_body_cloud(seed=0)
    for strategy in ("hold", "combined", "angle", "centroid", "robust"):
        for collision in (True, False):
            params = PlanParams().replace(collision={"enabled": collision})
            try:
                r = pairgrasp.plan(cloud, max_opening=0.085, strategy=strategy, params=params,
                                   viewpoint=(0.0, 0.0, 0.5))
            except PairgraspError as e:
                out.write(f"revolving {strategy} collision={collision}: {e}\n")
                continue
            _grasps(out, f"revolving {strategy} collision={collision} "
                         f"candidates {len(r.candidates)}", r.grasps)
            if strategy == "hold":      # pairgrasp compare: the other strategies' top 5
                for other in ("combined", "angle", "centroid"):
                    _grasps(out, f"  ranked {other}", r.ranked(other, 5))


def scenes(out, n_frames: int) -> None:
    from bench_clutter import frames
    from pairgrasp.perception.camera import KINECT_V1
    from pairgrasp.perception.scene_input import scene_from_depth
    from pairgrasp.scene import plan_scene
    from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene
    from pairgrasp.synthetic.shapes import box, revolving_body

    demo, _ = tabletop_scene([box((0.04, 0.05, 0.10)), revolving_body(0.55),
                              box((0.03, 0.07, 0.06))], seed=7)       # the demo's scene
    T = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), -0.3)
    inputs = [("demo scene", scene_from_depth(demo.render(T, KINECT_V1, seed=7), KINECT_V1, T))]
    inputs += [(f"pile {k}", scene_from_depth(depth, KINECT_V1, T))
               for k, (depth, T, _) in enumerate(frames(n_frames))]
    for label, scene in inputs:
        for strategy in ("hold", "combined", "robust"):
            if strategy != "hold" and not (label == "demo scene" or label.endswith(("0", "5"))):
                continue
            params = PlanParams().replace(scoring={"strategy": strategy})
            try:
                sp = plan_scene(scene, params=params)
            except PairgraspError as e:
                out.write(f"{label} {strategy}: {e}\n")
                continue
            r = sp.ranking
            _grasps(out, f"{label} {strategy}", r.grasps, r.objects, r.scene_scores)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    args = ap.parse_args()
    single_objects(sys.stdout)
    scenes(sys.stdout, args.frames)


if __name__ == "__main__":
    main()
