"""Two checkouts of pairgrasp timed in one run: a 5-object pile frame and a single-object frame
(640x480 depth images, planned with the defaults after a warm-up), each version in its own
process, the two alternated round by round (which goes first alternates too) so that both see
the same machine. Wall and CPU time (process_time) per frame; the ratio new / old of each
round's medians is the figure to quote on a machine whose speed drifts.

Run:  python benchmarks/bench_versions.py --old /path/to/old/checkout [--rounds 5 --repeats 10]
(this checkout is "new"; the old one needs its kernels built: PYTHONPATH=OLD python -m
pairgrasp.kernels)
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

WORKER = r"""
import json, sys, time
import numpy as np
sys.path.insert(0, {bench!r})
from bench_clutter import frames
from pairgrasp.perception.camera import KINECT_V1
from pairgrasp.perception.scene_input import scene_from_depth
import pairgrasp
from pairgrasp.scene import plan_scene
from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene
from pairgrasp.synthetic.shapes import revolving_body

depth, T, _ = frames(1)[0]
pile = scene_from_depth(depth, KINECT_V1, T)
one, _ = tabletop_scene([revolving_body(0.55)], seed=3)
Ts = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), 0.4)
single = scene_from_depth(one.render(Ts, KINECT_V1, seed=3), KINECT_V1, Ts)
out = {{}}
for name, scene in (("5-object frame", pile), ("single-object frame", single)):
    plan_scene(scene)                       # warm-up
    ms, cpu = [], []
    for _ in range({repeats}):
        t, c = time.perf_counter(), time.process_time()
        plan_scene(scene)
        ms.append(1000 * (time.perf_counter() - t))
        cpu.append(1000 * (time.process_time() - c))
    out[name] = {{"wall": ms, "cpu": cpu}}
print(json.dumps({{"package": pairgrasp.__file__, **out}}))
"""


def run(path: str, repeats: int) -> dict:
    """One version's times: its own package and benchmarks (``python -c`` puts the working
    folder first on the path, so the worker runs in the version's folder)."""
    env = {**os.environ, "PYTHONPATH": path}
    code = WORKER.format(bench=str(Path(path) / "benchmarks"), repeats=repeats)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       check=True, cwd=path)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", required=True, help="the other checkout's folder")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args()
    versions = {"old": str(Path(args.old).resolve()), "new": str(HERE.parent)}
    rounds: dict = {}           # frame -> clock -> version -> one list of times per round
    for k in range(args.rounds):
        for label in (("old", "new") if k % 2 == 0 else ("new", "old")):
            got = run(versions[label], args.repeats)
            assert got.pop("package").startswith(versions[label]), \
                f"{label} did not import from {versions[label]}"
            for frame, clocks in got.items():
                for clock, ms in clocks.items():
                    rounds.setdefault(frame, {}).setdefault(clock, {}).setdefault(
                        label, []).append(ms)
    print(f"{'frame':<22} {'clock':<5} {'version':<8} {'median ms':>10} {'p90 ms':>8}  runs")
    for frame, clocks in rounds.items():
        for clock, by in clocks.items():
            for label, per_round in by.items():
                ms = sorted(v for r in per_round for v in r)
                print(f"{frame:<22} {clock:<5} {label:<8} {statistics.median(ms):10.1f} "
                      f"{ms[int(0.9 * (len(ms) - 1))]:8.1f}  {len(ms)}")
    # each round's new median over its old one: the machine's drift between rounds cancels
    print(f"{'frame':<22} {'clock':<5} new / old, per round: median [lowest, highest]")
    for frame, clocks in rounds.items():
        for clock, by in clocks.items():
            ratio = sorted(statistics.median(n) / statistics.median(o)
                           for n, o in zip(by["new"], by["old"]))
            print(f"{frame:<22} {clock:<5} {statistics.median(ratio):.3f} "
                  f"[{ratio[0]:.3f}, {ratio[-1]:.3f}]")


if __name__ == "__main__":
    main()
