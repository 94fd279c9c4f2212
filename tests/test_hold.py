"""Whether a grasp holds (reach/hold.py and the robust strategy): the pads' contact in 3D,
robustness to pose error, gravity, the minimum width, flat objects."""
import numpy as np

from pairgrasp.method.planner import Known
import pytest

from pairgrasp._common import frame_from_axes
from pairgrasp.config import GripperParams, PlanParams
from pairgrasp.method.planner import min_width, plan
from pairgrasp.reach.hold import neighbours, pad_contact, robustness
from pairgrasp.method.scene import plan_scene, scene_from_depth
from pairgrasp.synthetic.scenes import Scene, camera_on_sphere
from pairgrasp.synthetic.shapes import box, lathe, sample_surface

G = GripperParams()
PAD = dict(max_angle=0.7, min_width=0.006, max_width=G.max_width)
DOWN = np.array([0.0, 0.0, -1.0])


def _lathe_cloud(profile, n=6000):
    """Points and exact outward normals of a revolving body's side (about z)."""
    rng = np.random.default_rng(0)
    z = rng.uniform(profile[0][0], profile[-1][0], n)
    phi = rng.uniform(0, 2 * np.pi, n)
    (z0, r0), (z1, r1) = profile
    r = r0 + (r1 - r0) * (z - z0) / (z1 - z0)
    slope = -(r1 - r0) / (z1 - z0)                       # outward normal: (cos, sin, slope)
    pts = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    nrm = np.column_stack([np.cos(phi), np.sin(phi), np.full(n, slope)])
    return pts, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def _top_down(center):
    return frame_from_axes(np.asarray(center, float), np.array([1.0, 0, 0]), DOWN)[0]


def test_a_pad_landing_on_a_slope_below_the_contact_is_caught():
    """A cone widening towards the table: the outline contact at the top rim is 2 cm across, but
    the fingers reach down to where the side slopes at 45 degrees and touch there first."""
    cone, cone_n = _lathe_cloud([(0.0, 0.04), (0.03, 0.01)])
    can, can_n = _lathe_cloud([(0.0, 0.02), (0.06, 0.02)])
    T = _top_down([0, 0, 0.03])                          # pad centres at the cone's top
    slope = pad_contact(cone, cone_n, T, G, **PAD)
    assert not slope.ok and slope.reason == "a pad on a slope or an edge"
    assert slope.width > 0.05                            # first touch low on the cone, not at 2 cm
    straight = pad_contact(can, can_n, _top_down([0, 0, 0.045]), G, **PAD)
    assert straight.ok and straight.width == pytest.approx(0.04, abs=0.002)
    assert all(a < 0.1 for a in straight.angle)


def test_nothing_between_the_pads_and_too_narrow_fail():
    can, can_n = _lathe_cloud([(0.0, 0.02), (0.06, 0.02)])
    assert pad_contact(can, can_n, _top_down([0.2, 0, 0.045]), G, **PAD).reason == \
        "nothing between the pads"
    pin, pin_n = _lathe_cloud([(0.0, 0.002), (0.06, 0.002)])
    assert pad_contact(pin, pin_n, _top_down([0, 0, 0.045]), G, **PAD).reason == \
        "narrower than the minimum width"


def test_perturbed_neighbours_of_an_edge_grasp_fail_and_lower_its_robustness():
    """A 4 cm wide box's side faces: pads centred on the faces keep every neighbour; pads that
    just reach over the box's end (1 mm of overlap along y) lose the neighbours moved off it."""
    rng = np.random.default_rng(1)
    n = 4000
    y = rng.uniform(-0.03, 0.03, n)
    z = rng.uniform(0.0, 0.05, n)
    side = rng.choice([-1.0, 1.0], n)
    pts = np.column_stack([0.02 * side, y, z])
    nrm = np.column_stack([side, np.zeros(n), np.zeros(n)])
    contacts = np.array([[-0.02, 0.0, 0.03], [0.02, 0.0, 0.03]])
    normals = np.array([[-1.0, 0, 0], [1.0, 0, 0]])
    centred = robustness(_top_down([0, 0, 0.03]), contacts, normals, pts, nrm, G, PAD)
    edge_T = _top_down([0, 0.03 + G.finger_thickness / 2 - 0.001, 0.03])
    assert pad_contact(pts, nrm, edge_T, G, **PAD).ok
    edge = robustness(edge_T, contacts, normals, pts, nrm, G, PAD)
    assert centred == 1.0
    assert edge < centred
    assert len(neighbours(edge_T)[0]) == 12


