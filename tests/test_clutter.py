"""Clutter: touching objects told apart, one grasp list ranked across the scene, and the
clutter-removal benchmark's rules."""
import json

import numpy as np

from pairgrasp.method.planner import Known
import pytest

from pairgrasp.app.cli import main
from pairgrasp.method.clutter import COVERED_WEIGHT, object_layers, rank_scene
from pairgrasp.config import PlanParams
from pairgrasp.errors import NoGraspFound, SegmentationError
from pairgrasp.perception.camera import KINECT_V1, save_depth_png
from pairgrasp.perception.scene_input import scene_from_depth
from pairgrasp.method.scene import plan_scene, segment
from pairgrasp.synthetic.scenes import Scene, camera_on_sphere
from pairgrasp.synthetic.shapes import box


def _at(x, y, z=0.0, yaw=0.0):
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, y, z]
    return T


def _view(meshes, *, azimuth=0.3, elevation=55.0, seed=1):
    sc = Scene.table()
    for v, f, T in meshes:
        sc.add(v, f, T=T)
    T = camera_on_sphere([0, 0, 0.04], 0.6, np.radians(elevation), azimuth)
    return sc.render(T, seed=seed), T


@pytest.fixture(scope="module")
def touching():
    """A 5 x 8 x 10 cm box against a 6 x 6 x 4 cm one (x < 0 and x > 0): one Euclidean cluster
    11 x 8 cm, too wide for the gripper; the tall box's wall meets the low box's top at a
    concave crease. (Not every view separates them: where the camera sees the tall box's wall
    only edge-on, the crease is not in the view.)"""
    return _view([(*box((0.05, 0.08, 0.10)), _at(-0.025, 0)), (*box((0.06, 0.06, 0.04)), _at(0.03, 0))],
                 azimuth=1.0, elevation=50.0)


def test_two_touching_boxes_come_out_as_two_objects(touching):
    depth, T = touching
    scene = scene_from_depth(depth, KINECT_V1, T)
    whole = segment(scene, PlanParams().replace(scene={"split_touching": False}))
    assert len(whole.clusters) == 1                     # Euclidean clustering merges them
    seg = segment(scene, PlanParams())
    assert len(seg.clusters) == 2
    sides = sorted(np.mean(seg.cloud[idx][:, 0] > 0.002) for idx in seg.clusters)
    assert sides[0] < 0.1 and sides[1] > 0.9           # each object on one box
    assert {r["stage"]: r for r in seg.stages.rows}["split"]["split_clusters"] == 1


def test_no_grasp_on_the_parts_nor_whole_names_both(touching):
    """The touching boxes (one cluster cut in two) and a hand opening 2 cm: neither box has a
    grasp, and neither has the cluster as one object; the error gives both answers."""
    depth, T = touching
    small = PlanParams().replace(gripper={"max_opening": 0.02})
    with pytest.raises(NoGraspFound) as info:
        plan_scene(scene_from_depth(depth, KINECT_V1, T), small)
    text = str(info.value)
    assert text.startswith("no grasp on any of the 2 objects")
    assert "; with every cluster one object (touching objects not split apart): " in text


def test_two_touching_known_objects_stay_two_with_a_catalogue(touching, tmp_path):
    """The touching boxes with a catalogue of each box and of one box as large as both: the
    cluster, tried whole, matches no single model, so it stays cut, and each part is its own
    box."""
    from pairgrasp.recognition import build_database
    from pairgrasp.synthetic.models import write_obj
    for name, size in (("tall", (0.05, 0.08, 0.10)), ("low", (0.06, 0.06, 0.04)),
                       ("both", (0.11, 0.08, 0.10))):
        write_obj(tmp_path / f"{name}.obj", *box(size))
    models, _ = build_database(tmp_path)
    depth, T = touching
    sp = plan_scene(scene_from_depth(depth, KINECT_V1, T), models=models)
    assert sorted(o.recognition.get("model") for o in sp.objects) == ["low", "tall"]
    tried = {row["stage"]: row for row in sp.stages}["recognised-whole"]
    assert tried["tried"] == 1 and tried["clusters"] == 0 and tried["points"] == 0


