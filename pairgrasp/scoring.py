"""The paper's pair scores: normal angle A (eqs. 4-8), centroid distance B (eqs. 9-13),
combined C (eqs. 14-15), and ranking by one of three strategies.

Scores are on the paper's 0-100 scale; angles are radians; distances metres.

The bulk of the work (one pass over every candidate pair) runs in a compiled kernel on both
cores; the per-pair values that only the returned grasps need (theta_i and theta_j separately) are
recomputed for those few pairs by :func:`pair_angles`, a plain numpy transcription of eqs. 4-6.
"""
from __future__ import annotations

from dataclasses import dataclass

from ._numba import numba
import numpy as np

HALF_PI = np.pi / 2


# ---------------------------------------------------------------------------- single equations
def pair_angles(p_i: np.ndarray, p_j: np.ndarray, n_i: np.ndarray, n_j: np.ndarray):
    """theta_i, theta_j (eqs. 4-6): the acute angles between each normal and the line PiPj.

    p_i, p_j, n_i, n_j : (..., 3) float64. Returns two (...,) arrays in [0, pi/2], radians.
    """
    v = p_j - p_i  # eq. 1
    w = np.linalg.norm(v, axis=-1)  # eq. 2
    cos_i = np.abs(np.sum(n_i * v, axis=-1)) / (np.linalg.norm(n_i, axis=-1) * w)  # eq. 4
    cos_j = np.abs(np.sum(n_j * v, axis=-1)) / (np.linalg.norm(n_j, axis=-1) * w)
    return np.arccos(np.clip(cos_i, 0.0, 1.0)), np.arccos(np.clip(cos_j, 0.0, 1.0))  # eqs. 5-6


def angle_score(theta: np.ndarray) -> np.ndarray:
    """A = 100 (1 - theta / pi) with theta = theta_i + theta_j (eqs. 7-8)."""
    return 100.0 * (1.0 - np.asarray(theta) / np.pi)


def centroid_line_distance(centroid: np.ndarray, p_i: np.ndarray, p_j: np.ndarray) -> np.ndarray:
    """d = |(O - Pi) x (O - Pj)| / |Pj - Pi| (eq. 10): the distance from O to the line PiPj, metres."""
    cross = np.cross(centroid - p_i, centroid - p_j)
    return np.linalg.norm(cross, axis=-1) / np.linalg.norm(p_j - p_i, axis=-1)


def centroid_score(d: np.ndarray, d_max: float) -> np.ndarray:
    """B = 100 (1 - d / D) (eq. 12), D the largest d over the candidates. D = 0 (every candidate
    line through the centroid) gives B = 100 for all."""
    d = np.asarray(d, dtype=np.float64)
    if d_max <= 0:
        return np.full_like(d, 100.0)
    return 100.0 * (1.0 - d / d_max)


def combined_score(a: np.ndarray, b: np.ndarray, *, weight_angle: float = 0.75,
                   weight_centroid: float = 0.25) -> np.ndarray:
    """C = w_A A + w_B B (eq. 14); the paper's weights are 0.75 and 0.25."""
    return weight_angle * np.asarray(a) + weight_centroid * np.asarray(b)


# ---------------------------------------------------------------------------- all candidates
@dataclass(frozen=True)
class PairScores:
    """Scores of every candidate pair, aligned with ``pairs``.

    pairs : (m, 2) int64 indices into the boundary points.
    theta : (m,) float64, radians, theta_i + theta_j (eq. 7).
    theta_max : (m,) float64, radians, max(theta_i, theta_j): the worse contact's angle.
    d : (m,) float64, metres, distance from the centroid to the pair's line (eq. 10).
    d_max : float, metres, D = max(d) (0 when there are no pairs).
    """

    pairs: np.ndarray
    theta: np.ndarray
    theta_max: np.ndarray
    d: np.ndarray
    d_max: float

    def __len__(self) -> int:
        return len(self.pairs)

    @property
    def score_angle(self) -> np.ndarray:
        return angle_score(self.theta)

    @property
    def score_centroid(self) -> np.ndarray:
        return centroid_score(self.d, self.d_max)


