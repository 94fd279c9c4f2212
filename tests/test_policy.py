"""The candidate table and the one ranking policy (method/candidates.py, method/policy.py)."""
import json

import numpy as np
import pytest

import pairgrasp
from pairgrasp.app.cli import main
from pairgrasp.config import PlanParams
from pairgrasp.method.candidates import CandidateTable
from pairgrasp.method.policy import Policy
from pairgrasp.synthetic.shapes import revolving_body_cloud

POLICY = Policy(unseen_landing=0.5, min_pad_patch=0.0, min_touch_inset=0.006, thin_penalty=3.0,
                safe_friction=0.4)


def _table(rows):
    t = CandidateTable()
    for k, r in enumerate(rows):
        t.add(candidate=k, pool="all", **r)
    return t


def test_the_policy_orders_by_tier_then_penalised_score_and_drops_hard_rejects():
    t = _table([
        dict(score=99.0, status="collision"),                       # 0: rejected
        dict(score=98.0, mu_required=0.6),                          # 1: friction tier
        dict(score=97.0, landing_unseen=0.8),                       # 2: landing tier
        dict(score=96.0, pad_inset=0.002),                          # 3: thin: 96 - 3 = 93
        dict(score=94.0, pad_inset=0.010),                          # 4: best of tier 0.0.0.0
        dict(score=93.0, landing_unseen=0.1),                       # 5: ties 3 after the penalty
        dict(score=90.0, depth_pass=1),                             # 6: shallow fallback
        dict(score=95.0, status="hidden"),                          # 7: rejected
    ])
    assert POLICY.order(t).tolist() == [4, 5, 3, 2, 1, 6]
    tiers = POLICY.tiers(t)
    assert tiers[1].tolist() == [0, 1, 0, 0] and tiers[2].tolist() == [0, 0, 1, 0]
    assert tiers[6].tolist() == [1, 0, 0, 0]
    in_order = [tuple(x) for x in tiers[POLICY.order(t)]]
    assert in_order == sorted(in_order)
    assert POLICY.row_reason(t, 0).startswith("rejected: no collision-free approach")
    assert "score 96.00 - 3" in POLICY.row_reason(t, 3)
    assert "landing 80% unseen > 50%" in POLICY.row_reason(t, 2)


def test_without_a_thin_penalty_a_thin_touch_is_a_tier_of_its_own():
    strict = Policy(0.5, 0.0, 0.006, 0.0, 0.4)
    t = _table([dict(score=96.0, pad_inset=0.002), dict(score=80.0, pad_inset=0.01),
                dict(score=99.0, landing_unseen=0.9)])
    assert strict.order(t).tolist() == [1, 0, 2]       # pads tier after, landing tier last


def test_a_blind_landing_with_little_room_is_in_the_landing_tier():
    """More than half a pad's landing zone unseen and less than landing_room between the
    contacts and the open fingers ((opening - width) / 2): the landing tier; either alone is not."""
    policy = Policy(1.0, 0.0, 0.006, 3.0, 0.4, landing_room=0.008, opening=0.085)
    t = _table([dict(score=99.0, landing_unseen=0.9, width=0.075),     # 0: blind, 5 mm room
                dict(score=98.0, landing_unseen=0.9, width=0.060),     # 1: blind, 12.5 mm
                dict(score=97.0, landing_unseen=0.3, width=0.080),     # 2: seen, 2.5 mm
                dict(score=96.0, landing_unseen=0.6, width=0.070)])    # 3: blind, 7.5 mm
    assert policy.tiers(t)[:, 2].tolist() == [1, 0, 0, 1]
    assert policy.order(t).tolist() == [1, 2, 0, 3]
    assert "with less than 8 mm between the object and the open fingers" in \
        policy.row_reason(t, 0)
    off = Policy(1.0, 0.0, 0.006, 3.0, 0.4, landing_room=0.0, opening=0.085)
    assert off.tiers(t)[:, 2].tolist() == [0, 0, 0, 0]