def _render(meshes, seed=0, elevation=55.0):
    scene = Scene.table()
    for v, f in meshes:
        scene.add(v, f)
    T = camera_on_sphere([0, 0, 0.02], 0.6, np.radians(elevation), 0.7)
    return scene.render(T, seed=seed), T


def _plan(meshes, strategy="robust", seed=0):
    from pairgrasp.perception.camera import KINECT_V1

    depth, T = _render(meshes, seed)
    return plan_scene(scene_from_depth(depth, KINECT_V1, T),
                      PlanParams().replace(scoring={"strategy": strategy}))


def test_a_flat_object_gets_a_grasp_with_the_fingertips_above_the_table():
    """A 15 mm high plate: the fingertips (as described, and tip_clearance longer) stay above
    the table."""
    sp = _plan([box((0.10, 0.03, 0.015))])
    g = sp.result.grasps
    assert len(g)
    T = g.poses[0]
    p = PlanParams()
    tips = T[:3, 3] + p.gripper.tip_depth * T[:3, 2]
    # the table is z = 0 (the scene frame is the world frame here)
    assert tips[2] > 0.0
    assert tips[2] >= p.collision.tip_clearance - 1e-3
    assert tips[2] < 0.015                               # and the pads still reach the plate


def test_a_plate_flatter_than_the_fingertips_clearance_gets_a_grasp_in_the_flat_pass():
    """An 8 mm high plate: no pose with the fingertips the shallow fallback's 5 mm above the
    table reaches it; the flat pass takes it with the tips nearer the table, still above it,
    and says so."""
    from pairgrasp.errors import NoGraspFound
    from pairgrasp.perception.camera import KINECT_V1

    depth, T_cam = _render([box((0.10, 0.03, 0.008))], 0)
    sc = scene_from_depth(depth, KINECT_V1, T_cam)
    p = PlanParams().replace(scoring={"strategy": "hold"})
    with pytest.raises(NoGraspFound, match="shallower"):
        plan_scene(sc, p.replace(collision={"flat_pass": False}))
    r = plan_scene(sc, p).result
    assert r.diagnostics["flat_pass"] is True and r.diagnostics["shallow_fallback"] is True
    T = r.grasps.poses[0]
    tips = T[:3, 3] + p.gripper.tip_depth * T[:3, 2]
    assert p.collision.flat_tip_clearance - 1e-3 <= tips[2] < 0.008


def test_a_long_rod_is_grasped_near_its_centre_of_mass():
    """A 24 cm rod lying on the table: the robust grasp is within a quarter of its length of the
    rod's centre."""
    v, f = box((0.24, 0.022, 0.022))
    sp = _plan([(v, f)], seed=2)
    c = sp.result.grasps.centers[0]
    assert abs(c[0]) < 0.24 / 4
    assert np.isfinite(sp.result.grasps.moment_arms[0])


def test_pairs_narrower_than_the_minimum_width_are_never_returned():
    """Two plates 3 mm apart: the gap's two faces would make a 3 mm pair."""
    a, fa = box((0.06, 0.02, 0.03))
    b, fb = box((0.06, 0.02, 0.03))
    meshes = [(a + [0, -0.0115, 0], fa), (b + [0, 0.0115, 0], fb)]
    p = PlanParams()
    assert min_width(p) == pytest.approx(1.5 * p.scene.voxel_size)
    for strategy in ("combined", "robust"):
        sp = _plan(meshes, strategy)
        assert (sp.grasps.widths >= min_width(p)).all()


def test_gravity_weighs_a_grasp_far_from_the_centre_of_mass_down():
    """The gravity factor: a closing line through the centre of mass scores 1, one 8 cm along
    a rod from it less, and a centre of mass below the line counts half its height."""
    from pairgrasp.reach.hold import ARM_SCALE, gravity_factor

    up = np.array([0.0, 0.0, 1.0])
    com = np.array([0.0, 0.0, 0.011])
    centred, arm0 = gravity_factor(_top_down([0, 0, 0.011]), com, up)
    far, arm = gravity_factor(_top_down([0, 0.08, 0.011]), com, up)   # closing along x
    assert centred == pytest.approx(1.0) and arm0 == pytest.approx(0.0)
    assert arm == pytest.approx(0.08) and far == pytest.approx(1 / (1 + 0.08 / ARM_SCALE))
    assert gravity_factor(_top_down([0, 0, 0.051]), com, up)[1] == pytest.approx(0.02)


