"""Candidate pairs (eqs. 1-2) by the k-d tree equal the brute-force all-pairs set."""
import numpy as np
import pytest

from reference import brute_force_pairs, candidate_pairs


def _as_set(pairs):
    return set(map(tuple, pairs.tolist()))


@pytest.mark.parametrize("seed,n,r", [(0, 50, 0.02), (1, 400, 0.05), (2, 1500, 0.03), (3, 900, 1.0),
                                      (4, 700, 0.0001)])
def test_candidate_pairs_equal_brute_force(seed, n, r):
    rng = np.random.default_rng(seed)
    pts = rng.random((n, 3)) * np.array([0.1, 0.2, 0.05])
    got = candidate_pairs(pts, r)
    want = brute_force_pairs(pts, r)
    assert len(got) == len(want)
    assert _as_set(got) == _as_set(want)
    assert np.all(got[:, 0] < got[:, 1])


def test_min_width_and_duplicates():
    rng = np.random.default_rng(7)
    pts = rng.random((300, 3)) * 0.1
    pts = np.vstack([pts, pts[:20]])          # exact duplicates: zero-length pairs
    got = candidate_pairs(pts, 0.04, min_width=0.01)
    w = np.linalg.norm(pts[got[:, 1]] - pts[got[:, 0]], axis=1)
    assert np.all(w > 0) and np.all(w >= 0.01) and np.all(w <= 0.04)
    assert _as_set(got) == _as_set(brute_force_pairs(pts, 0.04, min_width=0.01))


def test_outline_like_points_and_determinism():
    t = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    pts = np.c_[0.04 * np.cos(t), 0.09 * np.sin(t), np.zeros_like(t)]
    a = candidate_pairs(pts, 0.06)
    b = candidate_pairs(pts.copy(), 0.06)
    assert np.array_equal(a, b)
    assert _as_set(a) == _as_set(brute_force_pairs(pts, 0.06))


def test_degenerate_sizes():
    assert candidate_pairs(np.zeros((0, 3)), 0.1).shape == (0, 2)
    assert candidate_pairs(np.zeros((1, 3)), 0.1).shape == (0, 2)
    assert candidate_pairs(np.array([[0.0, 0, 0], [1.0, 0, 0]]), 0.1).shape == (0, 2)
