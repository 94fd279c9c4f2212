"""Each of the paper's equations against hand-computed values on tiny inputs."""
import numpy as np
import pytest

from pairgrasp.method.scoring import (RankRule, angle_score, best_pairs, centroid_score, combined_score, opposed,
                                      pair_angles)
from reference import centroid_line_distance, kernel_scores as score_pairs, top_k


def test_pair_angles_eqs_4_to_6():
    p_i, p_j = np.array([0.0, 0, 0]), np.array([0.03, 0, 0])
    n_i = np.array([1.0, 0, 0])                     # on the line: theta_i = 0
    n_j = np.array([1.0, 1.0, 0]) / np.sqrt(2)      # 45 degrees: theta_j = pi/4
    th_i, th_j = pair_angles(p_i, p_j, n_i, n_j)
    assert th_i == pytest.approx(0.0, abs=1e-12)
    assert th_j == pytest.approx(np.pi / 4)


def test_pair_angles_ignore_normal_sign_and_length():
    p_i, p_j = np.array([0.0, 0, 0]), np.array([0.0, 0.02, 0])
    a = pair_angles(p_i, p_j, np.array([0.0, 2.0, 0]), np.array([0.0, 0, -3.0]))
    b = pair_angles(p_i, p_j, np.array([0.0, -1.0, 0]), np.array([0.0, 0, 1.0]))
    assert np.allclose(a, (0.0, np.pi / 2)) and np.allclose(a, b)


def test_angle_score_eq_8():
    assert angle_score(0.0) == pytest.approx(100.0)
    assert angle_score(np.pi / 4) == pytest.approx(75.0)
    assert angle_score(np.pi) == pytest.approx(0.0)


def test_centroid_distance_eq_10():
    o = np.array([0.0, 1.0, 0.0])
    assert centroid_line_distance(o, np.array([0.0, 0, 0]), np.array([2.0, 0, 0])) == pytest.approx(1.0)
    # O beyond the segment's end: still the distance to the (infinite) line
    o = np.array([5.0, 0.0, 2.0])
    assert centroid_line_distance(o, np.array([0.0, 0, 0]), np.array([1.0, 0, 0])) == pytest.approx(2.0)
    # a line through O
    o = np.array([1.0, 1.0, 1.0])
    assert centroid_line_distance(o, np.zeros(3), np.array([2.0, 2.0, 2.0])) == pytest.approx(0.0, abs=1e-12)


def test_centroid_score_eq_12():
    assert np.allclose(centroid_score(np.array([0.0, 1.0, 4.0]), 4.0), [100.0, 75.0, 0.0])
    assert np.allclose(centroid_score(np.array([0.0, 0.0]), 0.0), [100.0, 100.0])


def test_combined_score_eq_14():
    assert combined_score(80.0, 40.0) == pytest.approx(0.75 * 80 + 0.25 * 40)
    assert combined_score(100.0, 0.0, weight_angle=0.5, weight_centroid=0.5) == pytest.approx(50.0)


def test_score_pairs_on_three_points():
    # A right triangle; normals chosen by hand; O at (0.01, 0.01, 0).
    pts = np.array([[0.0, 0, 0], [0.04, 0, 0], [0.0, 0.03, 0]])
    nrm = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0.0, 1.0, 0]])   # outward normals
    o = np.array([0.01, 0.01, 0.0])
    pairs = np.array([[0, 1], [0, 2], [1, 2]])
    s = score_pairs(pts, nrm, o, pairs)
    # pair (0, 1): along x, both normals on the line -> theta 0; d = 0.01
    # pair (0, 2): along y, n0 perpendicular (pi/2), n2 on the line (0) -> theta pi/2; d = 0.01;
    #   n0 does not point away from P2, so the normals do not oppose: theta_max = inf
    # pair (1, 2): direction (-0.8, 0.6); |cos| = 0.8 and 0.6
    th12 = np.arccos(0.8) + np.arccos(0.6)
    d12 = abs(0.6 * 0.01 + 0.8 * 0.01 - 0.6 * 0.04) / 1.0  # |a x u| with a = O - P1, u = (-0.8, 0.6)
    assert np.allclose(s.theta, [0.0, np.pi / 2, th12], rtol=0, atol=6e-8)
    assert np.allclose(s.theta_max, [0.0, np.inf, max(np.arccos(0.8), np.arccos(0.6))],
                       rtol=0, atol=1e-7)  # float32
    assert np.allclose(s.d, [0.01, 0.01, d12])
    assert s.d_max == pytest.approx(0.01)
    assert np.allclose(s.score_angle, 100 * (1 - s.theta / np.pi))
    # the exact ranking: pair (0, 1) is best on every strategy here
    best, th_i, th_j, score = best_pairs(s, pts, nrm, o, "combined", 2)
    assert best.tolist()[0] == 0 and th_i[0] == 0.0 and th_j[0] == 0.0
    assert score[0] == pytest.approx(0.75 * 100 + 0.25 * 0.0)
    assert np.allclose(s.score_centroid, 100 * (1 - s.d / 0.01))