def test_pad_check_keeps_only_poses_whose_pads_first_touch_within_the_contact_angle():
    """A cone widening to the table, planned on its footprint alone (boundary.sections 0, and
    the one view as it is: boundary.mirror off, which gives the far side's outline): with
    collision.pad_check every returned pose passes the pads' 3D contact test on the object's
    points; without it, one of the five does not (its fingertips meet the slope first). With the
    cross-sections (the default) all five pass without the check: the sections' pairs close
    higher on the cone."""
    from pairgrasp.method.normals import cloud_normals
    from pairgrasp.perception.camera import KINECT_V1

    v, f = lathe(((0.0, 0.035), (0.045, 0.012)), segments=48, rings=8)
    depth, T = _render([(v, f)])
    passed = {}
    for on in (False, True, "sections"):
        p = PlanParams().replace(collision={"pad_check": on is True},
                                 boundary={"sections": 4 if on == "sections" else 0,
                                           "mirror": False})
        sp = plan_scene(scene_from_depth(depth, KINECT_V1, T), p)
        pts = sp.objects[sp.target].points
        n = cloud_normals(pts, k=p.normals.k)
        n = np.where(((T[:3, 3] - pts) * n).sum(axis=1, keepdims=True) < 0, -n, n)
        kw = dict(max_angle=p.scoring.contact_angle_limit, min_width=min_width(p),
                  max_width=p.gripper.max_width)
        g = sp.result.grasps
        assert len(g) == 5
        passed[on] = [pad_contact(pts, n, g.poses[k], p.gripper, **kw).ok for k in range(len(g))]
    assert all(passed[True])
    assert not all(passed[False])
    assert all(passed["sections"])


def test_the_default_hold_ranking_takes_a_long_rod_near_its_middle():
    """Strategy "hold" (the default): C = w_A A + w_B B with B from the lever arm, the grasp
    centre's distance to the estimated centre of mass on the fixed scale scoring.arm_scale. On
    a 24 cm rod every pair across it has about the same A: angle alone takes one anywhere along
    it, hold one near the middle; and the scores are that C."""
    v, f = box((0.24, 0.022, 0.022))
    rod = sample_surface(v, f, 8000, seed=1, noise=0.0002)
    params = PlanParams().replace(collision={"enabled": False}, top_k=20)
    assert PlanParams().scoring.strategy == "hold"
    hold = plan(rod, params=params, viewpoint=[0.0, 0.0, 0.6]).grasps
    angle = plan(rod, params=params.replace(scoring={"strategy": "angle"}),
                 viewpoint=[0.0, 0.0, 0.6]).grasps
    assert abs(hold.centers[0, 0]) < 0.24 / 8
    assert abs(angle.centers[0, 0]) > 0.24 / 8           # (so the test tells the two apart)
    sc = params.scoring
    # no support plane: the centre of mass is the points' mean, the arm lies in the outline plane
    com = rod.mean(axis=0)
    arm = np.linalg.norm((hold.centers - com)[:, :2], axis=1)
    assert np.allclose(hold.lever_arms, arm, atol=1e-3)
    b = 100.0 * np.maximum(0.0, 1.0 - hold.lever_arms / sc.arm_scale)
    assert np.allclose(hold.scores, sc.weight_angle * hold.score_angle + sc.weight_centroid * b)
    assert np.all(np.diff(hold.scores) <= 1e-9)
    assert np.all(np.isnan(angle.lever_arms))


def test_lever_arms_measure_to_the_farther_centre_in_the_outline_plane():
    from pairgrasp.method.scoring import lever_arms

    pts = np.array([[0.0, -0.01, 0.3], [0.0, 0.01, 0.3], [0.05, -0.01, 0.0], [0.05, 0.01, 0.0]])
    pairs = np.array([[0, 1], [2, 3]])
    up = np.array([0.0, 0.0, 1.0])
    # height (along the plane normal) does not count
    assert np.allclose(lever_arms(pts, pairs, np.array([[0.0, 0.0, -1.0]]), up), [0.0, 0.05])
    two = np.array([[0.0, 0.0, 0.0], [0.08, 0.0, 0.0]])
    assert np.allclose(lever_arms(pts, pairs, two, up), [0.08, 0.05])