def test_a_grasp_far_from_the_centre_of_mass_counts_in_the_fallbacks_tier():
    """Held arm_scale or more from its centre of mass (strategy hold's lever arm), a full-depth
    grasp ranks with the shallow fallback's, where the score decides (its B is 0 that far)."""
    policy = Policy(0.5, 0.0, 0.006, 3.0, 0.4, arm_scale=0.1)
    t = _table([dict(score=75.0, lever_arm=0.12),                   # 0: full depth, far
                dict(score=80.0, depth_pass=1, lever_arm=0.01),     # 1: shallow, near
                dict(score=70.0, lever_arm=0.05),                   # 2: full depth, near
                dict(score=60.0)])                                  # 3: no arm measured
    assert policy.order(t).tolist() == [2, 3, 1, 0]
    assert policy.tiers(t)[:, 0].tolist() == [1, 1, 0, 0]
    assert "lever arm 120 mm >= 100 (the fallback's tier)" in policy.row_reason(t, 0)
    assert policy.row_reason(t, 0).split(": ")[1].startswith("at full depth")
    assert POLICY.order(t).tolist() == [0, 2, 3, 1]                # no arm scale: depth alone


def test_with_top_down_first_a_grasp_from_the_side_comes_after_the_top_down_ones_of_its_tier():
    """Tilted 30 degrees (more than TOP_DOWN_CONE), the best-scoring grasp comes after the
    top-down ones of its tier (15 degrees counts as top-down), not after a worse tier's."""
    import math

    policy = Policy(0.5, 0.0, 0.006, 3.0, 0.4, top_down_first=True)
    t = _table([dict(score=95.0, tilt=math.radians(30), mu_required=0.1),
                dict(score=90.0, tilt=math.radians(15), mu_required=0.1),
                dict(score=99.0, tilt=0.0, mu_required=0.6),         # needs more friction
                dict(score=85.0, tilt=0.0, mu_required=0.1)])
    assert policy.order(t).tolist() == [1, 3, 0, 2]
    assert POLICY.order(t).tolist() == [0, 1, 3, 2]                 # off: the score decides
    assert "from the side (tilt 30 deg > 20: after the top-down ones)" in policy.row_reason(t, 0)
    assert "from the side" not in policy.row_reason(t, 1) + POLICY.row_reason(t, 0)


def test_a_returned_grasp_from_the_side_says_so_in_its_json_reason(body):
    import dataclasses

    from pairgrasp.output.report import rank_reason

    r = pairgrasp.plan(body, max_opening=0.085, viewpoint=(0.0, 0.0, 0.5))
    tilted = dataclasses.replace(r.grasps, approach_tilts=np.full(len(r.grasps), np.radians(30)))
    assert "from the side (tilt 30 deg > 20" in rank_reason(Policy.of(r.params), tilted, 0)
    assert "from the side" not in rank_reason(Policy.of(r.params), r.grasps, 0)


def test_the_fallback_is_searched_when_every_full_depth_grasp_is_far():
    from pairgrasp.method.planner import _n_near

    t = _table([dict(score=95.0, lever_arm=0.12), dict(score=90.0, status="collision")])
    assert _n_near(t, 0.1) == 0 and _n_near(t, 0.2) == 1
    assert _n_near(_table([dict(score=1.0)]), 0.1) == 1            # not measured: near


def _low_bar(**scoring):
    """A bar 16 mm high with a 70 mm post at one end on the table z = 0: (points, plan result)."""
    from pairgrasp.method.planner import Known
    from pairgrasp.reach.collision import Obstacles
    from pairgrasp.synthetic.shapes import box, sample_surface

    v, f = box((0.5, 0.025, 0.016))
    bar = sample_surface(v, f, 6000, seed=1) + [0.0, 0.0, 0.008]
    v, f = box((0.04, 0.05, 0.07))
    post = sample_surface(v, f, 3000, seed=2) + [0.27, 0.0, 0.035]
    pts = np.concatenate([bar, post])
    pts = pts[pts[:, 2] > 0.001]                                    # the table hides the bottom
    params = PlanParams().replace(collision={"max_pairs": 6000}, top_k=3,
                                  boundary={"outline_plane": "support"}, scoring=scoring)
    table = Obstacles.of(pts, np.array([0.0, 0.0, 1.0, 0.0]))
    return pts, pairgrasp.plan(pts, params=params, viewpoint=(0.0, 0.0, 0.6),
                               known=Known(obstacles=table))


