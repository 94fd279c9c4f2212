"""Recognition accuracy and speed: single Kinect-like views (0.5-0.8 m, 35-70 degrees,
sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 m, 1% dropped pixels) of the ten built-in models in random
poses, recognised against all ten.

Prints: the right-model rate, and for the right matches the rate with rotation error <= 5 degrees
(modulo each model's symmetries) and centroid error <= 5 mm; recognition time per object
(median) against 10 models; the database build time per model. Also compares, in the same run,
the defaults with no axis hypotheses and with no re-tries.

Run:  python benchmarks/bench_recognition.py [--views 10]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_recognition import single_view  # noqa: E402  (the tests' view generator)

from pairgrasp.recognition import build_database, recognize, rotation_error  # noqa: E402
from pairgrasp.synthetic.models import BUILTIN_MODELS, write_builtin_models  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=10, help="views per model")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        write_builtin_models(d)
        t0 = time.perf_counter()
        models, info = build_database(d, rebuild=True)
        build = info["build_ms_per_model"]
        print(f"database: {len(models)} models built in {1000 * (time.perf_counter() - t0):.0f} ms "
              f"(per model: median {statistics.median(build):.0f} ms, max {max(build):.0f} ms "
              f"incl. the first call's set-up)")
        views = [(name, 1000 + 97 * k + j) for k, name in enumerate(sorted(BUILTIN_MODELS))
                 for j in range(args.views)]
        data = [(name, *single_view(name, seed)) for name, seed in views]
        variants = (("defaults", {}), ("no axis hypotheses", {"axis_hypotheses": False}),
                    ("no re-tries", {"recheck": 0}))
        for label, kwargs in variants:
            right = good = 0
            times, confusions = [], {}
            for name, pts, T, cam in data:
                t = time.perf_counter()
                match, _ = recognize(pts, models, viewpoint=cam[:3, 3], **kwargs)
                times.append(1000 * (time.perf_counter() - t))
                got = match.model.name if match else "none"
                if got != name:
                    confusions[f"{name}->{got}"] = confusions.get(f"{name}->{got}", 0) + 1
                    continue
                right += 1
                er = rotation_error(match.pose[:3, :3], T[:3, :3], BUILTIN_MODELS[name][1])
                et = np.linalg.norm(match.centroid() - (T[:3, :3] @ match.model.centroid + T[:3, 3]))
                good += er <= np.radians(5) and et <= 0.005
            n = len(data)
            print(f"{label}: right model {right}/{n} = {100 * right / n:.1f}%; pose "
                  f"within 5 deg and 5 mm {good}/{right} = {100 * good / max(right, 1):.1f}% of those; "
                  f"time per object median {statistics.median(times):.0f} ms, max {max(times):.0f} ms")
            print("  confusions: " + (", ".join(f"{k} {v}" for k, v in sorted(confusions.items())) or "none"))


if __name__ == "__main__":
    main()