def test_a_piece_cut_from_a_cluster_is_held_near_the_whole_clusters_centre_too():
    """A piece of a split cluster may be part of one body (a drill cut at its handle's crease):
    the hold ranking's arm is also measured to the whole cluster's centre of mass, so the grasp
    moves along the piece towards the rest of the cluster."""
    from pairgrasp.method.planner import Known

    v, f = box((0.24, 0.022, 0.022))
    rod = sample_surface(v, f, 8000, seed=1, noise=0.0002)
    block = rod[rod[:, 0] > 0.06] + np.array([0.2, 0.0, 0.0])      # more of the body beyond +x
    params = PlanParams().replace(collision={"enabled": False}, top_k=5)
    alone = plan(rod, params=params, viewpoint=[0.0, 0.0, 0.6]).grasps
    whole = np.concatenate([rod, block]).mean(axis=0)       # (no support plane: the mean)
    piece = plan(rod, params=params, viewpoint=[0.0, 0.0, 0.6],
                 known=Known(whole_centre=whole)).grasps
    assert abs(alone.centers[0, 0]) < 0.03
    assert piece.centers[0, 0] > alone.centers[0, 0] + 0.02
    assert piece.lever_arms[0] > alone.lever_arms[0]


def _box_sides(height=0.04, half_width=0.02, spacing=0.001):
    """A box's two side faces x = +-half_width, 6 cm along y, ``height`` high, on a grid."""
    y, z = np.meshgrid(np.arange(-0.03, 0.03, spacing), np.arange(0.0, height, spacing))
    y, z = y.ravel(), z.ravel()
    return np.concatenate([np.column_stack([np.full(len(y), s * half_width), y, z])
                           for s in (-1.0, 1.0)])


def test_the_pads_patch_is_the_wall_the_shorter_pads_press_on():
    """A 4 cm high box's side walls, a top-down pose with the fingertips 13 mm above the table:
    each pad presses on 22 mm (the pad's width) x 27 mm of wall; with the fingers 10 mm shorter
    than described on 17 mm; a pose 1 cm higher leaves them 7 mm; one beside the box nothing."""
    from pairgrasp.reach.hold import pad_touch

    def pad_patch_area(*a, **k):
        return pad_touch(*a, **k)[0]

    s = 0.001
    pts = _box_sides(spacing=s)
    tips = 0.013
    T = _top_down([0, 0, tips + G.tip_depth])
    full = pad_patch_area(pts, T, G, spacing=s)
    short = pad_patch_area(pts, T, G, spacing=s, shorter=0.010)
    assert full == pytest.approx(G.finger_thickness * 0.027, rel=0.08)
    assert short == pytest.approx(G.finger_thickness * 0.017, rel=0.1)
    high = pad_patch_area(pts, _top_down([0, 0, tips + 0.01 + G.tip_depth]), G, spacing=s,
                          shorter=0.010)
    assert high == pytest.approx(G.finger_thickness * 0.007, rel=0.2)
    assert pad_patch_area(pts, _top_down([0.2, 0, 0.04]), G, spacing=s) == 0.0


def test_a_pad_first_touching_at_its_tip_has_a_small_inset():
    """A box's vertical walls are first touched over the whole overlap, the middle of the patch
    well inside the fingertips; a cone widening towards the table is first touched at the pads'
    lower edge, with the fingers 10 mm shorter too: its inset is near zero."""
    from pairgrasp.reach.hold import pad_touch

    s = 0.001
    walls = _box_sides(height=0.06, spacing=s)
    T = _top_down([0, 0, 0.013 + G.tip_depth])           # fingertips 13 mm above the table
    _, inset = pad_touch(walls, T, G, spacing=s, shorter=0.010)
    # the shorter pads reach from 23 mm above the table up: the patch's middle lies about half
    # of the 22 mm of pad below the wall's top (60 mm) or the pad's base
    assert inset > 0.008
    cone, _ = _lathe_cloud([(0.0, 0.04), (0.06, 0.01)])
    for shorter in (0.0, 0.010):
        area, inset = pad_touch(cone, T, G, spacing=s, shorter=shorter)
        assert area > 0 and 0.0 <= inset < 0.003
    assert pad_touch(walls, _top_down([0.2, 0, 0.04]), G, spacing=s) == (0.0, -np.inf)