def test_a_low_bar_with_a_post_at_one_end_is_held_at_its_centre_of_mass_by_the_fallback():
    """A bar 16 mm high, too low for the fingertips' clearance at full depth, with a 70 mm post
    at one end: full depth, only the post can be grasped, 0.15 m from the centre of mass. Then
    the shallow fallback is searched, and its grasp near the centre of mass comes first."""
    pts, r = _low_bar()
    t = r.table
    full = (t.status == "") & (t.depth_pass == 0)
    assert full.any() and (t.lever_arm[full] >= 0.1).all()          # the post's, far
    assert np.abs(t.pose[full][:, 0, 3] - 0.27).max() < 0.03
    assert r.diagnostics.get("shallow_fallback")
    top = Policy.of(r.params).order(t)[0]
    assert t.depth_pass[top] == 1 and t.lever_arm[top] < 0.02
    assert r.grasps.lever_arms[0] == pytest.approx(t.lever_arm[top])
    # every posed row measured its grasp centre's height from the centre of mass (the columns'
    # volume centroid: the bar's 16 mm and the post's 70 mm, weighed by their footprints)
    from pairgrasp.reach.hold import centre_of_mass
    com = centre_of_mass(pts, np.array([0.0, 0.0, 1.0, 0.0]))
    assert 0.008 < com[2] < 0.035
    posed = t.status == ""
    assert np.allclose(t.height_arm[posed], np.abs(t.pose[posed][:, 2, 3] - com[2]))
    assert r.grasps.height_arms[0] == pytest.approx(t.height_arm[top])


def test_the_json_reports_the_height_and_the_reason_its_penalty():
    from pairgrasp.output.report import grasp_records

    _, off = _low_bar()
    g = grasp_records(off.grasps, off.params)[0]
    assert g["height_arm"] == pytest.approx(off.grasps.height_arms[0]) and g["height_arm"] > 0
    assert "(height)" not in g["rank_reason"]
    _, on = _low_bar(vertical_arm=1.0)
    g = grasp_records(on.grasps, on.params)[0]
    lost = Policy.of(on.params).height_penalty(on.grasps.lever_arms[:1], on.grasps.height_arms[:1])
    assert lost[0] > 0 and g["rank_reason"].endswith(f"- {lost[0]:.2f} (height)")
    assert f"grasp centre {1000 * g['height_arm']:.0f} mm off" in g["rank_reason"]


@pytest.fixture(scope="module")
def body():
    return revolving_body_cloud(seed=0)


def test_each_returned_grasp_carries_its_tier_and_the_tables_rows_agree(body):
    r = pairgrasp.plan(body, max_opening=0.085, viewpoint=(0.0, 0.0, 0.5))
    policy = Policy.of(r.params)
    rows = policy.order(r.table)[:len(r.grasps)]
    assert (r.grasps.tiers == policy.tiers(r.table)[rows]).all()
    assert np.allclose(r.grasps.poses, r.table.pose[rows])
    # every pair examined is in the table once per pool, with the collision verdict counted
    assert r.diagnostics["n_rejected_collision"] == r.table.count(status="collision")


@pytest.mark.parametrize("strategy", ["combined", "angle", "centroid"])
def test_ranked_chooses_as_plan_does(body, strategy):
    """compare's lists (PlanResult.ranked) are what plan --strategy returns."""
    r = pairgrasp.plan(body, max_opening=0.085, viewpoint=(0.0, 0.0, 0.5))
    other = pairgrasp.plan(body, max_opening=0.085, viewpoint=(0.0, 0.0, 0.5), strategy=strategy)
    assert np.array_equal(r.ranked(strategy, 5).poses, other.grasps.poses)


def test_the_json_says_why_and_explain_names_the_deciding_test(tmp_path, capsys):
    cloud = tmp_path / "body.npy"
    np.save(cloud, revolving_body_cloud(seed=0))
    out = tmp_path / "plan.json"
    assert main(["plan", str(cloud), "--max-opening", "0.085", "--viewpoint", "0,0,0.5",
                 "--json", str(out), "--explain"]) == 0
    text = capsys.readouterr().out
    doc = json.loads(out.read_text())
    g = doc["grasps"][0]
    own = g["rank_reason"].split("object: ")[-1]
    assert len(g["tier"]) == 4 and own.startswith("tier " + ".".join(map(str, g["tier"])))
    assert "why these grasps" in text and "rejected: no collision-free approach" in text
    assert own in text              # --explain gives the same reason for the first grasp


