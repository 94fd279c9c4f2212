"""The whole planner: the paper's Table 2 phenomenon, invariance, and the result's structure."""
import numpy as np
import pytest

import pairgrasp
from pairgrasp.method.planner import plan

from scipy.spatial.transform import Rotation

U = 0.085
# the paper's method as published: no collision check (rotation invariance: the obstacles'
# voxel thinning is axis-aligned; the approach: the paper's, before any tilt)
PAPER = pairgrasp.PlanParams().replace(collision={"enabled": False}, scoring={"strategy": "combined"})


@pytest.fixture(scope="module")
def body_result(revolving_body):
    """The paper's method as published: no collision check (the demo body is a whole-object
    cloud, and the 2F-85's palm, 35 mm behind the pads, would turn the approach)."""
    return plan(revolving_body, max_opening=U, top_k=5, params=PAPER)


def test_table2_phenomenon(body_result):
    angle = body_result.ranked("angle", 5)
    centroid = body_result.ranked("centroid", 5)
    combined = body_result.ranked("combined", 5)
    # angle-only: high A, clearly lower B than the combined top 5
    assert angle.score_centroid.mean() < combined.score_centroid.mean() - 10
    # centroid-only: high B, clearly lower A than the combined top 5
    assert centroid.score_angle.mean() < combined.score_angle.mean() - 3
    # the combined best is good on both
    assert combined.score_angle[0] > 95 and combined.score_centroid[0] > 60
    # and every strategy's own top is its own maximum
    assert angle.score_angle[0] >= combined.score_angle.max()
    assert centroid.score_centroid[0] >= combined.score_centroid.max()


