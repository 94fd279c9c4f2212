"""Gripper geometry, collision of the open gripper and its approach, friction, exports."""
import json

import numpy as np

from pairgrasp.method.planner import Known
import pytest

from pairgrasp.app.cli import main
from pairgrasp.reach.collision import FreeCheck, Obstacles, free_poses, frame_from_axes, tilted_approaches
from pairgrasp.config import GripperParams, PlanParams
from pairgrasp.errors import InvalidParameter, NoGraspFound
from pairgrasp.output.export import poses_from_graspnet, to_graspnet, write_export
from pairgrasp.reach.gripper import gripper_boxes
from pairgrasp.method.planner import plan
from pairgrasp.method.scene import plan_scene, scene_from_depth
from pairgrasp.perception.camera import KINECT_V1
from pairgrasp.synthetic.shapes import box, sample_surface
from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene

G = GripperParams()          # robotiq-2f85
KW = dict(clearance=0.003, approach_distance=0.10, contact_radius=0.008)


def _box_cloud(size, center, n=4000, seed=0):
    v, f = box(size)
    pts = sample_surface(v, f, n, seed=seed)
    return pts - [0, 0, size[2] / 2] + center


def _top_down(center):
    """A grasp at ``center`` closing along x, approaching straight down (-z)."""
    return frame_from_axes(np.asarray(center, float), np.array([1.0, 0, 0]), np.array([0.0, 0, -1.0]))


def test_clear_grasp_passes_and_finger_through_a_box_is_caught():
    # a 0.04 m wide block grasped across its width at its centre: clear
    block = _box_cloud((0.04, 0.03, 0.06), center=[0, 0, 0.03])
    contacts = np.array([[-0.02, 0, 0.03], [0.02, 0, 0.03]])
    obs = Obstacles.of(block)
    assert free_poses(obs, _top_down([0, 0, 0.03]), contacts, G, FreeCheck(**KW))[0]
    # a second box right where the +x finger comes down
    o = G.max_opening / 2 + G.finger_width / 2
    wall = _box_cloud((0.01, 0.05, 0.06), center=[o, 0, 0.03], seed=1)
    obs = Obstacles.of(np.vstack([block, wall]))
    assert not free_poses(obs, _top_down([0, 0, 0.03]), contacts, G, FreeCheck(**KW))[0]
    # the same wall 5 cm to the side (beyond the finger's thickness in y) does not matter...
    side = wall + [0, 0.05, 0]
    assert free_poses(Obstacles.of(np.vstack([block, side])), _top_down([0, 0, 0.03]), contacts, G, FreeCheck(**KW))[0]
    # ...but the palm behind the fingers does (palm_width 0.075 m: y up to 0.0375 + clearance)
    high = _box_cloud((0.01, 0.01, 0.02), center=[0.05, 0.03, 0.09], seed=2)
    assert not free_poses(Obstacles.of(np.vstack([block, high])), _top_down([0, 0, 0.03]), contacts, G, FreeCheck(**KW))[0]


def test_object_wider_than_the_opening_off_the_contacts_collides():
    # a T: 0.04 m stem where the contacts are, 0.12 m bar 2 cm higher, where the fingers pass
    stem = _box_cloud((0.04, 0.03, 0.04), center=[0, 0, 0.02])
    bar = _box_cloud((0.12, 0.03, 0.02), center=[0, 0, 0.05], seed=3)
    contacts = np.array([[-0.02, 0, 0.02], [0.02, 0, 0.02]])
    assert not free_poses(Obstacles.of(np.vstack([stem, bar])), _top_down([0, 0, 0.02]), contacts, G, FreeCheck(**KW))[0]


def test_support_plane_blocks_approaches_from_below():
    table = np.array([0.0, 0.0, 1.0, 0.0])   # z = 0, free side z > 0
    contacts = np.array([[-0.02, 0, 0.03], [0.02, 0, 0.03]])
    obs = Obstacles.of(np.zeros((0, 3)), table)
    dirs = tilted_approaches(np.array([1.0, 0, 0]), np.array([0.0, 0, -1.0]), np.radians([0, 90, 180]))
    free = free_poses(obs, frame_from_axes(contacts.mean(0), np.array([1.0, 0, 0]), dirs), contacts, G, FreeCheck(**KW))
    # from above: free; sideways at 3 cm height: the 0.075 m palm (+-0.0405 m with the clearance)
    # reaches below the table; from below: never
    assert free.tolist() == [True, False, False]