def test_a_scene_grasp_says_its_scene_tier_first():
    from pairgrasp.method.scene import plan_scene
    from pairgrasp.output.report import scene_document
    from pairgrasp.perception.camera import KINECT_V1
    from pairgrasp.perception.scene_input import scene_from_depth
    from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene
    from pairgrasp.synthetic.shapes import box, revolving_body

    scene, _ = tabletop_scene([box((0.04, 0.05, 0.10)), revolving_body(0.55)], seed=7)
    T = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), -0.3)
    sp = plan_scene(scene_from_depth(scene.render(T, KINECT_V1, seed=7), KINECT_V1, T),
                    PlanParams())
    doc = scene_document(sp)
    assert len(doc["grasps"]) > 1
    for g in doc["grasps"]:
        assert g["rank_reason"].startswith("scene tier ") and "; object: tier " in g["rank_reason"]
        assert len(g["scene_tier"]) == 3
    for g, tier, score in zip(doc["grasps"], sp.ranking.scene_tiers, sp.ranking.scene_scores):
        assert g["scene_tier"] == tier.tolist()
        assert g["rank_reason"].startswith(f"scene tier {'.'.join(map(str, tier))}")
        assert f"scene score {score:.2f}" in g["rank_reason"]


def test_a_pair_held_far_from_the_centre_of_mass_on_slippery_contacts_is_rejected():
    """Far (lever arm arm_scale or more) and slippery (mu above the safe friction) together: the
    far reject; either alone stays a grasp in its tier. NaN (not measured): never rejected."""
    policy = Policy(1.0, 0.0, 0.006, 3.0, 0.4, arm_scale=0.1)
    arms = np.array([0.12, 0.12, 0.05, np.nan, 0.10])
    mus = np.array([0.5, 0.3, 0.9, 0.9, 0.41])
    assert policy.hopeless(arms, mus).tolist() == [True, False, False, False, True]
    assert not POLICY.hopeless(arms, mus).any()                    # no arm scale: never


def _wedge_on_a_wide_slab():
    """A slab 0.30 x 0.10 x 0.04 m (too wide for the 2F-85 across, too long along) with a wedge
    at one end, 0.07 m wide tapering to 0.01 m over 0.06 m: its sides slope 26.6 degrees from
    the slab's axis, so every pair across it needs mu = tan(26.6 deg) = 0.5, and its middle
    lies 0.14-0.2 m from the centre of mass."""
    from scipy.spatial import ConvexHull

    from pairgrasp.synthetic.shapes import box, sample_surface

    v, f = box((0.30, 0.10, 0.04))
    slab = sample_surface(v, f, 12000, seed=1) + [0.0, 0.0, 0.02]
    corners = np.array([[x, s * y, z] for x, y in ((0.15, 0.035), (0.21, 0.005))
                        for s in (-1, 1) for z in (0.0, 0.04)])
    wedge = sample_surface(corners, ConvexHull(corners).simplices, 3000, seed=2)
    pts = np.concatenate([slab, wedge])
    return pts[pts[:, 2] > 0.001]                                   # the table hides the bottom


def test_an_object_held_only_far_out_on_slopes_has_no_grasp_and_says_why():
    from pairgrasp.errors import NoGraspFound
    from pairgrasp.method.planner import Known
    from pairgrasp.reach.collision import Obstacles

    pts = _wedge_on_a_wide_slab()
    params = PlanParams().replace(boundary={"outline_plane": "support"})
    known = Known(obstacles=Obstacles.of(pts, np.array([0.0, 0.0, 1.0, 0.0])))
    with pytest.raises(NoGraspFound, match=r"no grasp that would hold: .* every one examined "
                                           r"\(\d+\) would be held 0\.100 m \(scoring\.arm_scale\) "
                                           r"or more from the object's estimated centre of mass"):
        pairgrasp.plan(pts, params=params, viewpoint=(0.0, 0.0, 0.6), known=known)
    # the paper's ranking measures no lever arm, but the wedge's pairs are wedges (both sides
    # slope 26.6 degrees the same way): rejected as such; without the collision check (the
    # paper's plain ranking) they are its grasps
    with pytest.raises(NoGraspFound, match=r"every one examined \(\d+\) is a wedge"):
        pairgrasp.plan(pts, params=params.replace(scoring={"strategy": "combined"}),
                       viewpoint=(0.0, 0.0, 0.6), known=known)
    r = pairgrasp.plan(pts, params=params.replace(scoring={"strategy": "combined"},
                                                  collision={"enabled": False}),
                       viewpoint=(0.0, 0.0, 0.6))
    assert len(r.grasps) and (r.grasps.mu_required > 0.4).all()
    assert (r.grasps.poses[:, 0, 3] > 0.14).all()                  # on the wedge


