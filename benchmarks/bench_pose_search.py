"""The compiled pose search (reach/collision.py ``_search_first``) timed on the searches of real
pile frames, and a variant of it held against it in the same process.

The searches that planning N 5-object pile frames (benchmarks/bench_clutter.py's first views)
makes are recorded with their arguments, then replayed. With ``--variant FILE`` (an edited copy
of reach/collision.py) both versions are compiled by numba's JIT, every recorded search must get
the same answer from both, and the two are replayed in turn (which goes first alternating),
CPU time per replay of all the searches: the ratio of the medians is the figure.

Run:  python benchmarks/bench_pose_search.py [--frames 4] [--rounds 12] [--variant my_collision.py]
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def record(n_frames: int) -> list:
    """The arguments of every _search_first call planning ``n_frames`` pile frames makes."""
    from bench_clutter import frames

    import pairgrasp.reach.collision as collision
    from pairgrasp.perception.camera import KINECT_V1
    from pairgrasp.perception.scene_input import scene_from_depth
    from pairgrasp.scene import plan_scene

    calls, search = [], collision._search_first

    def recording(*args):
        calls.append([a.copy() if hasattr(a, "copy") else a for a in args])
        return search(*args)

    collision._search_first = recording
    try:
        for depth, T, _ in frames(n_frames):
            plan_scene(scene_from_depth(depth, KINECT_V1, T))
    finally:
        collision._search_first = search
    return calls


def jit_module(path: str, name: str):
    """``path`` (a copy of reach/collision.py) as module ``name`` with its kernels compiled by
    numba's JIT (the installed package's kernels are JIT-compiled too: PAIRGRASP_KERNELS=jit)."""
    import numba

    from pairgrasp import kernels

    spec = importlib.util.spec_from_file_location(f"pairgrasp.reach.{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    for attr, value in list(vars(module).items()):
        if isinstance(value, kernels.Kernel):
            setattr(module, attr, numba.njit(**value.options)(value.py_func))
    return module


def replay(search, calls) -> float:
    """CPU ms of replaying every recorded search."""
    t = time.process_time()
    for args in calls:
        search(*args)
    return 1000 * (time.process_time() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--variant", help="an edited copy of pairgrasp/reach/collision.py")
    args = ap.parse_args()
    if args.variant:
        os.environ["PAIRGRASP_KERNELS"] = "jit"     # both versions compiled the same way
    calls = record(args.frames)
    import pairgrasp.reach.collision as collision

    versions = {"current": collision._search_first}
    if args.variant:
        versions["variant"] = jit_module(args.variant, "collision_variant")._search_first
    answers = {label: [tuple(f(*a)) for a in calls] for label, f in versions.items()}
    if args.variant and answers["current"] != answers["variant"]:
        n = sum(a != b for a, b in zip(answers["current"], answers["variant"]))
        raise SystemExit(f"bench_pose_search: the variant answers {n} of {len(calls)} searches "
                         "differently")
    times: dict = {label: [] for label in versions}
    labels = list(versions)
    for k in range(args.rounds):
        for label in (labels if k % 2 == 0 else labels[::-1]):
            times[label].append(replay(versions[label], calls))
    print(f"{len(calls)} searches of {args.frames} pile frames, {args.rounds} replays each "
          f"(kernels {'JIT' if args.variant else 'as installed'})")
    for label, ms in times.items():
        print(f"{label:<8} CPU ms per replay: median {statistics.median(ms):.2f}, "
              f"lowest {min(ms):.2f}")
    if args.variant:
        ratio = statistics.median(times["variant"]) / statistics.median(times["current"])
        print(f"variant / current: {ratio:.3f}")


if __name__ == "__main__":
    main()