def test_grasps_fit_the_gripper_and_are_consistent(body_result):
    g = body_result.grasps
    assert len(g) == 5
    assert np.all(g.widths <= 0.9 * U + 1e-12) and np.all(g.widths > 0)
    assert np.all(np.diff(g.scores) <= 0)
    assert np.allclose(g.scores, 0.75 * g.score_angle + 0.25 * g.score_centroid)
    assert np.allclose(g.score_angle, 100 * (1 - g.thetas.sum(axis=1) / np.pi))
    b = body_result.boundary.points
    shift = g.depth_offsets[:, None] * g.approach_axes
    assert np.allclose(g.contacts[:, 0], b[g.indices[:, 0]] + shift)
    assert np.allclose(g.contacts[:, 1], b[g.indices[:, 1]] + shift)
    assert np.allclose(g.centers, g.contacts.mean(axis=1))
    for T in g.poses:
        R = T[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
        assert np.allclose(T[3], [0, 0, 0, 1])
    assert np.allclose(g.poses[:, :3, 0], g.closing_axes)
    assert np.allclose(g.poses[:, :3, 2], g.approach_axes)
    # an outline with a useful number of vertices (the paper kept 205)
    assert len(body_result.boundary) >= 50


def test_rotation_translation_invariance(revolving_body):
    R = Rotation.random(random_state=11).as_matrix()
    t = np.array([0.3, -0.2, 0.9])
    vp = np.array([0.5, 0.5, -0.5])
    a = plan(revolving_body, max_opening=U, viewpoint=vp, params=PAPER)
    b = plan(revolving_body @ R.T + t, max_opening=U, viewpoint=R @ vp + t, params=PAPER)
    assert len(a.candidates) == len(b.candidates)
    assert np.allclose(a.grasps.scores, b.grasps.scores, atol=1e-6)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    moved = a.grasps.transformed(T)
    # the same contact pairs (as point sets: a pair's order may flip), the same centres
    for k in range(len(a.grasps)):
        ca = {tuple(np.round(p, 9)) for p in moved.contacts[k]}
        cb = {tuple(np.round(p, 9)) for p in b.grasps.contacts[k]}
        assert ca == cb
    assert np.allclose(moved.centers, b.grasps.centers, atol=1e-9)
    assert np.allclose(moved.approach_axes, b.grasps.approach_axes, atol=1e-6)
    assert np.allclose(np.abs(np.sum(moved.closing_axes * b.grasps.closing_axes, axis=1)), 1.0)


def test_box_grasp_closes_across_the_narrow_side(small_box):
    r = plan(small_box, max_opening=U)
    g = r.grasps
    # principal plane = the 0.12 x 0.07 face; the only fitting way across is the 0.07 side (z)
    assert abs(g.closing_axes[0, 2]) > 0.99
    assert g.widths[0] == pytest.approx(0.07, abs=0.003)
    assert g.score_angle[0] > 97


@pytest.mark.parametrize("viewpoint", [(0.5, 0.3, 0.1), (-0.4, -0.6, 0.3)])
def test_approach_points_from_the_viewpoint(revolving_body, viewpoint):
    r = plan(revolving_body, max_opening=U, viewpoint=viewpoint, params=PAPER)
    to_obj = r.frame.centroid - np.asarray(viewpoint)
    assert np.all(r.grasps.approach_axes @ to_obj > 0)


def test_strategy_and_topk_options(revolving_body):
    r = plan(revolving_body, max_opening=U, strategy="angle", top_k=3)
    assert len(r.grasps) == 3 and r.strategy == "angle"
    assert np.allclose(r.grasps.scores, r.grasps.score_angle)


def test_outline_normals_and_convex_hull(revolving_body):
    p = pairgrasp.PlanParams().replace(normals={"source": "outline"}, boundary={"hull": "convex"})
    r = plan(revolving_body, max_opening=U, params=p)
    assert r.diagnostics["normal_source"] == "outline" and r.diagnostics["hull"] == "convex"
    assert len(r.grasps) > 0 and r.grasps.score_angle[0] > 90


def test_nan_rows_are_dropped_and_counted(revolving_body):
    pts = revolving_body.copy()
    pts[::100] = np.nan
    pts[1] = np.inf
    r = plan(pts, max_opening=U)
    assert r.diagnostics["n_nonfinite_dropped"] == 201
    assert r.diagnostics["n_points"] == len(pts) - 201


def test_same_input_same_output(revolving_body):
    a = plan(revolving_body, max_opening=U)
    b = plan(revolving_body.copy(), max_opening=U)
    assert np.array_equal(a.grasps.indices, b.grasps.indices)
    assert np.array_equal(a.grasps.poses, b.grasps.poses)


def test_graspset_slicing(body_result):
    g = body_result.grasps
    one = g[0]
    assert isinstance(one, pairgrasp.GraspSet) and len(one) == 1
    assert len(g[1:3]) == 2 and np.array_equal(g[1:3].scores, g.scores[1:3])


def test_pairs_needing_more_friction_come_after_the_safe_ones():
    """scoring.safe_contact_angle: with the collision check on, grasps whose contact normals lie
    within it of the closing line come first; the others fill the list after them, and stand
    alone when no safe pair is left."""
    from scipy.spatial import ConvexHull

    from pairgrasp.synthetic.shapes import sample_surface

    v = np.array([[0.03 * np.cos(a), 0.03 * np.sin(a), z] for z in (0.0, 0.05)
                  for a in np.arange(6) * np.pi / 3])            # a hexagonal prism
    cloud = sample_surface(v, ConvexHull(v).simplices, 6000, seed=2, noise=0.0002)
    base = pairgrasp.PlanParams().replace(top_k=12)

    def mu(angle):
        r = plan(cloud, max_opening=U, params=base.replace(scoring={"safe_contact_angle": angle}),
                 viewpoint=[0.0, 0.0, 0.5])
        return r.grasps.mu_required

    def safe_after_unsafe(m, limit):
        return bool(np.any((m[1:] <= limit) & (np.maximum.accumulate(m)[:-1] > limit)))

    limit = np.tan(0.1)
    plain, tiered = mu(np.pi / 2), mu(0.1)
    assert safe_after_unsafe(plain, limit)          # C alone mixes them
    assert 0 < np.sum(tiered <= limit) < len(tiered) == 12
    assert not safe_after_unsafe(tiered, limit)
    # with a threshold no pair meets, the grasps are still there: the tier only orders them
    strict = mu(1e-6)
    assert len(strict) == 12 and strict.min() > 1e-6