def test_wedge_friction_is_the_slope_both_contacts_share_along_the_pads():
    """Closing along x, approach down: the pads' width runs along y. A bottle's shoulder (the
    outline tilted 30 degrees toward +y at both contacts) needs tan 30 deg; two parallel faces
    seen askew (tilted opposite ways) need none of it; an off-centre chord of a ball at d from
    its centre needs d / sqrt(R^2 - d^2); two slopes that differ, the tangent of their mean; a
    contact beside a corner (straight on one side, square to it on the other) slopes not at
    all, nor does one whose two sides lean opposite ways."""
    from pairgrasp.method.policy import wedge_friction

    c, s = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
    R, d = 0.03, 0.012
    h = np.sqrt(R ** 2 - d ** 2)
    e = np.sqrt(1 - 0.98 ** 2)
    contacts = np.array([[[-c, s, 0.0], [c, s, 0.0]],                 # shoulder
                         [[-c, -s, 0.0], [c, s, 0.0]],                # parallel faces, askew
                         [[-h / R, d / R, 0.0], [h / R, d / R, 0.0]],  # the ball's chord
                         [[-c, s, 0.0], [0.98, e, 0.0]]])              # one steeper
    sides = np.repeat(contacts[:, :, None, :], 2, axis=2)             # both sides alike
    corner = np.array([[[[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]],
                       [[[-c, s, 0.0], [-c, -s, 0.0]], [[c, s, 0.0], [c, -s, 0.0]]]])
    sides = np.concatenate([sides, corner])
    x = np.array([[1.0, 0.0, 0.0]] * 6)
    z = np.array([[0.0, 0.0, -1.0]] * 6)
    steep = np.degrees(np.arctan2(e, 0.98))
    assert wedge_friction(sides, x, z) == pytest.approx(
        [np.tan(np.radians(30.0)), 0.0, d / h, np.tan(np.radians((30.0 + steep) / 2)), 0.0, 0.0])
    policy = Policy(1.0, 0.0, 0.006, 3.0, 0.4, wedge_limit=0.4)
    assert policy.wedged(wedge_friction(sides, x, z)).tolist() == [True, False, True, False,
                                                                     False, False]
    assert policy.wedged([np.nan, 0.41]).tolist() == [False, True]          # NaN: not measured
    plain = Policy.of(PlanParams().replace(collision={"enabled": False}))
    assert not plain.wedged([10.0]).any()           # without the collision check: never


def test_side_normals_follow_the_outline_over_the_pads_half_width():
    """On a square outline 0.04 m a side, a vertex 2 mm from a corner has its normal square to
    its own side behind it (at 1 mm) and across the corner ahead of it (at 5 mm); a vertex in a
    side's middle, the side's own normal both ways."""
    from pairgrasp.method.boundary import Outline
    from pairgrasp.method.frame import ObjectFrame
    from pairgrasp.method.normals import side_normals

    t = np.arange(0.0, 0.04, 0.001)
    uv = np.concatenate([np.c_[t, 0 * t], np.c_[0 * t + 0.04, t], np.c_[0.04 - t, 0 * t + 0.04],
                         np.c_[0 * t, 0.04 - t]])                      # counter-clockwise
    pts = np.c_[uv, np.zeros(len(uv))]
    outline = Outline(np.arange(len(uv)), pts, uv, "concave")
    frame = ObjectFrame(np.zeros(3), np.eye(3), np.ones(3))
    n = side_normals(outline, frame, 0.005)
    assert n[20] == pytest.approx(np.array([[0.0, -1.0, 0.0]] * 2))     # mid-side, both ways
    assert n[38, 0] == pytest.approx([0.0, -1.0, 0.0])                  # behind: its own side
    chord = np.array([0.002, 0.003]) / np.hypot(0.002, 0.003)           # to (0.04, 0.003)
    assert n[38, 1] == pytest.approx([chord[1], -chord[0], 0.0])        # across the corner


def _trapezoid_plate(narrow: float, wide: float = 0.11, length: float = 0.08):
    """A plate 0.04 m thick lying on the table whose outline from above is an isosceles
    trapezoid ``narrow`` to ``wide`` m across over ``length`` m (the wide end wider than the
    2F-85 opens): every pair across its sides is a wedge whose sides slope
    atan((wide - narrow) / 2 / length) the same way."""
    from scipy.spatial import ConvexHull

    from pairgrasp.synthetic.shapes import sample_surface

    corners = np.array([[s * w / 2, y, z] for w, y in ((narrow, length / 2), (wide, -length / 2))
                        for s in (-1, 1) for z in (0.0, 0.04)])
    pts = sample_surface(corners, ConvexHull(corners).simplices, 12000, seed=3)
    return pts[pts[:, 2] > 0.001]                                   # the table hides the bottom


def test_a_plate_narrowing_like_a_wedge_has_no_grasp_and_says_why():
    """The plate's sides slope 26.6 degrees (mu 0.5 > tan(scoring.wedge_angle) = 0.4) the same
    way, near its centre of mass: no grasp, each pair rejected as a wedge; with a wedge_angle
    above 26.6 degrees its pairs are grasps again (of the friction tier), and a plate with
    parallel sides (a box) has grasps at the default."""
    from pairgrasp.errors import NoGraspFound
    from pairgrasp.method.planner import Known
    from pairgrasp.reach.collision import Obstacles

    plane = np.array([0.0, 0.0, 1.0, 0.0])
    params = PlanParams().replace(boundary={"outline_plane": "support"})
    pts = _trapezoid_plate(0.03)
    known = Known(obstacles=Obstacles.of(pts, plane))
    with pytest.raises(NoGraspFound, match=r"every one examined \(\d+\) is a wedge: both "
                                           r"contacts slope the same way along the pads by more "
                                           r"than mu = 0\.40 \(scoring\.wedge_angle\)"):
        pairgrasp.plan(pts, params=params, viewpoint=(0.0, 0.0, 0.6), known=known)
    lenient = params.replace(scoring={"wedge_angle": float(np.arctan(0.6))})
    r = pairgrasp.plan(pts, params=lenient, viewpoint=(0.0, 0.0, 0.6), known=known)
    assert len(r.grasps) and (r.grasps.mu_required > 0.4).all()
    # the table's mu_wedge is the sides' slope, tan(26.6 deg) = 0.5, on the pairs it examined
    assert np.nanmedian(r.table.mu_wedge) == pytest.approx(0.5, abs=0.05)
    box = _trapezoid_plate(0.05, wide=0.05)
    r = pairgrasp.plan(box, params=params, viewpoint=(0.0, 0.0, 0.6),
                       known=Known(obstacles=Obstacles.of(box, plane)))
    assert len(r.grasps) and r.diagnostics.get("n_rejected_wedge", 0) == 0


def test_the_height_between_grasp_centre_and_centre_of_mass_counts_in_the_arm():
    """scoring.vertical_arm: a pose whose grasp centre lies 40 mm above the centre of mass loses
    w_B x 100 x (hypot(arm, k h) - arm) / arm_scale points; 0 (the default) counts none."""
    from pairgrasp.method.candidates import height_arm

    T = np.eye(4)
    T[:3, 3] = [0.01, 0.02, 0.07]
    centres = np.array([[0.0, 0.0, 0.03], [0.05, 0.0, 0.06]])
    table = np.array([0.0, 0.0, 2.0, -0.01])       # z = 0.005, its normal of any length
    assert height_arm(T, centres, table) == pytest.approx(0.04)
    assert height_arm(T, centres[1:], table) == pytest.approx(0.01)
    rows = [dict(score=80.0, lever_arm=0.03, height_arm=0.04),      # 0: high above it
            dict(score=79.0, lever_arm=0.03, height_arm=0.0),       # 1: at its height
            dict(score=78.0, lever_arm=0.03)]                       # 2: height not measured
    flat = Policy(1.0, 0.0, 0.006, 3.0, 0.4, arm_scale=0.1, weight_centroid=0.25)
    assert flat.order(_table(rows)).tolist() == [0, 1, 2]
    tall = Policy(1.0, 0.0, 0.006, 3.0, 0.4, arm_scale=0.1, weight_centroid=0.25, vertical_arm=1.0)
    lost = tall.height_penalty([0.03, 0.03, 0.03], [0.04, 0.0, np.nan])
    assert lost == pytest.approx([25.0 * (0.05 - 0.03) / 0.1, 0.0, 0.0])
    assert tall.order(_table(rows)).tolist() == [1, 2, 0]
    # the arm is capped at arm_scale, as B is
    assert tall.height_penalty([0.09], [0.1]) == pytest.approx([25.0 * 0.01 / 0.1])


def test_the_no_grasp_reason_counts_the_pairs_the_far_and_wedge_rejects_left_unsearched():
    from pairgrasp.method.planner import _far_note

    params = PlanParams()
    assert _far_note(params, {}) == ""
    note = _far_note(params, {"n_rejected_far": 2, "n_rejected_wedge": 3})
    assert note.startswith("; 2 more were not searched: held 0.100 m (scoring.arm_scale)")
    assert note.endswith("; 3 more were not searched: wedges, both contacts sloping the same way "
                         "along the pads by more than mu = 0.40 (scoring.wedge_angle)")
