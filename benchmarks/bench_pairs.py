"""Pair scoring speed: candidate pairs (eqs. 1-2) + scores (eqs. 4-14) + top-k ranking.

For n = 200, 1,000 and 4,000 boundary points on the revolving body's outline, scaled so that about
a third of all pairs fit 0.9u (u = 0.085 m), this times

- pairgrasp: k-d tree radius query, fused with the compiled scoring, + exact ranking
  (``pairs.pair_blocks``, ``scoring.score_candidates``, ``scoring.best_pairs``), as the planner
  runs it;
- naive: a direct numpy transcription of the paper's double loop: every one of the n^2 ordered
  pairs (i != j) evaluated at once, then filtered by width and ranked;

in the same run, and prints candidate pairs per second (median of repeats) and the peak memory
that each allocates above the baseline (tracemalloc: numpy's buffers are traced).

Run:  python benchmarks/bench_pairs.py [--repeats 7]
"""
from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc

import numpy as np

from pairgrasp.method.pairs import pair_blocks
from pairgrasp.method.scoring import best_pairs, score_candidates
from pairgrasp.synthetic.shapes import REVOLVING_BODY_PROFILE, profile_radius

U = 0.085
MAX_WIDTH = 0.9 * U


def outline(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n points evenly spaced along the revolving body's silhouette (x = +-r(z)), with in-plane
    normals, scaled so that about 1/3 of the pairs are <= 0.9u. Returns points, normals, centroid."""
    prof = np.asarray(REVOLVING_BODY_PROFILE)
    z = np.linspace(prof[0, 0], prof[-1, 0], 4000)
    r = profile_radius(prof, z)
    ring = np.concatenate([np.c_[r, z], [[0.0, z[-1]]], np.c_[-r[::-1], z[::-1]], [[0.0, z[0]]]])
    seg = np.linalg.norm(np.diff(ring, axis=0, append=ring[:1]), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n, endpoint=False)
    closed = np.vstack([ring, ring[:1]])
    pts2 = np.c_[np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])]
    tangent = np.roll(pts2, -1, axis=0) - np.roll(pts2, 1, axis=0)
    nrm2 = np.c_[tangent[:, 1], -tangent[:, 0]]
    nrm2 /= np.linalg.norm(nrm2, axis=1, keepdims=True)
    rng = np.random.default_rng(0)
    sub = pts2[rng.choice(n, size=min(n, 600), replace=False)]
    d = np.linalg.norm(sub[:, None] - sub[None], axis=-1)[np.triu_indices(len(sub), 1)]
    pts2 *= MAX_WIDTH / np.quantile(d, 1 / 3)
    pts = np.c_[pts2[:, 0], np.zeros(n), pts2[:, 1]]
    nrm = np.c_[nrm2[:, 0], np.zeros(n), nrm2[:, 1]]
    return pts, nrm, pts.mean(axis=0)


def pairgrasp_scoring(pts, nrm, centroid, k=5):
    scores = score_candidates(pts, nrm, centroid, pair_blocks(pts, MAX_WIDTH))
    best = best_pairs(scores, pts, nrm, centroid, "combined", k)[0]
    return len(scores), scores.pairs[best]


def naive_scoring(pts, nrm, centroid, k=5):
    """The paper's double loop, transcribed directly: all n^2 pairs, then filter."""
    n = len(pts)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    v = pts[None, :, :] - pts[:, None, :]                       # eq. 1, (n, n, 3)
    w = np.linalg.norm(v, axis=-1)                              # eq. 2
    keep = (i < j) & (w > 0) & (w <= MAX_WIDTH)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_i = np.abs(np.einsum("ik,ijk->ij", nrm, v)) / w      # eq. 4
        cos_j = np.abs(np.einsum("jk,ijk->ij", nrm, v)) / w
        theta = np.arccos(np.clip(cos_i, 0, 1)) + np.arccos(np.clip(cos_j, 0, 1))  # eqs. 5-7
        a = 100 * (1 - theta / np.pi)                            # eq. 8
        cross = np.cross((centroid - pts)[:, None, :], (centroid - pts)[None, :, :])
        d = np.linalg.norm(cross, axis=-1) / w                   # eq. 10
    d_max = d[keep].max()
    b = 100 * (1 - d / d_max)                                    # eq. 12
    c = 0.75 * a + 0.25 * b                                      # eq. 14
    ii, jj, cc = i[keep], j[keep], c[keep]
    order = np.lexsort((jj, ii, -cc))[:k]
    return int(keep.sum()), np.stack([ii[order], jj[order]], axis=1)


def measure(fn, args, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn(*args)
        times.append(time.perf_counter() - t0)
    tracemalloc.start()
    fn(*args)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return out, statistics.median(times), peak


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--sizes", default="200,1000,4000")
    args = ap.parse_args()
    pairgrasp_scoring(*outline(200))  # compile / load the kernels
    print(f"{'n':>6} {'pairs':>10} {'fit':>6}  {'variant':<10} {'median ms':>10} "
          f"{'Mpairs/s':>9} {'peak MB':>8}  same top-5")
    for n in (int(s) for s in args.sizes.split(",")):
        data = outline(n)
        (m, best), t, peak = measure(pairgrasp_scoring, data, args.repeats)
        (m2, best2), t2, peak2 = measure(naive_scoring, data, max(1, min(args.repeats, 3)))
        same = m == m2 and np.array_equal(best, best2)
        frac = m / (n * (n - 1) / 2)
        for name, tt, pk in (("pairgrasp", t, peak), ("naive", t2, peak2)):
            print(f"{n:>6} {m:>10} {frac:>6.1%}  {name:<10} {1000 * tt:>10.2f} {m / tt / 1e6:>9.1f} "
                  f"{pk / 2**20:>8.1f}  {'yes' if same else 'NO'}")
    print(f"speed-up at n = {n}: {t2 / t:.1f}x")


if __name__ == "__main__":
    main()
