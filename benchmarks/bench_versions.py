"""Two checkouts of pairgrasp timed in one run: a 5-object pile frame and a single-object frame
(640x480 depth images, planned with the defaults after a warm-up).

Each version runs in its own resident process; the two plan one frame each in turn (which goes
first alternates), the other waiting, so that every pair of timings sees the same machine a few
milliseconds apart. A machine whose speed drifts by tens of per cent within minutes (a shared
virtual machine) moves both timings of a pair alike, so each pair's ratio new / old is the
figure: its median over all pairs, with the middle half of the pairs' ratios beside it. Wall
and CPU time (process_time, all threads) per frame.

Run:  python benchmarks/bench_versions.py --old /path/to/old/checkout [--rounds 5 --repeats 10]
(this checkout is "new"; --rounds x --repeats pairs per frame; the old checkout needs its
kernels built: PYTHONPATH=OLD python -m pairgrasp.kernels)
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
import gc, json, sys, time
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
one, _ = tabletop_scene([revolving_body(0.55)], seed=3)
Ts = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), 0.4)
scenes = {{"5-object frame": scene_from_depth(depth, KINECT_V1, T),
          "single-object frame": scene_from_depth(one.render(Ts, KINECT_V1, seed=3), KINECT_V1,
                                                  Ts)}}
for scene in scenes.values():
    plan_scene(scene)                       # warm-up
print(json.dumps({{"package": pairgrasp.__file__}}), flush=True)
for line in sys.stdin:
    scene = scenes[line.strip()]
    gc.collect()            # each frame starts from no garbage: a collection it needs is its own
    t, c = time.perf_counter(), time.process_time()
    plan_scene(scene)
    print(json.dumps([1000 * (time.perf_counter() - t), 1000 * (time.process_time() - c)]),
          flush=True)
"""


class Worker:
    """One version's resident process: ``time(frame)`` plans that frame once, (wall, cpu) ms."""

    def __init__(self, path: str):
        env = {**os.environ, "PYTHONPATH": path}
        code = WORKER.format(bench=str(Path(path) / "benchmarks"))
        # ``python -c`` puts the working folder first on the path: the version's own package
        self.proc = subprocess.Popen([sys.executable, "-c", code], env=env, cwd=path, text=True,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        self.package = json.loads(self._line())["package"]

    def _line(self) -> str:
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"bench_versions: a worker stopped (exit {self.proc.wait()})")
        return line

    def time(self, frame: str) -> tuple[float, float]:
        self.proc.stdin.write(frame + "\n")
        self.proc.stdin.flush()
        wall, cpu = json.loads(self._line())
        return wall, cpu

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def _quartiles(v: list) -> tuple[float, float]:
    q = statistics.quantiles(v, n=4) if len(v) > 1 else [v[0]] * 3
    return q[0], q[2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", required=True, help="the other checkout's folder")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args()
    paths = {"old": str(Path(args.old).resolve()), "new": str(HERE.parent)}
    workers = {label: Worker(path) for label, path in paths.items()}
    for label, w in workers.items():
        assert w.package.startswith(paths[label]), f"{label} did not import from {paths[label]}"
    frames = ("5-object frame", "single-object frame")
    times = {f: {"old": [], "new": []} for f in frames}        # (wall, cpu) per pair
    pair = 0
    for _ in range(args.rounds):
        for frame in frames:
            for _ in range(args.repeats):
                for label in (("old", "new") if pair % 2 == 0 else ("new", "old")):
                    times[frame][label].append(workers[label].time(frame))
                pair += 1
    for w in workers.values():
        w.close()
    print(f"{'frame':<22} {'clock':<5} {'old ms':>8} {'new ms':>8}  new / old per pair: "
          f"median [middle half]  pairs")
    for frame in frames:
        for c, clock in enumerate(("wall", "cpu")):
            old = [t[c] for t in times[frame]["old"]]
            new = [t[c] for t in times[frame]["new"]]
            ratio = [n / o for n, o in zip(new, old)]
            lo, hi = _quartiles(ratio)
            print(f"{frame:<22} {clock:<5} {statistics.median(old):8.1f} "
                  f"{statistics.median(new):8.1f}  {statistics.median(ratio):.3f} "
                  f"[{lo:.3f}, {hi:.3f}]  {len(ratio)}")


if __name__ == "__main__":
    main()