def test_boxes_by_hand():
    b = gripper_boxes(G)
    o = G.max_opening
    assert np.allclose(b[1, 0], [o / 2, -0.011, G.tip_depth - G.finger_length])
    assert np.allclose(b[1, 1], [o / 2 + 0.012, 0.011, G.tip_depth])
    assert np.allclose(b[2, 1, 2], G.tip_depth - G.finger_length)
    swept = gripper_boxes(G, approach_distance=0.1, clearance=0.003)
    assert np.allclose(swept[:, 0, 2], b[:, 0, 2] - 0.103) and np.allclose(swept[:, 1, 2], b[:, 1, 2] + 0.003)


def test_scene_grasps_never_come_from_below_the_table():
    scene, _ = tabletop_scene([box((0.03, 0.05, 0.04)), box((0.05, 0.04, 0.1))], seed=5)
    for el in (30, 50, 75):
        T = camera_on_sphere([0, 0, 0.03], 0.6, np.radians(el), 1.0)
        sp = plan_scene(scene_from_depth(scene.render(T, seed=el), KINECT_V1, T), all_objects=True)
        for o in sp.objects:
            if o.result is None:
                continue
            g = o.result.grasps
            pre = g.centers - 0.10 * g.approach_axes           # the pre-grasp position
            assert np.all(pre[:, 2] > 0.0)
            assert np.all(g.approach_axes[:, 2] < 0.5)           # never pointing up much


def test_mu_required_by_hand_and_the_friction_option(small_box):
    r = plan(small_box, params=PlanParams().replace(collision={"enabled": False}))
    g = r.grasps
    assert np.allclose(g.mu_required, np.tan(g.thetas.max(axis=1)))
    mu = float(np.median(g.mu_required))
    r2 = plan(small_box, params=PlanParams().replace(collision={"enabled": False},
                                                     scoring={"friction": mu}))
    assert np.all(r2.grasps.mu_required <= mu + 1e-12)
    assert r2.diagnostics["n_rejected_friction"] > 0
    with pytest.raises(NoGraspFound, match="need more friction"):
        plan(small_box, params=PlanParams().replace(scoring={"friction": 1e-6}))


def test_no_collision_free_grasp_says_why():
    # a 0.07 m block inside a ring of posts where every finger would go
    block = _box_cloud((0.07, 0.07, 0.06), center=[0, 0, 0.03])
    posts = [_box_cloud((0.02, 0.02, 0.3), center=[x, y, 0.15], seed=k)
             for k, (x, y) in enumerate([(0.06, 0), (-0.06, 0), (0, 0.06), (0, -0.06),
                                         (0.045, 0.045), (-0.045, 0.045), (0.045, -0.045), (-0.045, -0.045)])]
    obs = Obstacles.of(np.vstack([block, *posts]), np.array([0, 0, 1.0, 0]))
    with pytest.raises(NoGraspFound, match=r"no collision-free grasp: \d+ pairs fit .* collide"):
        plan(block, viewpoint=(0, 0, 1.0), known=Known(obstacles=obs))


def test_graspnet_and_pose_exports_round_trip(small_box, tmp_path):
    g = plan(small_box).grasps
    arr = to_graspnet(g, G, object_id=3)
    assert arr.shape == (len(g), 17) and np.all(arr[:, 16] == 3)
    assert np.allclose(arr[:, 0], g.scores / 100) and np.allclose(arr[:, 1], g.widths)
    R = arr[:, 4:13].reshape(-1, 3, 3)
    assert np.allclose(R[:, :, 0], g.approach_axes)          # GraspNet x = approach
    assert np.allclose(R[:, :, 1], g.closing_axes)           # GraspNet y = closing direction
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(poses_from_graspnet(arr), g.poses)
    write_export(tmp_path / "p.json", "poses", g, G, frame="world")
    doc = json.loads((tmp_path / "p.json").read_text())
    assert doc["frame"] == "world" and np.allclose(np.array(doc["poses"]), g.poses)
    assert np.allclose(doc["scores"], g.scores) and np.allclose(doc["widths"], g.widths)
    write_export(tmp_path / "p.npy", "poses", g, G)
    assert np.allclose(np.load(tmp_path / "p.npy"), g.poses)