def _bar():
    """A bar on a table, low at one end and tall at the other: its seen points (the table hides
    the bottom) and the obstacles with the table plane."""
    from pairgrasp.reach.collision import Obstacles

    low, fl = box((0.08, 0.03, 0.010))
    tall, ft = box((0.02, 0.03, 0.05))
    pts = np.concatenate([sample_surface(low + [-0.01, 0, 0.005], fl, 6000, seed=1),
                          sample_surface(tall + [0.04, 0, 0.025], ft, 3000, seed=2)])
    pts = pts[pts[:, 2] > 0.001]
    return pts, Obstacles.of(pts, np.array([0.0, 0.0, 1.0, 0.0]))


def test_grasps_with_small_pad_patches_come_after_the_others():
    """A bar, low at one end and tall at the other, on a table: each grasp's pad patch is
    measured; with collision.min_pad_patch between the patches of the ranking's grasps (a hard
    tier: thin_penalty 0), those below it come after every other grasp (the search goes on for
    grasps above it), and without the test the order is the ranking's."""
    pts, obstacles = _bar()

    def grasps(min_patch):
        p = PlanParams().replace(collision={"min_pad_patch": min_patch, "min_touch_inset": 0.0,
                                            "thin_penalty": 0.0})
        return plan(pts, params=p, viewpoint=[0, -0.3, 0.5], known=Known(obstacles=obstacles)).grasps

    ranked = grasps(1e-9)
    assert np.isfinite(ranked.pad_patches).all() and (ranked.pad_patches > 0).all()
    cut = float(np.median(ranked.pad_patches))
    small = ranked.pad_patches < cut
    assert np.any(small[:-1] & ~small[1:])             # the ranking puts a small one first
    assert np.isnan(grasps(0.0).pad_patches).all()      # 0: off
    tested = grasps(cut)
    small = tested.pad_patches < cut
    assert not np.any(small[:-1] & ~small[1:])          # once small, small to the end
    first = np.flatnonzero(ranked.pad_patches >= cut)[0]
    assert np.allclose(tested.poses[0], ranked.poses[first])


def test_grasps_first_touched_near_the_fingertips_come_after_the_others():
    """The same bar: with collision.min_touch_inset between the insets of the ranking's grasps
    (fingers tip_clearance shorter) and a hard tier (thin_penalty 0), those below it come after every other grasp, the first
    grasp being the ranking's first one above it; pad_inset is measured for every grasp."""
    pts, obstacles = _bar()

    def grasps(inset):
        p = PlanParams().replace(collision={"min_touch_inset": inset, "thin_penalty": 0.0},
                                 top_k=8)
        return plan(pts, params=p, viewpoint=[0, -0.3, 0.5], known=Known(obstacles=obstacles)).grasps

    ranked = grasps(1e-9)
    assert not np.isnan(ranked.pad_insets).any()
    cut = float(np.median(ranked.pad_insets[np.isfinite(ranked.pad_insets)]))
    near = ranked.pad_insets < cut
    assert np.any(near[:-1] & ~near[1:])               # the ranking puts one near the tips first
    assert np.isnan(grasps(0.0).pad_insets).all()      # 0: off
    tested = grasps(cut)
    near = tested.pad_insets < cut
    assert not np.any(near[:-1] & ~near[1:])
    first = np.flatnonzero(ranked.pad_insets >= cut)[0]
    assert np.allclose(tested.poses[0], ranked.poses[first])


def test_a_soft_tier_demotes_a_shallow_touch_by_its_penalty_only():
    """The same bar, collision.min_touch_inset at the median inset: with thin_penalty P, a grasp
    first touched near the fingertips comes after the others that score less than P below it,
    and before those lower still (the grasps in the order of score - P for such a grasp); with
    P = 0 (the hard tier) after every other grasp."""
    pts, obstacles = _bar()

    def grasps(inset, penalty):
        p = PlanParams().replace(collision={"min_touch_inset": inset, "thin_penalty": penalty},
                                 top_k=8)
        return plan(pts, params=p, viewpoint=[0, -0.3, 0.5], known=Known(obstacles=obstacles)).grasps

    ranked = grasps(1e-9, 0.0)
    cut = float(np.median(ranked.pad_insets))
    for penalty in (0.5, 3.0):
        g = grasps(cut, penalty)
        near = g.pad_insets < cut
        assert np.all(np.diff(g.scores - penalty * near) <= 1e-9)
    hard, soft = (grasps(cut, penalty).pad_insets < cut for penalty in (0.0, 0.5))
    assert not np.any(hard[:-1] & ~hard[1:])            # hard: once near, near to the end
    assert np.any(soft[:-1] & ~soft[1:])                # soft: a near one before a deeper one