def score_pairs(points: np.ndarray, normals: np.ndarray, centroid: np.ndarray,
                pairs: np.ndarray) -> PairScores:
    """theta and d for every pair (eqs. 4-10) in one compiled pass.

    points, normals : (n, 3) float64 (boundary points, metres; unit normals), centroid : (3,).
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    normals = np.ascontiguousarray(normals, dtype=np.float64)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    centroid = np.ascontiguousarray(centroid, dtype=np.float64)
    m = len(pairs)
    theta = np.empty(m)
    theta_max = np.empty(m)
    d = np.empty(m)
    if m:
        _theta_and_distance(points, normals, centroid, np.ascontiguousarray(pairs), theta,
                            theta_max, d)
    return PairScores(pairs=pairs, theta=theta, theta_max=theta_max, d=d,
                      d_max=float(d.max()) if m else 0.0)


@numba.njit(cache=True, parallel=True, fastmath=False)
def _theta_and_distance(p, nrm, o, pairs, theta_out, theta_max_out, d_out):
    for k in numba.prange(pairs.shape[0]):
        i = pairs[k, 0]
        j = pairs[k, 1]
        vx = p[j, 0] - p[i, 0]
        vy = p[j, 1] - p[i, 1]
        vz = p[j, 2] - p[i, 2]
        w = np.sqrt(vx * vx + vy * vy + vz * vz)
        ux = vx / w
        uy = vy / w
        uz = vz / w
        ci = min(abs(nrm[i, 0] * ux + nrm[i, 1] * uy + nrm[i, 2] * uz), 1.0)
        cj = min(abs(nrm[j, 0] * ux + nrm[j, 1] * uy + nrm[j, 2] * uz), 1.0)
        ti = np.arccos(ci)
        tj = np.arccos(cj)
        theta_out[k] = ti + tj
        theta_max_out[k] = max(ti, tj)
        # |(O - Pi) x (O - Pj)| / |PiPj| == |(O - Pi) x u| with u the unit PiPj
        ax = o[0] - p[i, 0]
        ay = o[1] - p[i, 1]
        az = o[2] - p[i, 2]
        cx = ay * uz - az * uy
        cy = az * ux - ax * uz
        cz = ax * uy - ay * ux
        d_out[k] = np.sqrt(cx * cx + cy * cy + cz * cz)


def strategy_score(scores: PairScores, strategy: str, *, weight_angle: float = 0.75,
                   weight_centroid: float = 0.25) -> np.ndarray:
    """The ranking score of every pair: C (combined), A (angle) or B (centroid), 0-100."""
    if strategy == "angle":
        return scores.score_angle
    if strategy == "centroid":
        return scores.score_centroid
    return combined_score(scores.score_angle, scores.score_centroid, weight_angle=weight_angle,
                          weight_centroid=weight_centroid)


def top_k(score: np.ndarray, pairs: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k best pairs, best first; ties broken by (i, j) so the order is stable.
    Pairs scored -inf (infeasible) are never returned."""
    feasible = np.isfinite(score)
    if not feasible.all():
        keep = np.flatnonzero(feasible)
        return keep[top_k(score[keep], pairs[keep], k)]
    m = len(score)
    if m == 0:
        return np.empty(0, dtype=np.int64)
    k = min(k, m)
    if k < m:
        cand = np.argpartition(-score, k - 1)[:k]
        # include every pair tied with the k-th so the tie-break is global, not partition-dependent
        kth = score[cand].min()
        cand = np.flatnonzero(score >= kth)
    else:
        cand = np.arange(m)
    order = np.lexsort((pairs[cand, 1], pairs[cand, 0], -score[cand]))
    return cand[order[:k]]
