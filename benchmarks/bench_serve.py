"""The planner in a robot loop: one-shot CLI against the resident service, in the same run.

- one-shot: ``pairgrasp plan DEPTH --intrinsics CAM --extrinsic CAM --json OUT`` as a new process
  (wall time, median of --oneshot runs), the same with numba's JIT instead of the kernels
  compiled ahead of time (kernels.py), the third-party imports alone, ``pairgrasp --help``, and
  ``import pairgrasp.app.cli``;
- warm in-process: plan_scene on each frame after a warm-up (PNG loaded, segmented, planned);
- served: ``pairgrasp serve`` started as a process, the same frames POSTed over HTTP (httpx), p50 / p95
  of the client's round trip, and what the service adds over its own planning time.

Frames: 640x480 depth images of 1 and of 5 pybullet_data objects dropped on a table (the clutter
benchmark's rounds, first view).

Run:  python benchmarks/bench_serve.py [--frames 20] [--oneshot 5]
"""
from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_clutter import frames  # noqa: E402

from pairgrasp.errors import PairgraspError  # noqa: E402
from pairgrasp.perception.camera import KINECT_V1, save_depth_png  # noqa: E402
from pairgrasp.perception.scene_input import load_scene  # noqa: E402
from pairgrasp.method.scene import plan_scene  # noqa: E402


def pct(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q * (len(v) - 1))))]


def write_frames(folder: Path, n: int, objects: int):
    out = []
    for k, (depth, T, _) in enumerate(frames(n, objects)):
        d, c = folder / f"o{objects}_{k}.png", folder / f"o{objects}_{k}.json"
        save_depth_png(d, depth, KINECT_V1)
        c.write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": T.tolist()}))
        out.append((d, c))
    return out


def wall(argv, env=None) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    return 1000 * (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--oneshot", type=int, default=5)
    args = ap.parse_args()
    import httpx

    tmp = Path(tempfile.mkdtemp(prefix="bench-serve-"))
    sets = {n: write_frames(tmp, args.frames, n) for n in (1, 5)}
    exe = [sys.executable, "-m", "pairgrasp"]
    d, c = sets[5][0]
    plan = [*exe, "plan", str(d), "--intrinsics", str(c), "--extrinsic", str(c), "--json",
            str(tmp / "out.json"), "--quiet"]
    wall(plan)                                      # the kernels compiled and cached
    print(f"one-shot, median of {args.oneshot} runs (wall, new process each):")

    def median_wall(argv, env=None) -> float:
        return statistics.median(wall(argv, env) for _ in range(args.oneshot))

    jit = {**os.environ, "PAIRGRASP_KERNELS": "jit"}
    wall(plan, jit)                                 # numba's cache filled
    floor = [sys.executable, "-c", "import numpy, scipy.spatial, scipy.sparse.csgraph, shapely; "
             "from pairgrasp._common import _open3d; _open3d()"]
    print(f"  pairgrasp --help           {median_wall([*exe, '--help']):6.0f} ms")
    cli = [sys.executable, "-c", "import pairgrasp.app.cli"]
    print(f"  import pairgrasp.app.cli       {median_wall(cli):6.0f} ms")
    print(f"  pairgrasp plan (5 objects) {median_wall(plan):6.0f} ms")
    print(f"  the same, numba's JIT      {median_wall(plan, jit):6.0f} ms  (PAIRGRASP_KERNELS=jit: "
          "numba imported, its cached kernels loaded)")
    print(f"  imports alone              {median_wall(floor):6.0f} ms  (numpy, SciPy's k-d tree "
          "and graphs, shapely, Open3D: what every plan needs)")

    def load(pair):
        return load_scene(pair[0], intrinsics=pair[1], extrinsic=pair[1])

    plan_scene(load(sets[5][0]))                    # warm-up
    warm, stages, none = {}, {}, {}
    for n, pairs in sets.items():
        warm[n], stages[n], none[n] = [], [], 0
        for pair in pairs:
            t0 = time.perf_counter()
            scene = load(pair)
            t1 = time.perf_counter()
            try:
                sp = plan_scene(scene)
            except PairgraspError:          # a frame without a grasp is timed like the others
                none[n] += 1
                warm[n].append(1000 * (time.perf_counter() - t0))
                continue
            warm[n].append(1000 * (time.perf_counter() - t0))
            stages[n].append({"load": 1000 * (t1 - t0), **{r["stage"]: r["ms"] for r in sp.stages}})

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen([*exe, "serve", "--port", str(port)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(600):
            try:
                if httpx.get(url + "/health", timeout=1).json()["warm"]:
                    break
            except httpx.HTTPError:
                time.sleep(0.2)
        served, inside = {}, {}
        with httpx.Client(timeout=60) as client:
            for n, pairs in sets.items():
                served[n], inside[n] = [], []
                for d, c in pairs:
                    files = {"depth": (d.name, d.read_bytes()), "camera": (c.name, c.read_bytes())}
                    t0 = time.perf_counter()
                    r = client.post(url + "/plan", files=files)
                    served[n].append(1000 * (time.perf_counter() - t0))
                    if r.status_code == 200:
                        inside[n].append(r.json()["timing_ms"]["served"])
    finally:
        server.terminate()
        server.wait(timeout=20)
    print(f"\nwarm in-process, median ms per stage ({args.frames} frames each; load: PNG + camera "
          "files to the scene cloud; plan: every object, obstacles and visibility included):")
    names = ["load", "valid", "plane", "voxel", "denoise", "cluster", "split", "plan", "target"]
    for n in sets:
        print(f"  {n} object(s): " + ", ".join(
            f"{k} {statistics.median(r.get(k, 0.0) for r in stages[n]):.1f}" for k in names))
    print(f"\nframe to ranked grasps, {args.frames} frames each (ms; frames without a grasp: "
          + ", ".join(f"{none[n]} of the {n}-object ones" for n in sets) + "):")
    print("  objects  variant            p50     p95")
    for n in sets:
        print(f"  {n:7d}  warm in-process  {pct(warm[n], 0.5):6.0f}  {pct(warm[n], 0.95):6.0f}")
        print(f"  {n:7d}  served (HTTP)    {pct(served[n], 0.5):6.0f}  {pct(served[n], 0.95):6.0f}")
        added = [a - b for a, b in zip(served[n], inside[n])]
        print(f"  {n:7d}  added by HTTP    {pct(added, 0.5):6.1f}  {pct(added, 0.95):6.1f}"
              "  (round trip minus the service's own time)")


if __name__ == "__main__":
    main()
