"""The paper's pair scores: normal angle A (eqs. 4-8), centroid distance B (eqs. 9-13),
combined C (eqs. 14-15), and ranking by one of three strategies.

Scores are on the paper's 0-100 scale; angles are radians; distances metres.

The bulk of the work (one pass over every candidate pair) runs in a compiled kernel on both
cores. There, arccos is evaluated by the polynomial of Abramowitz & Stegun 4.4.46
(|error| <= 3e-8 rad), which the compiler can inline and vectorise, instead of the libm call
that would take most of the time. The ranking stays exact: every pair whose fast score is within a
safe margin of the k-th best is re-scored with numpy's exact arccos (:func:`pair_angles`), and the
final order and every reported number come from the exact values.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .._common import dot3, norm3, plane_basis
from ..kernels import kernel
from .pairs import PairBlocks, _admissible

HALF_PI = np.pi / 2


# ---------------------------------------------------------------------------- single equations
def pair_angles(p_i: np.ndarray, p_j: np.ndarray, n_i: np.ndarray, n_j: np.ndarray):
    """theta_i, theta_j (eqs. 4-6): the acute angles between each normal and the line PiPj.

    p_i, p_j, n_i, n_j : (..., 3) float64. Returns two (...,) arrays in [0, pi/2], radians.
    """
    v = p_j - p_i  # eq. 1
    w = norm3(v)  # eq. 2
    cos_i = np.abs(dot3(n_i, v)) / (norm3(n_i) * w)  # eq. 4
    cos_j = np.abs(dot3(n_j, v)) / (norm3(n_j) * w)
    return np.arccos(np.clip(cos_i, 0.0, 1.0)), np.arccos(np.clip(cos_j, 0.0, 1.0))  # eqs. 5-6


def opposed(p_i: np.ndarray, p_j: np.ndarray, n_i: np.ndarray, n_j: np.ndarray) -> np.ndarray:
    """Whether outward normals oppose along the line: n_i points away from Pj, n_j away from Pi."""
    v = p_j - p_i
    return (dot3(n_i, v) < 0) & (dot3(n_j, v) > 0)


def angle_score(theta: np.ndarray) -> np.ndarray:
    """A = 100 (1 - theta / pi) with theta = theta_i + theta_j (eqs. 7-8)."""
    return 100.0 * (1.0 - np.asarray(theta) / np.pi)


def centroid_score(d: np.ndarray, d_max: float) -> np.ndarray:
    """B = 100 (1 - d / D) (eq. 12), D the largest d over the candidates. D = 0 (every candidate
    line through the centroid) gives B = 100 for all. (A D smaller than some d, as the hold
    strategy's fixed scale, gives B = 0 beyond it.)"""
    d = np.asarray(d, dtype=np.float64)
    if d_max <= 0:
        return np.full_like(d, 100.0)
    return 100.0 * np.maximum(0.0, 1.0 - d / d_max)


def combined_score(a: np.ndarray, b: np.ndarray, *, weight_angle: float = 0.75,
                   weight_centroid: float = 0.25) -> np.ndarray:
    """C = w_A A + w_B B (eq. 14); the paper's weights are 0.75 and 0.25."""
    return weight_angle * np.asarray(a) + weight_centroid * np.asarray(b)


# ---------------------------------------------------------------------------- all candidates
@dataclass(frozen=True)
class PairScores:
    """Scores of every candidate pair, aligned with ``pairs``.

    pairs : (m, 2) int32 indices into the boundary points, i < j.
    theta : (m,) float64, radians, theta_i + theta_j (eq. 7), to within 6e-8 rad (see above).
    theta_max : (m,) float32, radians, max(theta_i, theta_j): the worse contact's angle; +inf
        where the outward normals do not oppose along the line (n_i . PiPj >= 0 or
        n_j . PiPj <= 0): two fingers pushing the same way cannot squeeze the object.
    d : (m,) float64, metres, distance from the centroid to the pair's line (eq. 10); for the
        hold strategy's ranking, each pair's lever arm (:func:`lever_arms`).
    d_scale : metres, a fixed D in eq. 12 (B = 0 from d = d_scale on), or None: D = max(d).
    """

    pairs: np.ndarray
    theta: np.ndarray
    theta_max: np.ndarray
    d: np.ndarray
    d_scale: float | None = None

    def __len__(self) -> int:
        return len(self.pairs)

    @functools.cached_property
    def d_max(self) -> float:
        """Metres, D = max(d) over these pairs (0 when there are none), or d_scale."""
        if self.d_scale is not None:
            return float(self.d_scale)
        return float(self.d.max()) if len(self.d) else 0.0

    def with_distances(self, d: np.ndarray, d_scale: float) -> "PairScores":
        """The same pairs and angles with another distance per pair, on a fixed scale."""
        return PairScores(pairs=self.pairs, theta=self.theta, theta_max=self.theta_max, d=d,
                          d_scale=d_scale)

    def subset(self, keep: np.ndarray) -> "PairScores":
        """The pairs where ``keep`` (m,) bool holds, with D over them."""
        return PairScores(pairs=self.pairs[keep], theta=self.theta[keep],
                          theta_max=self.theta_max[keep], d=self.d[keep])

    @staticmethod
    def concatenate(parts: list["PairScores"], starts: list[int]) -> "PairScores":
        """One PairScores of ``parts``, each scored on its own slice of the boundary points
        (starting at ``starts``): its pair indices shifted by its start, D over them all."""
        if len(parts) == 1 and starts[0] == 0:
            return parts[0]
        return PairScores(pairs=np.concatenate([p.pairs + np.int32(s)
                                                for p, s in zip(parts, starts)]),
                          theta=np.concatenate([p.theta for p in parts]),
                          theta_max=np.concatenate([p.theta_max for p in parts]),
                          d=np.concatenate([p.d for p in parts]))

    @functools.cached_property
    def exact_angles(self) -> dict:
        """best_pairs_exact's memory of the pairs it scored (for one outline's points and
        normals): theta_i, theta_j (m,), whether the normals oppose (m,) and which are known."""
        m = len(self.pairs)
        return {"points": None, "normals": None, "theta_i": np.empty(m), "theta_j": np.empty(m),
                "opposed": np.zeros(m, dtype=bool), "known": np.zeros(m, dtype=bool)}

    @property
    def score_angle(self) -> np.ndarray:
        return angle_score(self.theta)

    @property
    def score_centroid(self) -> np.ndarray:
        return centroid_score(self.d, self.d_max)


# Abramowitz & Stegun 4.4.46: arccos(x) = sqrt(1 - x) * sum(a_k x^k) on [0, 1]; |error| <= 2.2e-8
# (the table says 2e-8; at x = 0 it is 2.2e-8), so 3e-8 is used as the bound.
ACOS_MAX_ERROR = 3e-8
SCORE_TOL = 1e-9          # score units: rounding in the fast pass's sums
_A0, _A1, _A2, _A3 = 1.5707963050, -0.2145988016, 0.0889789874, -0.0501743046
_A4, _A5, _A6, _A7 = 0.0308918810, -0.0170881256, 0.0066700901, -0.0012624911


@kernel(inline="always")
def _acos01(x):
    poly = _A0 + x * (_A1 + x * (_A2 + x * (_A3 + x * (_A4 + x * (_A5 + x * (_A6 + x * _A7))))))
    return np.sqrt(1.0 - x) * poly


def score_candidates(points: np.ndarray, normals: np.ndarray, centroid: np.ndarray,
                     blocks: PairBlocks) -> PairScores:
    """Write out and score every admissible pair of a k-d tree radius query in one compiled pass.

    points, normals : (n, 3) float64, the boundary points (metres) and their normals; centroid :
    (3,); blocks : the :func:`pairgrasp.pairs.pair_blocks` result for these points.
    """
    m = blocks.count
    pairs = np.empty((m, 2), dtype=np.int32)
    theta = np.empty(m)
    theta_max = np.empty(m, dtype=np.float32)
    d = np.empty(m)
    if m:
        nrm = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        _fill_and_score(blocks.ordered, np.ascontiguousarray(nrm[blocks.perm]), blocks.perm,
                        np.ascontiguousarray(centroid, dtype=np.float64), blocks.blocks,
                        blocks.offsets, blocks.r2, blocks.min2, pairs, theta, theta_max, d)
    return PairScores(pairs=pairs, theta=theta, theta_max=theta_max, d=d)


@kernel("void", "float64[:, ::1]", "float64[:, ::1]", "int64[::1]", "float64[::1]",
        "int64[:, ::1]", "int64[::1]", "float64", "float64", "int32[:, ::1]", "float64[::1]",
        "float32[::1]", "float64[::1]", fastmath={"contract", "arcp"})
def _fill_and_score(p, nrm, perm, o, blocks, offsets, r2, min2, pairs, theta, theta_max, d_out):
    for b in range(blocks.shape[0]):
        sa, ea, sb, eb, same = blocks[b, 0], blocks[b, 1], blocks[b, 2], blocks[b, 3], blocks[b, 4]
        k = offsets[b]
        for i in range(sa, ea):
            j0 = i + 1 if same else sb
            for j in range(j0, eb):
                if not _admissible(p, i, j, r2, min2):
                    continue
                a, c = perm[i], perm[j]
                if a > c:
                    a, c = c, a
                pairs[k, 0] = a
                pairs[k, 1] = c
                _score_one(p, nrm, o, i, j, k, theta, theta_max, d_out)
                k += 1


@kernel(inline="always")
def _score_one(p, nrm, o, i, j, k, theta_out, theta_max_out, d_out):
    """theta_i + theta_j, max(theta_i, theta_j) and d of the pair (i, j) into slot k."""
    vx = p[j, 0] - p[i, 0]
    vy = p[j, 1] - p[i, 1]
    vz = p[j, 2] - p[i, 2]
    inv_w = 1.0 / np.sqrt(vx * vx + vy * vy + vz * vz)
    ux = vx * inv_w
    uy = vy * inv_w
    uz = vz * inv_w
    si = nrm[i, 0] * ux + nrm[i, 1] * uy + nrm[i, 2] * uz
    sj = nrm[j, 0] * ux + nrm[j, 1] * uy + nrm[j, 2] * uz
    ti = _acos01(min(abs(si), 1.0))
    tj = _acos01(min(abs(sj), 1.0))
    theta_out[k] = ti + tj
    theta_max_out[k] = max(ti, tj) if (si < 0.0 and sj > 0.0) else np.inf
    # |(O - Pi) x (O - Pj)| / |PiPj| == |(O - Pi) x u| with u the unit PiPj
    ax = o[0] - p[i, 0]
    ay = o[1] - p[i, 1]
    az = o[2] - p[i, 2]
    cx = ay * uz - az * uy
    cy = az * ux - ax * uz
    cz = ax * uy - ay * ux
    d_out[k] = np.sqrt(cx * cx + cy * cy + cz * cz)


@dataclass(frozen=True)
class RankRule:
    """How best_pairs ranks: the weights of C = w_A A + w_B B (strategies combined and hold) and
    the largest admissible contact angle (rad)."""

    weight_angle: float = 0.75
    weight_centroid: float = 0.25
    max_contact_angle: float = np.pi / 2

    def weights(self, strategy: str) -> tuple[float, float]:
        """(w_A, w_B) of the strategy's score."""
        return {"angle": (1.0, 0.0), "centroid": (0.0, 1.0)
                }.get(strategy, (self.weight_angle, self.weight_centroid))


def lever_arms(points: np.ndarray, pairs: np.ndarray, centres: np.ndarray,
               normal: np.ndarray) -> np.ndarray:
    """(m,) metres: each pair's lever arm, the distance in the outline plane (unit ``normal``)
    from its midpoint (the grasp centre, seen along the approach) to the farthest of the
    ``centres`` of mass (k, 3) it may have to hold. Gravity turns a held object about the grasp
    centre with this arm: along the pads' width the pads resist it by friction over their patch,
    along the closing line by the pressure across their length; either resists a few
    centimetres of a heavy object's arm (docs/results.md, session 21). One compiled pass over
    the pairs (numpy's gathers and temporaries took 1.5 ms on 29k pairs, the pass 0.1 ms)."""
    basis = np.column_stack(plane_basis(np.asarray(normal, dtype=np.float64)))    # (3, 2)
    flat = np.ascontiguousarray(points @ basis)
    c = np.ascontiguousarray(np.asarray(centres, dtype=np.float64).reshape(-1, 3) @ basis)
    arm = np.zeros(len(pairs))
    if len(pairs) and len(c):
        _lever_arms(flat, np.ascontiguousarray(pairs, dtype=np.int32), c, arm)
    return arm


@kernel("void", "float64[:, ::1]", "int32[:, ::1]", "float64[:, ::1]", "float64[::1]")
def _lever_arms(flat, pairs, centres, arm):
    """arm[k] = the largest in-plane distance from pair k's midpoint to one of ``centres``."""
    for k in range(pairs.shape[0]):
        mx = 0.5 * (flat[pairs[k, 0], 0] + flat[pairs[k, 1], 0])
        my = 0.5 * (flat[pairs[k, 0], 1] + flat[pairs[k, 1], 1])
        best = 0.0
        for c in range(centres.shape[0]):
            dx = mx - centres[c, 0]
            dy = my - centres[c, 1]
            d = np.sqrt(dx * dx + dy * dy)      # (libm's hypot is six times slower)
            if d > best:
                best = d
        arm[k] = best


def best_pairs(scores: PairScores, points: np.ndarray, normals: np.ndarray, centroid: np.ndarray,
               strategy: str, k: int, rule: RankRule | None = None):
    """The k best feasible pairs under ``strategy``, exactly ranked (``rule``: RankRule).

    A pair is feasible when its outward normals oppose and theta_max <= max_contact_angle.
    Returns (index into the candidates (k,) int64, exact theta_i (k,), exact theta_j (k,), exact
    ranking score (k,)), best first.

    Strategy "hold" (beyond the paper) ranks by C with the ``scores``' distances: the caller
    gives the pairs' lever arms on a fixed scale (:func:`lever_arms`, PairScores.with_distances),
    so that B is 100 at the centre of mass and 0 from scoring.arm_scale on.
    """
    rule = rule or RankRule()
    max_contact_angle = rule.max_contact_angle
    w_a, w_b = rule.weights(strategy)
    m = len(scores)
    empty = np.empty(0, dtype=np.int64), np.empty(0), np.empty(0), np.empty(0)
    if m == 0 or k <= 0:
        return empty
    inv_d = 1.0 / scores.d_max if scores.d_max > 0 else 0.0
    args = (scores.theta, scores.theta_max, scores.d, inv_d, w_a, w_b, max_contact_angle)
    # one serial pass (a parallel one was slower at every size up to 1e6 pairs on 2 cores: its
    # launch alone costs 0.4 ms)
    fast = _fast_scores(*args)
    # the k-th best among the pairs not infeasible (-inf): most of an object's pairs are, and
    # numpy's partition slows twentyfold on that many equal values
    ranked = fast[fast != -np.inf]
    n = len(ranked)
    kth = np.partition(ranked, n - k)[n - k] if k <= n else -np.inf
    if not np.isfinite(kth):  # fewer than k feasible pairs: take them all
        kth = -np.finfo(np.float64).max
    # every pair that could be in the exact top k: fast scores err by <= 100 w_a 2 ACOS_MAX_ERROR / pi
    margin = 10.0 * (100.0 * w_a * 2.0 * ACOS_MAX_ERROR / np.pi) + SCORE_TOL
    cand = np.flatnonzero(fast >= kth - margin)
    if len(cand) == 0:
        return empty
    exact_rule = RankRule(w_a, w_b, max_contact_angle)
    best = best_pairs_exact(scores, points, normals, cand, k, exact_rule)
    if len(best[0]) < k:
        # the exact angles may have pushed pairs at the feasibility limit out: rank every pair
        # that the fast pass found feasible
        everything = np.flatnonzero(fast >= -np.finfo(np.float64).max)
        if len(everything) > len(cand):
            return best_pairs_exact(scores, points, normals, everything, k, exact_rule)
    return best


def best_pairs_exact(scores: PairScores, points, normals, cand, k: int, rule: RankRule):
    """Exact scores of the candidates ``cand`` and the k best feasible ones (see best_pairs; the
    rule's weights and contact angle)."""
    w_a, w_b, max_contact_angle = rule.weight_angle, rule.weight_centroid, rule.max_contact_angle
    pi_, pj_ = scores.pairs[cand, 0], scores.pairs[cand, 1]
    memo = scores.exact_angles          # the pairs scored before (each pair's own numbers)
    if memo["points"] is not points or memo["normals"] is not normals:
        memo.update(points=points, normals=normals)
        memo["known"][:] = False
    new = cand[~memo["known"][cand]]
    if len(new):
        ni, nj = scores.pairs[new, 0], scores.pairs[new, 1]
        memo["theta_i"][new], memo["theta_j"][new] = pair_angles(points[ni], points[nj],
                                                                 normals[ni], normals[nj])
        memo["opposed"][new] = opposed(points[ni], points[nj], normals[ni], normals[nj])
        memo["known"][new] = True
    th_i, th_j = memo["theta_i"][cand], memo["theta_j"][cand]
    feasible = (np.maximum(th_i, th_j) <= max_contact_angle) & memo["opposed"][cand]
    exact = combined_score(angle_score(th_i + th_j),
                           centroid_score(scores.d[cand], scores.d_max),
                           weight_angle=w_a, weight_centroid=w_b)
    cand, th_i, th_j, exact = cand[feasible], th_i[feasible], th_j[feasible], exact[feasible]
    order = np.lexsort((pj_[feasible], pi_[feasible], -exact))[:k]
    return cand[order], th_i[order], th_j[order], exact[order]


@kernel(inline="always")
def _fast_score(theta, theta_max, d, inv_d, w_a, w_b, max_angle, t):
    if theta_max[t] > max_angle:
        return -np.inf
    return w_a * (100.0 * (1.0 - theta[t] / np.pi)) + w_b * (100.0 * max(0.0, 1.0 - d[t] * inv_d))


@kernel("float64[::1]", "float64[::1]", "float32[::1]", "float64[::1]", "float64", "float64",
        "float64", "float64")
def _fast_scores(theta, theta_max, d, inv_d, w_a, w_b, max_angle):
    """(n,) every pair's fast score (-inf: infeasible), serially."""
    out = np.empty(theta.shape[0])
    for t in range(theta.shape[0]):
        out[t] = _fast_score(theta, theta_max, d, inv_d, w_a, w_b, max_angle, t)
    return out