def test_no_grasp_closes_on_two_objects(touching):
    """The touching boxes: every grasp of the scene has both contacts on one box. And the rule
    itself: given each point's part, the planner never pairs contacts of two parts, even where
    the two parts together would be the best grasp."""
    depth, T = touching
    sp = plan_scene(scene_from_depth(depth, KINECT_V1, T))
    assert len(sp.grasps) > 0
    for contacts in sp.grasps.contacts:
        side = contacts[:, 0] > 0.002
        assert side[0] == side[1], contacts
    from pairgrasp import plan
    from pairgrasp.synthetic.shapes import box as box_mesh
    from pairgrasp._common import sample_surface

    v, f = box_mesh((0.02, 0.05, 0.06))
    a = sample_surface(v, f, 3000, seed=1) - [0.01, 0, 0]
    b = sample_surface(v, f, 3000, seed=2) + [0.01, 0, 0]
    pts = np.vstack([a, b])                       # a 4 x 5 x 6 cm block made of two plates
    free = plan(pts, top_k=10, params=PlanParams().replace(collision={"enabled": False}))
    assert (np.sign(free.grasps.contacts[:, 0, 0]) != np.sign(free.grasps.contacts[:, 1, 0])).any()
    labels = np.r_[np.zeros(3000, int), np.ones(3000, int)]
    apart = plan(pts, top_k=10, known=Known(labels=labels), params=PlanParams().replace(collision={"enabled": False}))
    assert len(apart.grasps) == 10
    assert (np.sign(apart.grasps.contacts[:, 0, 0]) == np.sign(apart.grasps.contacts[:, 1, 0])).all()
    assert apart.diagnostics["n_rejected_two_segments"] > 0