def test_the_reachable_outline_leaves_out_what_lies_below_the_fingertips():
    """boundary.reachable_only: a cone widening to the table, planned on its cloud with the table
    known: the outline's vertices all lie at least tip_clearance + clearance above the table
    (the cone's widest part, below that, is out of the pads' reach), and the outline is
    narrower than the whole footprint; a plate flatter than that keeps its whole outline."""
    from pairgrasp.reach.collision import Obstacles

    v, f = lathe(((0.0, 0.035), (0.045, 0.012)), segments=48, rings=8)
    pts = sample_surface(v, f, 6000, seed=3)
    pts = pts[pts[:, 2] > 0.001]
    table = np.array([0.0, 0.0, 1.0, 0.0])
    p = PlanParams()
    lowest = p.collision.tip_clearance + p.collision.clearance

    def outline(points, on):
        from pairgrasp.method.frame import support_frame
        from pairgrasp.method.planner import _outline

        prm = p.replace(boundary={"reachable_only": on})
        return _outline(points, support_frame(points, table[:3]), prm,
                        Obstacles.of(points, table), {})

    whole, reach = outline(pts, False), outline(pts, True)
    assert whole.points[:, 2].min() < lowest
    assert reach.points[:, 2].min() >= lowest - 1e-9
    assert np.ptp(reach.plane_coords, axis=0).max() < np.ptp(whole.plane_coords, axis=0).max() - 0.01
    pv, pf = box((0.06, 0.03, 0.008))
    plate = sample_surface(pv + [0, 0, 0.004], pf, 3000, seed=4)
    plate = plate[plate[:, 2] > 0.001]
    assert len(outline(plate, True)) == len(outline(plate, False))


def test_cross_sections_find_a_grasp_the_footprint_outline_hides():
    """boundary.sections: a bottle standing on the table, its body 10 cm across (wider than the
    gripper) and its neck 26 mm: the one outline (the footprint) has no grasp; with four
    cross-sections the neck is grasped, both contacts on one section, near the neck's height."""
    from pairgrasp.errors import NoGraspFound
    from pairgrasp.reach.collision import Obstacles

    v, f = lathe(((0.0, 0.05), (0.12, 0.05), (0.15, 0.013), (0.20, 0.013)), segments=48,
                 rings=16)
    pts = sample_surface(v, f, 12000, seed=1)
    pts = pts[pts[:, 2] > 0.001]
    obstacles = Obstacles.of(pts, np.array([0.0, 0.0, 1.0, 0.0]))

    def planned(sections):
        return plan(pts, params=PlanParams().replace(boundary={"sections": sections}),
                    viewpoint=[0, -0.4, 0.6], known=Known(obstacles=obstacles))

    with pytest.raises(NoGraspFound):
        planned(0)
    r = planned(4)
    assert r.diagnostics["n_sections"] == 4 and len(r.boundary.parts) == 4
    g = r.grasps
    assert len(g) and np.all(g.widths < 0.03)
    assert np.all(g.centers[:, 2] > 0.15)                 # at the neck, above the shoulder
    ring = r.boundary.ring_index()[g.indices]
    assert np.all(ring[:, 0] == ring[:, 1]) and np.all(ring[:, 0] > 0)
    # every candidate pair lies on one ring, and each ring's pairs within the widths are all there
    ring = r.boundary.ring_index()[r.candidates.pairs]
    assert np.all(ring[:, 0] == ring[:, 1])
    lo, hi = min_width(r.params), r.params.gripper.max_width
    within = 0
    for part in r.boundary.rings():
        q = r.boundary.points[part]
        w = np.linalg.norm(q[:, None] - q[None], axis=2)[np.triu_indices(len(q), 1)]
        within += int(((w >= lo) & (w <= hi)).sum())
    assert len(r.candidates) == within
    from pairgrasp.output.report import plan_document
    doc = plan_document(r, include_boundary=True)
    assert doc["boundary"]["parts"] == list(r.boundary.parts)
    assert len(doc["boundary"]["points"]) == len(r.boundary)