def test_cli_gripper_preset_and_export(tmp_path, small_box, capsys):
    np.save(tmp_path / "box.npy", small_box)
    out, exp = tmp_path / "plan.json", tmp_path / "g.npy"
    assert main(["plan", str(tmp_path / "box.npy"), "--gripper", "franka", "--json", str(out),
                 "--format", "graspnet", "--export", str(exp), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    assert doc["gripper"]["name"] == "franka" and doc["gripper"]["max_opening"] == 0.08
    assert np.load(exp).shape == (len(doc["grasps"]), 17)
    assert main(["plan", str(tmp_path / "box.npy"), "--gripper", "franka", "--max-opening", "0.1",
                 "--json", str(out), "--quiet"]) == 0
    assert json.loads(out.read_text())["gripper"]["max_opening"] == 0.1
    assert main(["plan", str(tmp_path / "box.npy"), "--format", "graspnet"]) == 2
    assert "--export" in capsys.readouterr().err


def test_closing_sweep_catches_a_wider_part_within_the_pads_reach():
    # a 0.03 m stem where the contacts are, and 2 cm above them a 0.06 m collar: the open
    # gripper (0.085 m) clears the collar, but the closing pads meet it before the stem
    stem = _box_cloud((0.03, 0.02, 0.04), center=[0, 0, 0.0])
    collar = _box_cloud((0.06, 0.02, 0.01), center=[0, 0, 0.04], seed=4)
    contacts = np.array([[-0.015, 0, 0.02], [0.015, 0, 0.02]])
    obs = Obstacles.of(np.vstack([stem, collar]))
    pose = _top_down([0, 0, 0.02])
    assert free_poses(obs, pose, contacts, G, FreeCheck(**KW))[0]
    assert not free_poses(obs, pose, contacts, G, FreeCheck(**KW, sweep_tolerance=0.004))[0]
    # the stem alone: its own faces at the contacts are within the tolerance
    assert free_poses(Obstacles.of(stem), pose, contacts, G, FreeCheck(**KW, sweep_tolerance=0.004))[0]
    # with the contacts' outward normals, "outside" is outside each tangent plane: the collar
    # still is; a stem whose faces lean 20 degrees (all of each face on its tangent plane) is not
    normals = np.array([[-1.0, 0, 0], [1.0, 0, 0]])
    assert not free_poses(obs, pose, contacts, G, FreeCheck(**KW, sweep_tolerance=0.004,
                                                           contact_normals=normals))[0]
    a = np.radians(20)
    lean = _box_cloud((0.03, 0.02, 0.04), center=[0, 0, 0.0]) @ np.array(
        [[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]]).T
    n_lean = np.array([[-np.cos(a), 0, -np.sin(a)], [np.cos(a), 0, np.sin(a)]])
    c_lean = np.array([[-0.015, 0, 0.02], [0.015, 0, 0.02]]) @ np.array(
        [[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]]).T
    flat = frame_from_axes(c_lean.mean(0), np.array([1.0, 0, 0]), np.array([0.0, 0, -1.0]))
    assert not free_poses(Obstacles.of(lean), flat, c_lean, G, FreeCheck(**KW, sweep_tolerance=0.004))[0]
    assert free_poses(Obstacles.of(lean), flat, c_lean, G, FreeCheck(**KW, sweep_tolerance=0.004,
                                                                     contact_normals=n_lean))[0]


def test_closing_sweep_covers_the_pads_edges_by_the_clearance():
    # the same stem, and beside the pad a thin fin as wide as the collar: 1-2.5 mm beyond the
    # pad's edge (the preset's 22 mm pad, y = +-11 mm) it is where a pad 2 mm wider than
    # described first touches, and within the 3 mm clearance it blocks; 4.5 mm beyond, not
    stem = _box_cloud((0.03, 0.02, 0.04), center=[0, 0, 0.0])
    contacts = np.array([[-0.015, 0, 0.02], [0.015, 0, 0.02]])
    normals = np.array([[-1.0, 0, 0], [1.0, 0, 0]])
    pose = _top_down([0, 0, 0.02])
    check = FreeCheck(**KW, sweep_tolerance=0.004, contact_normals=normals)
    # without the margin the fin near the edge passes: the sweep's own width is the pad's
    bare = FreeCheck(**{**KW, "clearance": 0.0}, sweep_tolerance=0.004, contact_normals=normals)
    half = G.finger_thickness / 2
    for gap, free in ((0.001, False), (0.0045, True)):
        fin = _box_cloud((0.06, 0.0015, 0.01), center=[0, half + gap + 0.00075, 0.04], seed=4)
        obs = Obstacles.of(np.vstack([stem, fin]))
        assert free_poses(obs, pose, contacts, G, check)[0] == free, gap
        assert free_poses(obs, pose, contacts, G, bare)[0]


def _lying_box_scene(seed=4):
    scene, _ = tabletop_scene([box((0.10, 0.04, 0.03))], seed=seed)
    T = camera_on_sphere([0, 0, 0.015], 0.6, np.radians(45), 0.5)
    return scene_from_depth(scene.render(T, seed=1), KINECT_V1, T)


def test_top_down_preference_and_support_plane_outline():
    """A box lying on the table, seen at 45 degrees: with the support-plane outline the pairs
    close (nearly) horizontally and the preferred approach is (nearly) straight down; the
    paper's principal plane is tilted by the oblique view. (The contacts stand for real points
    of the view, which on the unseen far side are the top edge's: hence "nearly".)"""
    sc = _lying_box_scene()
    sup = plan_scene(sc, PlanParams().replace(boundary={"outline_plane": "support"})).result
    g = sup.grasps
    assert np.allclose(sup.frame.plane_normal, [0, 0, 1], atol=0.01)
    assert sup.diagnostics["outline_plane"] == "support"
    # an object cloud (no table known) keeps the paper's principal plane
    assert plan(_box_cloud((0.04, 0.03, 0.06), [0, 0, 0.03])).diagnostics["outline_plane"] == "principal"
    assert abs(g.poses[0, 2, 0]) < np.sin(np.radians(10))            # closing within 10 deg
    assert np.abs(g.poses[:, 2, 0]).max() < np.sin(np.radians(12))   # the five: within 12
    assert g.poses[0, 2, 2] < -np.cos(np.radians(10))                 # approach within 10 deg
    assert g.widths[0] == pytest.approx(0.04, abs=0.006)              # across the 4 cm side
    pri = plan_scene(sc, PlanParams().replace(boundary={"outline_plane": "principal"},
                                              collision={"enabled": False})).result
    assert abs(pri.frame.plane_normal[2]) < np.cos(np.radians(10))   # the tilted principal plane


def test_top_down_preference_orders_the_approaches():
    """With a known table, the most downward free approach is taken; without the preference, the
    first free one in the configured tilt order (here 45 degrees off vertical)."""
    from pairgrasp.config import CollisionParams
    from pairgrasp.reach.collision import PoseSearch

    contacts = np.array([[-0.015, 0, 0.1], [0.015, 0, 0.1]])
    obs = Obstacles.of(contacts, np.array([0.0, 0.0, 1.0, 0.0]))    # the table, high above it
    oblique = np.array([0.0, np.sin(np.radians(45)), -np.cos(np.radians(45))])
    cp = CollisionParams(depth_offsets=(0.0,), closing_sweep=False)
    for prefer, want in ((True, [0, 0, -1]), (False, oblique)):
        search = PoseSearch(obs, G, CollisionParams(**{**cp.to_dict(), "prefer_top_down": prefer}),
                            up=np.array([0.0, 0.0, 1.0]))
        T, tilt, _ = search.find(contacts.mean(0), np.array([1.0, 0, 0]), oblique, contacts)
        assert np.allclose(T[:3, 2], want, atol=1e-9), (prefer, T[:3, 2])


def test_reach_test_filters_grasps_and_is_named_when_nothing_passes():
    sc = _lying_box_scene()
    params = PlanParams().replace(boundary={"outline_plane": "support"})
    seen = []

    def only_from_the_left(T):        # a robot that reaches only poses with x < 0
        seen.append(T[:3, 3].copy())
        return T[0, 3] < 0.0

    g = plan_scene(sc, params, reach=only_from_the_left).result.grasps
    assert seen and (g.poses[:, 0, 3] < 0).all()
    with pytest.raises(NoGraspFound, match="out of reach"):
        plan_scene(sc, params, reach=lambda T: False)


def test_shallow_fallback_when_nothing_is_free_at_full_depth():
    """An L-bracket lying on its long leg, for the Panda hand: at mid-depth every pair's fingers
    meet the plate or the table; a shallower grasp high on the upright leg is returned instead
    of none, and said so. (This view shows the upright leg's top apart from the plate: with the
    target nearest the optical axis the plate is planned on alone.)"""
    from pairgrasp.synthetic.shapes import workpiece

    scene, _ = tabletop_scene([workpiece("l-bracket")], seed=0)
    T = camera_on_sphere([0, 0, 0.02], 0.6, np.radians(50), 0.5)
    sc = scene_from_depth(scene.render(T, seed=1), KINECT_V1, T)
    # (with the default 10 mm tip clearance no grasp of this hand clears the plate at all)
    params = PlanParams().replace(gripper={"name": "franka"}, scene={"target": "axis"},
                                  collision={"tip_clearance": 0.005})
    with pytest.raises(NoGraspFound, match="collide with the scene"):
        plan_scene(sc, params.replace(collision={"shallow_fallback": ()}))
    r = plan_scene(sc, params).result
    assert r.diagnostics["shallow_fallback"] is True
    g = r.grasps
    assert (g.depth_offsets < 0).all()
    # on the upright leg (0.008 x 0.03 m, standing 0.06 m high), above the 0.008 m plate
    assert g.widths[0] < 0.035
    assert g.contacts[0, :, 2].min() > 0.012                     # above the 8 mm plate
    with pytest.raises(InvalidParameter, match=r"shallow_fallback must be in \[-0.2, 0.0\)"):
        PlanParams().replace(collision={"shallow_fallback": (0.01,)})


def test_compiled_box_test_matches_a_plain_numpy_one():
    from scipy.spatial.transform import Rotation

    from pairgrasp.reach.collision import _free_many

    rng = np.random.default_rng(0)
    for case in range(30):
        f, n = int(rng.integers(1, 30)), int(rng.integers(0, 3000))
        R = Rotation.random(f, random_state=case).as_matrix()
        c = rng.normal(size=(f, 3)) * 0.05
        pts = rng.normal(size=(n, 3)) * 0.08
        boxes = np.sort(rng.normal(size=(3, 2, 3)) * 0.05, axis=1)
        contacts = rng.normal(size=(f, 2, 3)) * 0.05
        q = np.einsum("fji,fnj->fni", R, pts[None] - c[:, None])
        inside = np.zeros(q.shape[:2], dtype=bool)
        for lo, hi in boxes:
            inside |= np.all((q >= lo) & (q <= hi), axis=-1)
        far = (np.linalg.norm(pts[None, :, None, :] - contacts[:, None], axis=-1) > 0.02).all(axis=-1)
        exempt = rng.random(n) < 0.7          # the others: a neighbour's points, never exempt
        hit = inside & (far | ~exempt[None])
        poses = np.tile(np.eye(4), (f, 1, 1))
        poses[:, :3, :3], poses[:, :3, 3] = R, c
        corners = np.zeros((0, 3))                         # no plane, no closing sweep
        free = _free_many(poses, contacts, np.zeros((2, 3)), False, pts, exempt, boxes, corners,
                          np.zeros(4), False, 0.02 ** 2, False, 0.0, 0.0, 0.0, 0.0, 0.0)
        assert np.array_equal(~free, hit.any(axis=1))


def test_a_neighbours_points_are_obstacles_even_at_the_contacts():
    """A 7 cm block, its +x contact 6 mm from the open finger's inner face, and points in that
    gap within contact_radius of the contact. As the block's own those points are exempt (the
    object where the pad is meant to touch it); as another object's they block the grasp."""
    block = _box_cloud((0.07, 0.03, 0.06), center=[0, 0, 0.03])
    rng = np.random.default_rng(3)
    gap = np.c_[np.full(40, 0.041), rng.uniform(-0.003, 0.003, (40, 2)) + [0.0, 0.03]]
    contacts = np.array([[-0.035, 0, 0.03], [0.035, 0, 0.03]])
    pts = np.vstack([block, gap])
    owner = np.r_[np.zeros(len(block), int), np.ones(len(gap), int)]
    pose = _top_down([0, 0, 0.03])
    assert free_poses(Obstacles.of(pts), pose, contacts, G, FreeCheck(**KW))[0]                  # no owners
    assert free_poses(Obstacles.of(pts, owner=np.zeros(len(pts), int)).for_object(0),
                      pose, contacts, G, FreeCheck(**KW))[0]                                         # its own
    assert not free_poses(Obstacles.of(pts, owner=owner).for_object(0), pose, contacts, G, FreeCheck(**KW))[0]


@pytest.mark.parametrize("refuse", [False, True])
def test_batch_search_finds_the_first_pair_with_a_pose_as_one_by_one(refuse):
    """first_reachable over a run of pairs answers as reachable_pose pair by pair: the first
    pair that has a pose, and that pose (also when the robot refuses some poses)."""
    from pairgrasp.config import CollisionParams
    from pairgrasp.method.pose import grasp_poses
    from pairgrasp.reach.collision import PoseSearch, first_reachable, reachable_pose

    block = _box_cloud((0.04, 0.03, 0.06), center=[0, 0, 0.03], seed=1)
    wall = _box_cloud((0.01, 0.10, 0.10), center=[0.075, 0, 0.0], seed=2)   # beside the block
    table = np.array([0.0, 0.0, 1.0, 0.0])
    obs = Obstacles.of(np.vstack([block, wall]), table,
                       owner=np.r_[np.zeros(len(block)), np.ones(len(wall))].astype(int)).for_object(0)
    reach = (lambda T: T[2, 2] < -0.95) if refuse else None          # only nearly top-down
    search = PoseSearch(obs, G, CollisionParams(), up=np.array([0.0, 0, 1.0]), reach=reach)
    rng = np.random.default_rng(3)
    # contact pairs across the block at random heights and angles: some free, many not
    h = rng.uniform(0.002, 0.06, 40)
    a = rng.uniform(-0.6, 0.6, 40)
    ci = np.stack([-0.02 * np.ones(40), 0.015 * np.sin(a), h], axis=1)
    cj = np.stack([0.02 * np.ones(40), -0.015 * np.sin(a), h], axis=1)
    poses = grasp_poses(ci, cj, np.array([0.0, 0, -1.0]), np.eye(3)[:2])
    contacts = np.stack([ci, cj], axis=1)
    normals = np.stack([np.tile([-1.0, 0, 0], (40, 1)), np.tile([1.0, 0, 0], (40, 1))], axis=1)
    one = [reachable_pose(search, poses["centers"][p], poses["closing_axes"][p],
                          poses["approach_axes"][p], contacts[p], normals[p]) for p in range(40)]
    assert 0 < sum(f is not None for f in one) < 40                 # both kinds are there
    start = 0
    while start < 40:
        rows = np.arange(start, 40)
        q, found = first_reachable(search, poses["centers"], poses["closing_axes"],
                                   poses["approach_axes"], contacts, normals, rows)
        first = next((p for p in rows if one[p] is not None), None)
        if first is None:
            assert q == -1 and found is None
            break
        assert rows[q] == first
        assert np.array_equal(found[0], one[first][0]) and found[1:] == one[first][1:]
        start = first + 1