def test_kernel_matches_plain_transcription():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(60, 3)) * 0.05
    nrm = rng.normal(size=(60, 3))
    o = rng.normal(size=3) * 0.01
    i, j = np.triu_indices(60, k=1)
    s = score_pairs(pts, nrm, o, np.stack([i, j], axis=1))
    th_i, th_j = pair_angles(pts[i], pts[j], nrm[i], nrm[j])
    assert np.allclose(s.theta, th_i + th_j, rtol=0, atol=6e-8)     # the fast arccos bound
    opp = opposed(pts[i], pts[j], nrm[i], nrm[j])
    assert 0 < opp.sum() < len(opp)
    assert np.allclose(s.theta_max[opp], np.maximum(th_i, th_j)[opp], rtol=0, atol=1e-7)  # float32
    assert np.all(np.isinf(s.theta_max[~opp]))
    assert np.allclose(s.d, centroid_line_distance(o, pts[i], pts[j]), atol=1e-12)


def test_strategies_rank_by_their_own_score():
    # a square with one corner cut: the pair across the cut has the best centroid score but
    # tilted normals; the straight pairs have A = 100 but pass farther from O
    pts = np.array([[0.0, 0, 0], [0.04, 0, 0], [0.0, 0.03, 0], [0.04, 0.03, 0]])
    nrm = np.array([[-1.0, 0, 0], [1.0, 0, 0], [-0.8, 0.6, 0], [1.0, 0, 0]])
    o = np.array([0.02, 0.0145, 0.0])
    i, j = np.triu_indices(4, k=1)
    s = score_pairs(pts, nrm, o, np.stack([i, j], axis=1))
    for strategy, own in (("angle", s.score_angle), ("centroid", s.score_centroid)):
        best, *_ , score = best_pairs(s, pts, nrm, o, strategy, 3)
        ok = np.isfinite(s.theta_max)
        assert best[0] == np.flatnonzero(ok)[np.argmax(own[ok])]
        assert np.allclose(score, own[best], atol=1e-5)
    a, b = best_pairs(s, pts, nrm, o, "angle", 1)[0][0], best_pairs(s, pts, nrm, o, "centroid", 1)[0][0]
    assert a != b          # the two criteria disagree here, so the test tells them apart


def test_top_k_is_stable_and_skips_infeasible():
    score = np.array([5.0, 9.0, 9.0, -np.inf, 7.0])
    pairs = np.array([[0, 1], [3, 4], [1, 2], [0, 4], [2, 3]])
    assert top_k(score, pairs, 3).tolist() == [2, 1, 4]    # the tie (9, 9) broken by (i, j)
    assert top_k(score, pairs, 10).tolist() == [2, 1, 4, 0]
    assert top_k(np.array([]), np.empty((0, 2), int), 3).tolist() == []


