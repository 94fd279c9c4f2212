"""Reading a ROS bag against reading files: frames per second for a 100-frame 640x480 recording,
reading alone (open and index the bag, then each frame's depth image decoded and placed) and
planned (`pairgrasp plan BAG`'s path, one process), beside the same frames as depth.png +
camera.json folders (the PNG path), in the same run.

Frames: a Kinect-like camera moving around three objects on a table (synthetic/bags.py: raw
16UC1 in a ROS 1 bag, a ROS 2 sqlite3 and a ROS 2 mcap bag; compressedDepth PNG in mcap).

Run:  python benchmarks/bench_bag.py [--frames 100] [--planned 100]
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from pairgrasp.app.batch import BatchJob, Frame, bag_frames, find_frame, plan_line
from pairgrasp.config import PlanParams
from pairgrasp.kernels import prepare
from pairgrasp.perception.camera import KINECT_V1, save_depth_png
from pairgrasp.perception.ros_bag import BagTopics, Selection, _READERS
from pairgrasp.perception.scene_input import load_scene
from pairgrasp.synthetic.bags import BagCamera, DepthFrame, write_depth_bag
from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene
from pairgrasp.synthetic.shapes import box, revolving_body

TOPICS = BagTopics(base_frame="world")


def recording(n: int) -> list[DepthFrame]:
    scene, _ = tabletop_scene([box((0.04, 0.05, 0.10)), revolving_body(0.55),
                               box((0.03, 0.07, 0.06))], seed=7)
    out = []
    for k in range(n):
        T = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), -0.6 + 1.2 * k / n)
        out.append(DepthFrame(1_700_000_000 * 10**9 + k * 33_333_333,
                              scene.render(T, KINECT_V1, seed=k), T))
    return out


def read_bag(path) -> tuple[float, float]:
    """(seconds to open and index, frames per second reading every frame's pixels)."""
    _READERS.clear()
    t0 = time.perf_counter()
    frames = bag_frames(str(path), TOPICS, Selection())
    t1 = time.perf_counter()
    for f in frames:
        f.bag.scene()
    return t1 - t0, len(frames) / (time.perf_counter() - t0)


def read_folders(folders) -> float:
    t0 = time.perf_counter()
    for f in folders:
        load_scene(f.path, intrinsics=f.intrinsics, extrinsic=f.extrinsic)
    return len(folders) / (time.perf_counter() - t0)


def planned(frames: list[Frame]) -> float:
    job = BatchJob(PlanParams())
    t0 = time.perf_counter()
    for f in frames:
        assert "error" not in json.loads(plan_line((f, job)))
    return len(frames) / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--planned", type=int, default=100, help="frames planned per variant")
    args = ap.parse_args()
    prepare()
    root = Path(tempfile.mkdtemp(prefix="bench-bag-"))
    rec = recording(args.frames)
    folders = []
    for k, f in enumerate(rec):
        folder = root / f"frame{k:05d}"
        folder.mkdir()
        save_depth_png(folder / "depth.png", f.depth, KINECT_V1)
        (folder / "camera.json").write_text(json.dumps({**KINECT_V1.to_dict(),
                                                        "T_world_camera": f.T_world_camera.tolist()}))
        folders.append(find_frame(str(folder)))
    bags = {}
    for kind, enc in (("ros1", "16UC1"), ("ros2-sqlite3", "16UC1"), ("ros2-mcap", "16UC1"),
                      ("ros2-mcap", "compressedDepth-16UC1")):
        name = root / (f"{kind}-{enc}" + (".bag" if kind == "ros1" else ""))
        bags[f"{kind} {enc}"] = write_depth_bag(name, BagCamera(tuple(rec), KINECT_V1),
                                                kind=kind, encoding=enc)
    print(f"{args.frames} frames, 640x480, reading alone (frames/s, opening and indexing included):")
    print(f"  {'PNG + camera.json folders':32s} {read_folders(folders):7.1f} frames/s")
    for label, path in bags.items():
        index_s, fps = read_bag(path)
        print(f"  {label:32s} {fps:7.1f} frames/s  (open and index {1000 * index_s:.0f} ms)")
    n = min(args.planned, args.frames)
    print(f"planned, {n} frames, one process:")
    print(f"  {'PNG + camera.json folders':32s} {planned(folders[:n]):7.2f} frames/s")
    for label in ("ros1 16UC1", "ros2-mcap compressedDepth-16UC1"):
        _READERS.clear()
        frames = bag_frames(str(bags[label]), TOPICS, Selection(max_frames=n))
        print(f"  {label:32s} {planned(frames):7.2f} frames/s")


if __name__ == "__main__":
    main()
