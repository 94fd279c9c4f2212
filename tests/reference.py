"""Plain reference implementations the tests compare the fast code with (not used by pairgrasp)."""
import numpy as np

from pairgrasp.method.pairs import pair_blocks
from pairgrasp.method.scoring import PairScores, score_candidates


def brute_force_pairs(points: np.ndarray, max_width: float, *, min_width: float = 0.0) -> np.ndarray:
    """Every pair (i < j) with 0 < |PiPj|, min_width <= |PiPj| <= max_width, by testing all n^2."""
    i, j = np.triu_indices(len(points), k=1)
    v = points[j] - points[i]
    w2 = v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2]
    keep = (w2 > 0) & (w2 <= max_width * max_width) & (w2 >= min_width * min_width)
    return np.stack([i[keep], j[keep]], axis=1).astype(np.int32)


def centroid_line_distance(centroid, p_i, p_j):
    """d = |(O - Pi) x (O - Pj)| / |Pj - Pi| (eq. 10), transcribed."""
    cross = np.cross(centroid - p_i, centroid - p_j)
    return np.linalg.norm(cross, axis=-1) / np.linalg.norm(p_j - p_i, axis=-1)


def top_k(score: np.ndarray, pairs: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k best finite scores, best first, ties broken by (i, j)."""
    keep = np.flatnonzero(np.isfinite(score))
    order = np.lexsort((pairs[keep, 1], pairs[keep, 0], -score[keep]))
    return keep[order[:k]]


def candidate_pairs(points: np.ndarray, max_width: float, *, min_width: float = 0.0) -> np.ndarray:
    """The pairs pairgrasp writes for these points (its k-d tree query and compiled walk)."""
    blocks = pair_blocks(points, max_width, min_width=min_width)
    normals = np.tile([1.0, 0.0, 0.0], (len(points), 1))
    return score_candidates(points, normals, np.zeros(3), blocks).pairs


def kernel_scores(points, normals, centroid, pairs) -> PairScores:
    """pairgrasp's compiled scores of every pair of ``points``, in the order of ``pairs`` (which
    must hold every pair, so that D, the largest d, is the same)."""
    s = score_candidates(points, normals, centroid, pair_blocks(points, 1e3))
    index = {tuple(p): k for k, p in enumerate(s.pairs.tolist())}
    order = np.array([index[(min(a, b), max(a, b))] for a, b in np.asarray(pairs).tolist()])
    assert len(order) == len(s.pairs)
    return PairScores(pairs=s.pairs[order], theta=s.theta[order], theta_max=s.theta_max[order],
                      d=s.d[order])