def test_best_pairs_equals_exact_ranking_on_random_input():
    rng = np.random.default_rng(5)
    pts = rng.normal(size=(300, 3)) * 0.03
    nrm = rng.normal(size=(300, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    o = pts.mean(0)
    i, j = np.triu_indices(300, k=1)
    pairs = np.stack([i, j], axis=1)
    s = score_pairs(pts, nrm, o, pairs)
    th_i, th_j = pair_angles(pts[i], pts[j], nrm[i], nrm[j])
    for strategy in ("combined", "angle", "centroid"):
        for max_angle in (np.pi / 2, 0.7):
            got, _, _, got_score = best_pairs(s, pts, nrm, o, strategy, 10, RankRule(max_contact_angle=max_angle))
            a = angle_score(th_i + th_j)
            b = centroid_score(centroid_line_distance(o, pts[i], pts[j]), s.d_max)
            exact = {"angle": a, "centroid": b, "combined": 0.75 * a + 0.25 * b}[strategy]
            ok = (np.maximum(th_i, th_j) <= max_angle) & opposed(pts[i], pts[j], nrm[i], nrm[j])
            exact = np.where(ok, exact, -np.inf)
            want = top_k(exact, pairs, 10)
            assert got.tolist() == want.tolist()
            assert np.allclose(got_score, exact[want])


def test_opposed_normals():
    p_i, p_j = np.zeros(3), np.array([0.05, 0, 0])
    assert opposed(p_i, p_j, np.array([-1.0, 0, 0]), np.array([1.0, 0, 0]))        # squeeze
    assert not opposed(p_i, p_j, np.array([1.0, 0, 0]), np.array([1.0, 0, 0]))    # same way
    assert not opposed(p_i, p_j, np.array([1.0, 0, 0]), np.array([-1.0, 0, 0]))   # inside out


def test_the_papers_mode_on_the_command_line_matches_eqs_1_to_15_computed_plainly(tmp_path):
    """The contract: `plan CLOUD --max-opening U --strategy combined --no-collision --top-k 5
    --include-boundary --json OUT` against the equations transcribed here, on the boundary and
    normals the document reports: every pair with 0 < |PiPj| <= 0.9 u is a candidate (eqs.
    1-2), D the largest centroid distance over them, and each reported grasp's theta (eqs.
    4-7), d (eq. 10), A (eq. 8), B (eq. 12), C (eq. 14) and the top-5 order."""
    import json

    from pairgrasp.app.cli import main
    from pairgrasp.synthetic.shapes import revolving_body_cloud

    cloud = revolving_body_cloud(n=5000, seed=4)
    np.save(tmp_path / "body.npy", cloud)
    out = tmp_path / "plan.json"
    u = 0.085
    assert main(["plan", str(tmp_path / "body.npy"), "--max-opening", str(u), "--strategy",
                 "combined", "--no-collision", "--top-k", "5", "--include-boundary", "--quiet",
                 "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    P = np.array(doc["boundary"]["points"])
    V = np.array(doc["boundary"]["normals"])
    O = np.array(doc["object"]["centroid"])
    np.testing.assert_allclose(O, cloud.mean(axis=0), atol=1e-12)          # eq. 9
    i, j = np.triu_indices(len(P), k=1)
    w = np.linalg.norm(P[j] - P[i], axis=1)
    keep = (w > 0) & (w <= 0.9 * u)                                        # eqs. 1-2
    i, j = i[keep], j[keep]
    line = P[j] - P[i]
    cos_i = np.abs(np.sum(V[i] * line, axis=1)) / (np.linalg.norm(V[i], axis=1) * w[keep])
    cos_j = np.abs(np.sum(V[j] * line, axis=1)) / (np.linalg.norm(V[j], axis=1) * w[keep])
    theta = np.arccos(np.clip(cos_i, 0, 1)) + np.arccos(np.clip(cos_j, 0, 1))   # eqs. 4-7
    d = np.linalg.norm(np.cross(O - P[i], O - P[j]), axis=1) / w[keep]      # eq. 10
    D = d.max()
    A = 100 * (1 - theta / np.pi)                                          # eq. 8
    B = 100 * (1 - d / D)                                                  # eq. 12
    C = 0.75 * A + 0.25 * B                                                # eq. 14
    assert doc["candidates"]["count"] == len(i)
    assert doc["candidates"]["max_centroid_distance"] == pytest.approx(D, rel=1e-9)
    best = np.lexsort((j, i, -C))[:5]
    assert len(doc["grasps"]) == 5
    for g, k in zip(doc["grasps"], best):
        assert sorted(g["indices"]) == [int(i[k]), int(j[k])]
        assert sum(g["theta"]) == pytest.approx(theta[k], abs=1e-9)
        assert g["centroid_distance"] == pytest.approx(d[k], abs=1e-12)
        assert g["score_angle"] == pytest.approx(A[k], abs=1e-7)
        assert g["score_centroid"] == pytest.approx(B[k], abs=1e-7)
        assert g["score"] == pytest.approx(C[k], abs=1e-7)
