"""Batch throughput: the same frames planned by `pairgrasp batch` with 1 and 2 local worker
processes and on a local Ray instance, in the same run (frames per second, start-up included).

Frames: 640x480 depth images of 5 pybullet_data objects dropped on a table, each in its own
folder (depth.png + camera.json), as a dataset would hold them.

Run:  python benchmarks/bench_batch.py [--frames 24]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from bench_clutter import frames  # noqa: E402

from pairgrasp.app.batch import BatchJob, find_frame, run_batch  # noqa: E402
from pairgrasp.config import PlanParams  # noqa: E402
from pairgrasp.perception.camera import KINECT_V1, save_depth_png  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=24)
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    folders = []
    for k, (depth, T, _) in enumerate(frames(args.frames)):
        folder = root / f"frame{k:05d}"
        folder.mkdir()
        save_depth_png(folder / "depth.png", depth, KINECT_V1)
        (folder / "camera.json").write_text(json.dumps({**KINECT_V1.to_dict(),
                                                        "T_world_camera": T.tolist()}))
        folders.append(find_frame(str(folder)))
    job = BatchJob(PlanParams())
    variants = [("1 local process", dict(workers=1)), ("2 local processes", dict(workers=2))]
    try:
        import ray  # noqa: F401

        variants.append(("Ray, local instance", dict(ray="")))
    except ImportError:
        print("(Ray not installed: pip install \"pairgrasp[cluster]\" to compare it)")
    print(f"{args.frames} frames of 5 objects, 640x480, start-up included:")
    for label, kw in variants:
        counts = run_batch(folders, root / f"{label.split()[0]}-{kw}.jsonl".replace(" ", ""), job,
                           progress=False, **kw)
        print(f"  {label:22s} {counts['frames_per_s']:6.2f} frames/s  ({counts['seconds']:.1f} s, "
              f"{counts['with_grasps']} with grasps)")


if __name__ == "__main__":
    main()
