"""How far the scene's best grasp moves under small changes of the input that a real cell sees
(reported, not asserted): a 10x10 patch of NaN pixels on the table, 1% of the pixels dropped,
the depth noise drawn again, the camera's extrinsic 1 mm / 0.2 degrees off. For each, over the
same frames: how often grasps[0] moves to another object, the median and largest distance its
centre moves when it stays on the same object, and the plane stage's time beside the
unchanged frame's.

Frames: 640x480 depth images of 5 pybullet_data objects dropped on a table (bench_clutter.py).

Run:  python benchmarks/bench_stability.py [--frames 10]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).parent))
from bench_clutter import frames  # noqa: E402

from pairgrasp import plan_scene, scene_from_depth  # noqa: E402
from pairgrasp.perception.camera import KINECT_V1, depth_to_world_points  # noqa: E402


def table_patch(depth, T, rng, size=10):
    """NaN over a size x size patch of pixels that see the table (z within 5 mm of 0)."""
    pts = depth_to_world_points(np.nan_to_num(depth, nan=0.0), KINECT_V1, T)
    z = np.full(depth.size, np.nan)
    valid = np.flatnonzero(np.isfinite(depth.ravel()) & (depth.ravel() > 0))
    z[valid] = pts[:, 2]
    table = np.flatnonzero(np.abs(z) < 0.005)
    r, c = np.unravel_index(rng.choice(table), depth.shape)
    out = depth.copy()
    out[max(0, r - size // 2):r + size // 2, max(0, c - size // 2):c + size // 2] = np.nan
    return out, T


def dropped(depth, T, rng, share=0.01):
    out = depth.copy()
    out[rng.random(depth.shape) < share] = np.nan
    return out, T


def renoised(depth, T, rng, sigma=0.001):
    return depth + rng.normal(0.0, sigma, depth.shape), T


def extrinsic_off(depth, T, rng, metres=0.001, degrees=0.2):
    d = np.eye(4)
    d[:3, :3] = Rotation.from_rotvec(np.radians(degrees) * Rotation.random(random_state=rng)
                                     .apply([1.0, 0.0, 0.0])).as_matrix()
    d[:3, 3] = metres * rng.normal(size=3) / np.sqrt(3)
    return depth, d @ T


CHANGES = [("NaN patch 10x10 on the table", table_patch), ("1% of pixels dropped", dropped),
           ("depth noise 1 mm drawn again", renoised),
           ("extrinsic 1 mm / 0.2 deg off", extrinsic_off)]


def best(depth, T):
    sp = plan_scene(scene_from_depth(depth, KINECT_V1, T))
    if not len(sp.grasps):
        return None, None, sp.timing_ms.get("plane", np.nan)
    c = sp.grasps.centers[0]
    owner = sp.objects[int(sp.grasp_objects[0])].centroid
    return c, owner, sp.timing_ms.get("plane", np.nan)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10)
    args = ap.parse_args()
    data = frames(args.frames)
    best(data[0][0], data[0][1])          # warm-up
    base = [best(depth, T) for depth, T, _ in data]
    print(f"{args.frames} frames of 5 objects, the scene's grasps[0] under small changes:")
    print(f"  {'change':32s} {'other object':>12s} {'moved median':>13s} {'max':>8s} "
          f"{'plane ms':>9s} (unchanged {np.nanmedian([b[2] for b in base]):.1f})")
    for label, change in CHANGES:
        rng = np.random.default_rng(34)
        other, moves, plane_ms = 0, [], []
        for (depth, T, _), (c0, o0, _) in zip(data, base):
            c, o, ms = best(*change(depth, T, rng))
            plane_ms.append(ms)
            if c0 is None or c is None:
                other += (c0 is None) != (c is None)
                continue
            if np.linalg.norm(o - o0) > 0.02:      # the best grasp's object is another one
                other += 1
            else:
                moves.append(np.linalg.norm(c - c0))
        med = f"{1000 * np.median(moves):.1f} mm" if moves else "-"
        top = f"{1000 * np.max(moves):.1f} mm" if moves else "-"
        print(f"  {label:32s} {other:>6d} of {len(data):<3d} {med:>13s} {top:>8s} "
              f"{np.nanmedian(plane_ms):9.1f}")


if __name__ == "__main__":
    main()