def test_a_pose_above_a_lying_cylinders_widest_line_is_a_taper_and_one_at_it_is_not():
    """candidates.widens on a cylinder lying on the table (radius 3 cm, axis along y at 3 cm
    height), seen from above with the space under its top filled: pads whose tips stop above
    the axis close on a taper; pads whose tips reach below it do not."""
    from pairgrasp.config import GripperParams
    from pairgrasp.method.candidates import widens
    from pairgrasp.perception.visibility import fill_below

    r = 0.03
    a, y = np.meshgrid(np.linspace(0.0, np.pi, 90), np.arange(-0.05, 0.05, 0.002))
    seen = np.column_stack([r * np.cos(a.ravel()), y.ravel(), r + r * np.sin(a.ravel())])
    solid = np.concatenate([seen, fill_below(seen, np.array([0.0, 0.0, 1.0, 0.0]))[0]])
    g = GripperParams()

    def top_down(z_centre):
        T = np.eye(4)
        T[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # z down
        T[2, 3] = z_centre
        return T

    high = top_down(r + 0.02 + g.tip_depth)       # tips 2 cm above the axis
    low = top_down(r - 0.02 + g.tip_depth)        # tips 2 cm below it
    assert widens(solid, high, g)
    assert not widens(solid, low, g)
    # a box (walls straight down) never is one, at any depth
    bx, by, bz = np.meshgrid(np.linspace(-0.02, 0.02, 21), np.linspace(-0.02, 0.02, 21),
                             np.linspace(0.0, 0.08, 41))
    box = np.column_stack([bx.ravel(), by.ravel(), bz.ravel()])
    assert not any(widens(box, top_down(z), g) for z in (0.03, 0.05, 0.07, 0.09))


def test_the_pieces_of_one_cluster_share_its_centre_of_mass():
    from pairgrasp.method.scene import Segmentation

    rng = np.random.default_rng(3)
    cloud = rng.normal(size=(300, 3))
    clusters = [np.arange(0, 100), np.arange(100, 250), np.arange(250, 300)]
    seg = Segmentation("scene-no-plane", cloud, clusters, cloud, None, None, parents=[0, 0, 1],
                       n_clusters=2)
    whole = cloud[:250].mean(axis=0)              # no support plane: the points' mean
    assert np.allclose(seg.whole_centre(0), whole) and seg.whole_centre(1) is seg.whole_centre(0)
    assert seg.whole_centre(2) is None            # a cluster that was not cut
    assert Segmentation("scene", cloud, clusters, cloud, None, None).whole_centre(0) is None


@pytest.mark.parametrize("bad", [[0.0, np.nan, 0.0], [1.0, 2.0], "x"])
def test_a_bad_whole_centre_is_a_clear_error(bad):
    from pairgrasp.errors import InvalidParameter
    from pairgrasp.method.planner import Known

    v, f = box((0.1, 0.03, 0.03))
    cloud = sample_surface(v, f, 2000, seed=2)
    with pytest.raises(InvalidParameter, match="whole_centre must be 3 finite numbers"):
        plan(cloud, viewpoint=[0.0, 0.0, 0.6], known=Known(whole_centre=bad))


def test_the_pads_touch_is_the_same_from_the_whole_cloud_and_its_k_d_tree(monkeypatch):
    """PatchTest.touch tests a small object's cloud whole and looks a large one's points up in
    its k-d tree (candidates.TOUCH_WHOLE, speed only): both give the same patch and inset, on
    poses over the box, beside it and off it."""
    from pairgrasp.method import candidates

    pts = _box_sides(height=0.06, spacing=0.0007)
    assert len(pts) > candidates.TOUCH_WHOLE        # the look-up is taken by default
    test = candidates.PatchTest.of(pts, G)
    poses = [_top_down([x, y, 0.013 + G.tip_depth]) for x in (0.0, 0.01, 0.2)
             for y in (0.0, 0.025)]
    looked_up = [test.touch(T, shorter) for T in poses for shorter in (0.0, 0.01)]
    monkeypatch.setattr(candidates, "TOUCH_WHOLE", 10 ** 9)
    whole = [test.touch(T, shorter) for T in poses for shorter in (0.0, 0.01)]
    assert looked_up == whole
    assert any(area > 0 for area, _ in whole) and (0.0, -np.inf) in whole
