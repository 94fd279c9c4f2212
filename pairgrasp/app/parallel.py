"""Many independent jobs (frames of a batch, trials or rounds of a benchmark) over local worker
processes or a Ray cluster, with a progress bar.

``map_jobs(fn, jobs, workers=N)`` runs ``fn`` (a module-level function: it is sent to other
processes by name) on every job in N spawned processes (N = 1: in this process); with
``ray=ADDRESS`` on a Ray cluster instead: ``""`` starts (or joins, given RAY_ADDRESS) a local
Ray instance, ``"auto"`` joins the cluster this machine belongs to, ``"ray://HEAD:10001"``
connects through Ray Client. Every node needs pairgrasp installed. Results come back in the
jobs' order. Ray is an optional extra (``pip install "pairgrasp[cluster]"``), imported only here
and only when asked for.
"""
from __future__ import annotations

import sys
import time
from collections import deque
from dataclasses import dataclass
from itertools import islice

from ..errors import InvalidParameter


def progress_bar(on: bool, k: int, n: int, t0: float, unit: str = "trials") -> None:
    """A progress bar on stderr: redrawn in place on a terminal, a line per 10% elsewhere."""
    if not on or n == 0:
        return
    tty = sys.stderr.isatty()
    if not tty and k != n and (10 * k) // n == (10 * (k - 1)) // n:
        return
    width = 30
    filled = int(width * k / n)
    eta = (time.perf_counter() - t0) / k * (n - k)
    print(f"{chr(13) if tty else ''}[{'#' * filled}{'.' * (width - filled)}] {k}/{n} {unit}, "
          f"{eta:.0f} s left ", end="" if tty else "\n", file=sys.stderr, flush=True)


@dataclass(frozen=True)
class Spread:
    """How a run's jobs are spread: local worker processes, or a Ray cluster (``ray``: its
    address, "" to start or join a local one, None for none), with a progress bar or not."""

    workers: int = 1
    ray: str | None = None
    progress: bool = True


QUIET = Spread(progress=False)      # one process, no progress bar (tests, library use)


def map_jobs(fn, jobs: list, *, workers: int = 1, ray: str | None = None, progress: bool = False,
             unit: str = "jobs", chunksize: int = 1):
    """Yield ``fn(job)`` for every job, in order (see the module docstring)."""
    if workers < 1:
        raise InvalidParameter(f"workers must be at least 1, got {workers}")
    t0 = time.perf_counter()
    if ray is not None:
        results = _ray_map(fn, jobs, ray)
    elif workers > 1 and len(jobs) > 1:
        results = _pool_map(fn, jobs, workers, chunksize)
    else:
        results = map(fn, jobs)
    for k, result in enumerate(results):
        yield result
        progress_bar(progress, k + 1, len(jobs), t0, unit)
    if progress and jobs and sys.stderr.isatty():
        print(file=sys.stderr)          # the bar redrawn in place: end its line


def _pool_map(fn, jobs, workers, chunksize):
    from multiprocessing import get_context

    with get_context("spawn").Pool(min(workers, len(jobs))) as pool:
        yield from pool.imap(fn, jobs, chunksize=chunksize)


def _ray_map(fn, jobs, address: str):
    try:
        import ray
    except ImportError:
        raise InvalidParameter('--ray needs Ray: pip install "pairgrasp[cluster]"') from None
    if not ray.is_initialized():
        try:
            ray.init(address=address or None, include_dashboard=False, log_to_driver=False,
                     configure_logging=False)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise InvalidParameter(f"--ray {address or '(local)'}: cannot start or reach Ray: "
                                   f"{exc}".splitlines()[0]) from None
    remote = ray.remote(fn)
    # a bounded number of tasks in flight: a dataset of 100,000 frames is not submitted at once
    window = max(8, 4 * int(ray.cluster_resources().get("CPU", 1)))
    it = iter(jobs)
    pending = deque(remote.remote(job) for job in islice(it, window))
    while pending:
        result = ray.get(pending.popleft())
        pending.extend(remote.remote(job) for job in islice(it, 1))
        yield result