def test_an_object_without_grasps_does_not_stop_the_others(tmp_path):
    depth, T = _view([(*box((0.20, 0.16, 0.05)), _at(-0.16, 0)), (*box((0.04, 0.05, 0.08)), _at(0.1, 0))],
                     azimuth=0.0, elevation=60.0)
    sp = plan_scene(scene_from_depth(depth, KINECT_V1, T))
    assert len(sp.objects) == 2
    wide = [o for o in sp.objects if o.result is None]
    assert len(wide) == 1 and "too wide" in wide[0].error
    graspable = next(k for k, o in enumerate(sp.objects) if o.result is not None)
    assert len(sp.grasps) > 0 and (sp.grasp_objects == graspable).all()
    # the command line: exit 0, and the JSON says why the other has none
    save_depth_png(tmp_path / "d.png", depth, KINECT_V1)
    (tmp_path / "cam.json").write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": T.tolist()}))
    out = tmp_path / "plan.json"
    assert main(["plan", str(tmp_path / "d.png"), "--intrinsics", str(tmp_path / "cam.json"),
                 "--extrinsic", str(tmp_path / "cam.json"), "--json", str(out), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    assert doc["scene"]["target"] == "best" and len(doc["objects"]) == 2
    assert any("too wide" in (o["error"] or "") for o in doc["objects"])
    assert all(g["object"] == doc["scene"]["target_index"] for g in doc["grasps"])


@pytest.fixture(scope="module")
def three_apart():
    depth, T = _view([(*box((0.04, 0.05, 0.09)), _at(-0.12, 0.02, yaw=0.4)),
                      (*box((0.05, 0.03, 0.06)), _at(0.0, -0.03)),
                      (*box((0.03, 0.06, 0.05)), _at(0.12, 0.03, yaw=-0.7))], azimuth=0.8)
    return depth, T


def test_grasps_0_is_the_best_across_objects(three_apart, tmp_path):
    depth, T = three_apart
    # every object's five grasps in the scene's list (--top-k counts the scene's grasps)
    sp = plan_scene(scene_from_depth(depth, KINECT_V1, T), PlanParams().replace(top_k=15, top_k_per_object=5))
    assert len(sp.objects) == 3 and len(set(sp.grasp_objects.tolist())) == 3
    r = sp.ranking
    assert np.all(np.diff(r.scene_scores) <= 0)            # best first
    # the best of each object's own list, scored the same way: grasps[0] is the top of them
    for k, o in enumerate(sp.objects):
        own = r.scene_scores[r.objects == k]
        assert own.max() <= r.scene_scores[0]
        assert o.result.grasps.scores[0] == pytest.approx(r.grasps.scores[r.objects == k][0])
    assert sp.target == r.objects[0]
    # one-object targets keep the same object indices
    axis = plan_scene(scene_from_depth(depth, KINECT_V1, T),
                      PlanParams().replace(scene={"target": "axis"}, top_k=15,
                                           top_k_per_object=5))
    assert [o.size for o in axis.objects] == [o.size for o in sp.objects]
    assert (axis.grasp_objects == axis.target).all()
    # exports and the figure cover every object
    save_depth_png(tmp_path / "d.png", depth, KINECT_V1)
    (tmp_path / "cam.json").write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": T.tolist()}))
    base = ["plan", str(tmp_path / "d.png"), "--intrinsics", str(tmp_path / "cam.json"),
            "--extrinsic", str(tmp_path / "cam.json"), "--quiet", "--top-k", "15",
            "--top-k-per-object", "5"]
    assert main(base + ["--format", "graspnet", "--export", str(tmp_path / "g.npy"),
                        "--plot", str(tmp_path / "scene.png")]) == 0
    g = np.load(tmp_path / "g.npy")
    assert sorted(set(g[:, 16].astype(int).tolist())) == [0, 1, 2]
    assert (tmp_path / "scene.png").stat().st_size > 10_000


def test_an_object_under_another_counts_as_covered():
    rng = np.random.default_rng(0)
    bottom = np.c_[rng.uniform(-0.05, 0.05, (800, 2)), np.full(800, 0.02)]
    top = np.c_[rng.uniform(-0.02, 0.02, (200, 2)), np.full(200, 0.06)]
    beside = np.c_[rng.uniform(0.1, 0.14, (200, 2)), np.full(200, 0.03)]
    covered, heights = object_layers([bottom, top, beside], np.array([0.0, 0.0, 1.0, 0.0]))
    # under the 4 x 4 cm top one, widened by COVER_RADIUS: about 6 x 6 of the 10 x 10 cm
    assert covered[0] == pytest.approx(0.36, abs=0.06)
    assert covered[1] == 0.0 and covered[2] == 0.0
    assert heights == pytest.approx([0.02, 0.06, 0.03])


def _one_grasp(score, center, approach):
    """A GraspSet of one grasp: closing along x at ``center``, approaching along ``approach``."""
    import dataclasses
    from types import SimpleNamespace

    from pairgrasp._common import frame_from_axes
    from pairgrasp.method.grasps import GraspSet

    empty = GraspSet.empty()
    fields = {f.name: np.zeros((1,) + getattr(empty, f.name).shape[1:])
              for f in dataclasses.fields(GraspSet)}
    T = frame_from_axes(np.asarray(center, float), np.array([1.0, 0, 0]), np.asarray(approach, float))
    fields.update(scores=np.array([score]), poses=T, widths=np.array([0.03]),
                  centers=T[:, :3, 3], approach_axes=T[:, :3, 2], indices=np.zeros((1, 2), int))
    return SimpleNamespace(grasps=GraspSet(**fields))


def test_the_scene_ranking_puts_the_covered_object_and_the_side_grasp_later():
    """The ranking's own terms: a better-scored grasp on an object lying under another comes
    after the one on top; a grasp from the side comes after one from above."""
    from pairgrasp.method.clutter import TILT_WEIGHT, rank_scene
    from pairgrasp.config import GripperParams

    rng = np.random.default_rng(0)
    bottom = np.c_[rng.uniform(-0.05, 0.05, (800, 2)), np.full(800, 0.02)]
    top = np.c_[rng.uniform(-0.02, 0.02, (200, 2)), np.full(200, 0.06)]
    table = np.array([0.0, 0.0, 1.0, 0.0])
    down = [0.0, 0.0, -1.0]
    results = [_one_grasp(90.0, [0.04, 0.04, 0.02], down), _one_grasp(85.0, [0.0, 0.0, 0.06], down)]
    r = rank_scene(results, [bottom, top], table, GripperParams())
    assert r.objects.tolist() == [1, 0]                   # covered: 0.36 x 50 points lost
    assert r.scene_scores[1] == pytest.approx(90.0 + 10.0 * r.clearances[1] / 0.02
                                              - COVERED_WEIGHT * r.covered[0])
    far = np.c_[rng.uniform(0.3, 0.34, (200, 2)), np.full(200, 0.03)]
    side = [0.0, 1.0, 0.0]
    results = [_one_grasp(90.0, [0.0, 0.0, 0.06], side), _one_grasp(80.0, [0.32, 0.32, 0.03], down)]
    r = rank_scene(results, [top, far], table, GripperParams())
    assert r.objects.tolist() == [1, 0]                   # 90 - 20 from the side < 80 from above
    assert r.scene_scores[1] == pytest.approx(90.0 + 10.0 - TILT_WEIGHT)


def test_nothing_above_the_table_and_noise_clusters(tmp_path):
    depth, T = _view([])
    with pytest.raises(SegmentationError, match="no objects above the support plane"):
        plan_scene(scene_from_depth(depth, KINECT_V1, T))
    save_depth_png(tmp_path / "d.png", depth, KINECT_V1)
    (tmp_path / "cam.json").write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": T.tolist()}))
    assert main(["plan", str(tmp_path / "d.png"), "--intrinsics", str(tmp_path / "cam.json"),
                 "--extrinsic", str(tmp_path / "cam.json"), "--quiet"]) == 2
    # hundreds of specks a few centimetres above the table beside one box: dropped, counted
    depth, T = _view([(*box((0.04, 0.05, 0.08)), _at(0.0, 0.0))])
    scene = scene_from_depth(depth, KINECT_V1, T)
    rng = np.random.default_rng(1)
    specks = np.c_[rng.uniform(-0.15, 0.15, (400, 2)), rng.uniform(0.02, 0.15, 400)]
    specks = specks[np.linalg.norm(specks[:, :2], axis=1) > 0.08]
    noisy = type(scene)(points=np.vstack([scene.points, specks]), frame=scene.frame,
                        camera_position=scene.camera_position, camera_axis=scene.camera_axis,
                        is_depth_image=True, single_view=False)
    sp = plan_scene(noisy, PlanParams().replace(scene={"denoise": "none"}))
    stages = {r["stage"]: r for r in sp.stages}
    assert stages["cluster"]["dropped_small"] >= 200 and len(sp.objects) == 1


def test_clutter_round_ends_by_the_rules():
    pytest.importorskip("pybullet")
    from pairgrasp.sim.clutter import MAX_FAILURES, baseline_grasp, run_round

    rec = run_round(["random:10", "random:20", "random:30"], "packed", 4)
    outcomes = [a["outcome"] for a in rec["attempts"]]
    assert rec["placed"] >= 1 and rec["removed"] == outcomes.count("success")
    assert rec["removed"] + rec["left"] <= rec["placed"]
    # never more failures in a row than allowed, and the last attempt says why the round ended
    run = 0
    for o in outcomes:
        run = 0 if o == "success" else run + 1
        assert run <= MAX_FAILURES
    assert rec["left"] == 0 or outcomes[-1] == "no grasp" or run == MAX_FAILURES
    # every executed attempt of pairgrasp's records the grasp it executed, with its measures
    tried = [a for a in rec["attempts"] if a["outcome"] != "no grasp"]
    assert tried and all(a["grasp"]["pose"] == a["pose"] for a in tried)
    assert all(0.0 < a["grasp"]["width"] <= 0.085 and len(a["grasp"]["scene_tier"]) == 3
               for a in tried)
    # the same seed: the same placement and cameras for the baseline
    base = run_round(["random:10", "random:20", "random:30"], "packed", 4, method="baseline")
    assert base["placed"] == rec["placed"] and base["camera"] == rec["camera"]
    assert not any("grasp" in a for a in base["attempts"])
    assert baseline_grasp is not None
    # a second camera: opposite the first, the same placement, and the round still by the rules
    two = run_round(["random:10", "random:20", "random:30"], "packed", 4, cameras=2)
    assert two["placed"] == rec["placed"] and two["cameras"][0] == rec["camera"]
    assert len(two["cameras"]) == 2 and two["cameras"][1][2][3] == pytest.approx(rec["camera"][2][3])
    assert two["removed"] == [a["outcome"] for a in two["attempts"]].count("success") >= 1


def test_each_attempt_records_whether_its_scene_was_at_rest(monkeypatch):
    """An attempt's at_rest is settle's verdict on the scene the camera then looked at (the
    first on the dropped objects, each later one on the scene after the grasp before it); the
    summary counts the attempts that looked at a moving scene and the table says so."""
    pytest.importorskip("pybullet")
    from pairgrasp.sim import clutter
    from pairgrasp.sim.world import settle

    names = ["random:10", "random:20", "random:30"]
    rec = clutter.run_round(names, "packed", 4)
    assert rec["attempts"] and all(a["at_rest"] is True for a in rec["attempts"])
    # one physics step for every settle: the objects are still falling onto the table
    monkeypatch.setattr(clutter, "settle", lambda cid, bodies, **kw: settle(cid, bodies,
                                                                             max_steps=1))
    moved = clutter.run_round(names, "packed", 4)
    assert moved["attempts"] and all(a["at_rest"] is False for a in moved["attempts"])
    row = clutter._method_row("pairgrasp", [rec, moved])
    assert row["moving"] == len(moved["attempts"])
    report = {"scenario": "packed", "mode": "hand", "rounds": 2, "per_round": 3, "seed": 4,
              "summary": [row]}
    assert (f"in {row['moving']} of its attempts the scene was still moving"
            in clutter.clutter_table(report))
    assert "still moving" not in clutter.clutter_table(
        {**report, "summary": [clutter._method_row("pairgrasp", [rec])]})


def test_clutter_rounds_take_the_eased_hand_and_say_so_and_no_other_condition(tmp_path, capsys):
    """--scenario with --conditions eased: the rounds run by their rules with the eased hand and
    the report says eased; any other condition is a one-line error (the rounds keep their own
    protocol)."""
    pytest.importorskip("pybullet")
    import json

    from pairgrasp.app.cli import main
    from pairgrasp.sim.cell import CLUTTER, EASED, variant
    from pairgrasp.sim.clutter import Rounds, run_clutter

    report = run_clutter(Rounds("packed", 1, 3, seed=4, methods=("pairgrasp",),
                                cell=variant(CLUTTER, EASED),
                                pool=("random:10", "random:20", "random:30")))
    assert report["eased"] is True and report["summary"][0]["rounds"] == 1
    rec = report["rounds_detail"][0]
    assert rec["removed"] == [a["outcome"] for a in rec["attempts"]].count("success")
    base = ["benchmark", "--scenario", "packed", "--rounds", "1", "--per-round", "3",
            "--objects", "random:10,random:20,random:30", "--no-baseline", "--out", str(tmp_path)]
    capsys.readouterr()                                 # (the run's progress line)
    assert main(base + ["--conditions", "tips-10mm"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "clutter rounds take --conditions nominal, eased" in err[0]
    assert "camera-low" in err[0]
    assert main(base + ["--conditions", "eased"]) == 0
    doc = json.loads((tmp_path / "clutter.json").read_text())[0]
    assert doc["eased"] is True and doc["condition"] == "clutter+eased"
    # a camera pose: the protocol's hand, the camera drawn from that range (here 20-35 degrees)
    assert main(base + ["--conditions", "camera-low"]) == 0
    doc = json.loads((tmp_path / "clutter.json").read_text())[0]
    assert doc["condition"] == "clutter+camera-low" and doc["eased"] is False
    cam = np.array(doc["rounds_detail"][0]["camera"])[:3, 3] - [0.0, 0.0, 0.04]
    assert 20 - 1e-6 <= np.degrees(np.arcsin(cam[2] / np.linalg.norm(cam))) <= 35 + 1e-6
    # the eased hand is the one that executes: the same grasp in two identical rounds' worlds
    # moves the held object along another path (the lift and shake start and stop at rest)
    from pairgrasp.sim.clutter import build_round, execute_in_clutter, pairgrasp_grasp, target_body
    from pairgrasp.sim.world import pybullet, random_camera, render

    p, _ = pybullet()
    ends = {}
    for eased, cell in ((False, CLUTTER), (True, variant(CLUTTER, EASED))):
        rng = np.random.default_rng(4)
        cid, table, bodies, _ = build_round(["random:10", "random:20", "random:30"], "packed", rng)
        try:
            T_cam = random_camera(rng, [0.0, 0.0, 0.04])
            depth, _, seg = render(cid, T_cam, seed=4, segmentation=True)
            T, why, _ = pairgrasp_grasp([(depth, T_cam)], PlanParams())
            assert T is not None, why
            target = target_body(seg, T, T_cam, bodies)
            outcome, _, held = execute_in_clutter(cid, table, bodies, target, PlanParams(), T,
                                                  cell=cell)
            assert outcome == "success" and held == [target]
            ends[eased] = np.array(p.getBasePositionAndOrientation(target, physicsClientId=cid)[0])
        finally:
            p.disconnect(cid)
    assert np.linalg.norm(ends[True] - ends[False]) > 1e-6


def test_grasps_on_the_fingertips_come_after_every_other_grasp_of_the_scene():
    """Object 0's only grasp has its contacts 5 mm inside the fingertips (a last resort); object
    1's grasp scores lower but holds with the pads: it comes first."""
    import dataclasses
    from types import SimpleNamespace

    from pairgrasp.method.grasps import GraspSet

    g = PlanParams().gripper

    def one(score, offset, x):
        T = np.eye(4)
        T[:3, :3] = np.diag([1.0, -1.0, -1.0])          # from straight above
        T[:3, 3] = [x, 0.0, 0.05]
        empty = GraspSet.empty()
        f = {k.name: np.zeros((1,) + getattr(empty, k.name).shape[1:],
                              dtype=getattr(empty, k.name).dtype) for k in dataclasses.fields(empty)}
        f.update(poses=T[None], scores=np.array([score]), widths=np.array([0.03]),
                 depth_offsets=np.array([offset]), approach_axes=T[None, :3, 2])
        return SimpleNamespace(grasps=GraspSet(**f))

    clouds = [np.random.default_rng(k).normal([0.3 * k, 0, 0.03], 0.01, (200, 3)) for k in (0, 1)]
    results = [one(95.0, -(g.tip_depth - 0.005), 0.0), one(70.0, -0.01, 0.3)]
    plane = np.array([0.0, 0.0, 1.0, 0.0])
    assert list(rank_scene(results, clouds, plane, g, pad_overlap=0.010).objects) == [1, 0]
    assert list(rank_scene(results, clouds, plane, g).objects) == [0, 1]


def _two_apart(column: str, graded: list) -> tuple[list, list, np.ndarray]:
    """Two objects 0.3 m apart, one grasp each from straight above: ``graded`` gives each its
    (score, value of the GraspSet ``column``); (results, clouds, support plane)."""
    import dataclasses
    from types import SimpleNamespace

    results = []
    for k, (score, value) in enumerate(graded):
        one = _one_grasp(score, [0.3 * k, 0.0, 0.05], [0.0, 0.0, -1.0]).grasps
        results.append(SimpleNamespace(grasps=dataclasses.replace(one, **{column: np.array([value])})))
    clouds = [np.random.default_rng(k).normal([0.3 * k, 0, 0.03], 0.01, (200, 3)) for k in (0, 1)]
    return results, clouds, np.array([0.0, 0.0, 1.0, 0.0])


def test_grasps_needing_more_than_the_safe_friction_come_after_the_others():
    """Object 0's grasp scores higher but needs mu 0.6; object 1's needs 0.1: with the safe
    friction 0.4 object 1 comes first, without a limit the scores decide."""
    g = PlanParams().gripper
    results, clouds, plane = _two_apart("mu_required", [(95.0, 0.6), (70.0, 0.1)])
    assert list(rank_scene(results, clouds, plane, g, safe_friction=0.4).objects) == [1, 0]
    assert list(rank_scene(results, clouds, plane, g).objects) == [0, 1]


def test_a_grasp_far_from_its_centre_of_mass_is_a_last_resort_across_the_scene():
    """Piece 0's grasp scores higher but lies 0.12 m from the centre of mass (strategy hold's
    lever arm); piece 1's lies 0.02 m from it: with arm_scale 0.1 piece 1 comes first, as in an
    object's own depth tier; without a scale the scores decide."""
    from pairgrasp.output.report import scene_reason

    g = PlanParams().gripper
    results, clouds, plane = _two_apart("lever_arms", [(80.0, 0.12), (70.0, 0.02)])
    far = rank_scene(results, clouds, plane, g, arm_scale=0.1)
    assert list(far.objects) == [1, 0] and far.scene_tiers[:, 0].tolist() == [0, 1]
    assert scene_reason(far, 1).startswith("scene tier 1.0.0 (lever arm 120 mm >= 100)")
    assert list(rank_scene(results, clouds, plane, g).objects) == [0, 1]


def test_a_scene_gets_the_full_search_before_it_has_no_grasp(three_apart):
    """Each object of a scene gets a short search (collision.scene_max_pairs pairs); when none of
    them finds a grasp, every object is searched again with collision.max_pairs before the
    scene is given up. Here a robot that refuses the first 2,000 poses it is asked about makes
    every short search fail."""
    depth, T = three_apart
    scene = scene_from_depth(depth, KINECT_V1, T)
    params = PlanParams().replace(collision={"scene_max_pairs": 2})
    asked = []

    def reach(pose):
        asked.append(1)
        return len(asked) > 2000

    sp = plan_scene(scene, params, reach=reach)
    stages = [r["stage"] for r in sp.stages]
    assert "plan-full-search" in stages and len(sp.grasps) > 0
    short = next(r for r in sp.stages if r["stage"] == "plan")
    assert short["points"] > 0
    asked.clear()
    with pytest.raises(NoGraspFound):       # the same robot with no full search to fall back on
        plan_scene(scene, params.replace(collision={"max_pairs": 2}), reach=reach)


def test_each_object_of_a_scene_gets_boundary_scene_sections(three_apart):
    """When every object of a frame is planned, each gets boundary.scene_sections cross-sections
    (0 by default: the footprint only), not boundary.sections; one object alone gets
    boundary.sections."""
    depth, T = three_apart
    scene = scene_from_depth(depth, KINECT_V1, T)

    def sections(params):
        sp = plan_scene(scene, params)
        assert len(sp.objects) == 3
        return [o.result.diagnostics.get("n_sections", 0) for o in sp.objects if o.result]

    assert sections(PlanParams()) == [0, 0, 0]
    assert all(n > 0 for n in sections(PlanParams().replace(boundary={"scene_sections": 4})))
    one = plan_scene(scene, PlanParams().replace(scene={"target": "axis"}))
    assert one.result.diagnostics["n_sections"] > 0


def test_a_small_part_cut_from_a_cluster_joins_its_most_linked_neighbour():
    """convexity._absorb_small: a part under min_part points joins the neighbouring part it
    shares the most point links with; a part with no neighbour stays; big parts stay apart."""
    from pairgrasp.perception.convexity import _absorb_small

    lab = np.repeat([0, 1, 2, 3], [500, 300, 50, 30])
    start = np.cumsum([0, 500, 300, 50])
    # part 2 touches part 1 along 20 point pairs and part 0 along 5; part 3 touches nothing;
    # parts 0 and 1 along 40
    pairs = np.array([[start[2] + i, start[1] + i] for i in range(20)]
                     + [[start[2] + i, start[0] + i] for i in range(5)]
                     + [[start[0] + i, start[1] + 100 + i] for i in range(40)])
    groups = _absorb_small([[0], [1], [2], [3]], pairs, lab, 100)
    assert sorted(sorted(g) for g in groups) == [[0], [1, 2], [3]]
    assert _absorb_small([[0], [1], [2], [3]], pairs, lab, 0) == [[0], [1], [2], [3]]


@pytest.mark.parametrize("field, limit, small, large", [
    ("pad_patches", {"min_pad_patch": 100e-6}, 40e-6, 200e-6)])
def test_grasps_with_small_pad_patches_come_after_the_others_across_the_scene(field, limit, small,
                                                                              large):
    """Object 0's grasp scores higher, but its pads press on 40 mm^2 of seen surface; object 1's
    on 200 mm^2: with min_pad_patch 100 mm^2 object 1 comes first, without it the scores decide;
    a value not measured (nan) is not small. (A small touch inset, collision.min_touch_inset,
    orders an object's own grasps only: test_hold.py.)"""
    import dataclasses
    from types import SimpleNamespace

    g = PlanParams().gripper
    results = []
    for k, (score, value) in enumerate([(95.0, small), (70.0, large)]):
        one = _one_grasp(score, [0.3 * k, 0.0, 0.05], [0.0, 0.0, -1.0]).grasps
        results.append(SimpleNamespace(grasps=dataclasses.replace(one, **{field: np.array([value])})))
    clouds = [np.random.default_rng(k).normal([0.3 * k, 0, 0.03], 0.01, (200, 3)) for k in (0, 1)]
    plane = np.array([0.0, 0.0, 1.0, 0.0])
    assert list(rank_scene(results, clouds, plane, g, **limit).objects) == [1, 0]
    assert list(rank_scene(results, clouds, plane, g).objects) == [0, 1]
    results[0] = SimpleNamespace(grasps=dataclasses.replace(results[0].grasps,
                                                            **{field: np.array([np.nan])}))
    assert list(rank_scene(results, clouds, plane, g, **limit).objects) == [0, 1]


def test_each_objects_own_order_is_kept_in_the_scene_list():
    """An object's planner puts a grasp it demoted (e.g. a pad landing where the camera saw no
    free space) after its others, whatever its score: the scene list keeps that order, and still
    interleaves the objects by score (object 1's 85 between object 0's 80 and its demoted 95)."""
    import dataclasses
    from types import SimpleNamespace

    from pairgrasp.method.grasps import GraspSet

    g = PlanParams().gripper
    sets = []
    for k, scores in enumerate([(90.0, 80.0, 95.0), (85.0,)]):
        one = [_one_grasp(s, [0.3 * k, 0.01 * j, 0.05], [0.0, 0.0, -1.0]).grasps
               for j, s in enumerate(scores)]
        sets.append(SimpleNamespace(grasps=GraspSet.concatenate(one)))
    clouds = [np.random.default_rng(k).normal([0.3 * k, 0, 0.03], 0.01, (200, 3)) for k in (0, 1)]
    r = rank_scene(sets, clouds, np.array([0.0, 0.0, 1.0, 0.0]), g)
    assert list(r.objects) == [0, 1, 0, 0]
    assert list(r.grasps.scores) == [90.0, 85.0, 80.0, 95.0]
    assert np.all(np.diff(r.scene_scores) <= 0)


def test_finger_clearance_measures_the_room_beside_the_fingers():
    """A wall 8 mm beside the +x finger's outer face (the fingers opened to the width + 2 x the
    cap) leaves 8 mm of room; an object far away changes nothing, and alone leaves the cap."""
    from scipy.spatial import cKDTree

    from pairgrasp.method.clutter import CLEARANCE_CAP, finger_clearance
    from pairgrasp.config import GripperParams
    from pairgrasp.reach.collision import frame_from_axes

    g = GripperParams()
    T = frame_from_axes(np.zeros(3), np.array([1.0, 0, 0]), np.array([0.0, 0, -1.0]))
    width = 0.03
    outer = min(g.max_opening, width + 2 * CLEARANCE_CAP) / 2 + g.finger_width
    y, z = np.meshgrid(np.linspace(-0.05, 0.05, 101), np.linspace(-0.08, 0.05, 131))
    wall = np.column_stack([np.full(y.size, outer + 0.008), y.ravel(), z.ravel()])
    far = wall + [0.5, 0, 0]
    near_room = finger_clearance(T, [width], g, [cKDTree(wall), cKDTree(far)])
    assert near_room[0] == pytest.approx(0.008, abs=1e-9)
    assert finger_clearance(T, [width], g, [cKDTree(far)])[0] == CLEARANCE_CAP
    two = finger_clearance(np.stack([T[0], T[0]]), [width, width], g, [cKDTree(wall)])
    assert np.allclose(two, 0.008)


def test_top_k_is_the_number_of_grasps_the_scene_returns(tmp_path):
    """--top-k counts the scene's list (across its objects), best first; grasps[0] is the same."""
    import json
    from pathlib import Path

    from pairgrasp.app.cli import main

    fixtures = Path(__file__).resolve().parent / "fixtures"
    cam = str(fixtures / "frame_camera.json")
    docs = {}
    for k in (1, 4):
        out = tmp_path / f"top{k}.json"
        assert main(["plan", str(fixtures / "frame.png"), "--intrinsics", cam, "--extrinsic", cam,
                     "--top-k", str(k), "--quiet", "--json", str(out)]) == 0
        docs[k] = json.loads(out.read_text())
    assert len(docs[1]["objects"]) > 1 and len(docs[1]["grasps"]) == 1
    assert len(docs[4]["grasps"]) == 4
    assert docs[1]["grasps"][0]["pose"] == docs[4]["grasps"][0]["pose"]


def test_the_json_echoes_the_configured_values_under_their_own_names(tmp_path):
    """A scene of several objects plans each with a shorter search (collision.scene_max_pairs):
    the JSON's collision.max_pairs is the configured one, the per-object value beside it."""
    import json
    from pathlib import Path

    from pairgrasp.app.cli import main

    fixtures = Path(__file__).resolve().parent / "fixtures"
    cam = str(fixtures / "frame_camera.json")
    out = tmp_path / "plan.json"
    assert main(["plan", str(fixtures / "frame.png"), "--intrinsics", cam, "--extrinsic", cam,
                 "--top-k", "3", "--quiet", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert len(doc["objects"]) > 1
    defaults = PlanParams()
    assert doc["collision"]["max_pairs"] == defaults.collision.max_pairs
    assert doc["collision"]["max_pairs_per_object"] == defaults.collision.scene_max_pairs
    assert doc["top_k"] == 3 and doc["top_k_per_object"] == 3 and len(doc["grasps"]) == 3


def test_a_fingertip_never_goes_down_where_a_neighbour_hides_the_space():
    """A low box behind a tall one, seen over it: the space between them is hidden from the
    camera by the tall box. With the defaults (the unseen-landing tier off) the pose search still
    rejects the poses whose fingertip would go down there, and says how many."""
    depth, T = _view([(*box((0.03, 0.10, 0.12)), _at(0.06, 0)),
                      (*box((0.05, 0.05, 0.04)), _at(-0.005, 0))], azimuth=0.0, elevation=65.0)
    sp = plan_scene(scene_from_depth(depth, KINECT_V1, T), PlanParams(), all_objects=True)
    low = min(sp.objects, key=lambda o: o.centroid[2])
    assert abs(low.centroid[0] + 0.005) < 0.02 and low.result is not None
    assert low.result.diagnostics["n_rejected_hidden"] >= 1
    assert len(low.result.grasps) >= 1


def test_a_clutter_cell_is_the_protocols_unless_the_condition_changes_what_it_carries():
    """clutter_cell: a condition that changes none of the easing and the camera (nominal, and
    full-pads, now nominal's alias) gives the protocol's own cell; eased carries its easing."""
    from pairgrasp.sim.cell import CLUTTER
    from pairgrasp.sim.clutter import clutter_cell

    assert clutter_cell("nominal") == CLUTTER and clutter_cell("full-pads") == CLUTTER
    eased = clutter_cell("eased")
    assert eased.eased and eased.name == "clutter+eased" and eased.grip_force == CLUTTER.grip_force
