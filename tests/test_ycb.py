"""Real objects in the simulation (sim/ycb.py): folders in the pybullet-object-models layout, and
the flip rate between two runs whose hand descriptions differ, and the ceiling of a run of several
ranks."""
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")

from pairgrasp.errors import InvalidParameter
from pairgrasp.sim import ycb
from pairgrasp.app.parallel import QUIET
from pairgrasp.sim.benchmark import Study, ceiling, flips, object_set, run_benchmark, summary_table
from pairgrasp.sim.cell import CONDITIONS, NOMINAL

URDF = """<?xml version="1.0" ?>
<robot name="model.urdf">
  <link name="baseLink">
    <inertial>
      <origin rpy="0 0 0" xyz="{com}"/>
      <mass value="{mass}"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
    <visual><geometry><mesh filename="{visual}" scale="1 1 1"/></geometry></visual>
    <collision><geometry><mesh filename="collision.obj" scale="1 1 1"/></geometry></collision>
  </link>
</robot>
"""


def box_obj(size) -> str:
    """A closed box mesh (OBJ text) centred on the origin, its faces wound outward (the renderer
    culls the back faces)."""
    hx, hy, hz = (s / 2 for s in size)
    v = [(x, y, z) for x in (-hx, hx) for y in (-hy, hy) for z in (-hz, hz)]
    faces = [(2, 4, 3, 1), (7, 8, 6, 5), (5, 6, 2, 1), (4, 8, 7, 3), (3, 7, 5, 1), (6, 8, 4, 2)]
    return "".join(f"v {x} {y} {z}\n" for x, y, z in v) + \
        "".join("f " + " ".join(map(str, f)) + "\n" for f in faces)


def write_object(root: Path, name: str, *, mass=0.3, size=(0.05, 0.04, 0.09), visual="visual.obj",
                 write_visual=True, com=(0.0, 0.0, 0.0)) -> Path:
    d = root / name
    d.mkdir(parents=True)
    (d / "collision.obj").write_text(box_obj(size))
    if write_visual:
        (d / visual).write_text(box_obj(size))
    (d / "model.urdf").write_text(URDF.format(mass=mass, visual=visual,
                                              com=" ".join(map(str, com))))
    return d


def test_a_folder_of_objects_loads_each_with_the_mass_of_its_urdf(tmp_path):
    from pairgrasp.sim.world import build_world, pybullet

    write_object(tmp_path, "BoxB", mass=0.25)
    write_object(tmp_path, "BoxA", mass=0.4)
    (tmp_path / "not-an-object").mkdir()
    names = object_set(f"ycb:{tmp_path}")
    assert [ycb.label(n) for n in names] == ["BoxA", "BoxB"]
    assert object_set(f"ycb:{tmp_path}/BoxB,box") == [names[1], "box"]
    p, _ = pybullet()
    w = build_world(names[0], np.random.default_rng(0))
    try:
        assert w.object_mass == pytest.approx(0.4)
        # dropped from its own height onto the table: it rests on it, not inside it
        lo, hi = p.getAABB(w.obj, physicsClientId=w.client)
        assert -0.003 < lo[2] < 0.01 and hi[2] > 0.035
    finally:
        p.disconnect(w.client)


def test_a_trial_records_the_objects_centre_of_mass_and_the_grasps_true_lever_arm(tmp_path):
    """object_com is the URDF's centre of mass where the object came to rest (15 mm off the box's
    middle here), not the mesh's middle; true_lever_arm the executed grasp's horizontal distance
    to it."""
    from pairgrasp.sim.trial import run_trial
    from pairgrasp.sim.world import build_world, pybullet

    write_object(tmp_path, "Heavy", size=(0.03, 0.06, 0.08), com=(0.0, 0.015, 0.0))
    name = object_set(f"ycb:{tmp_path}")[0]
    trial, _ = run_trial(name, 7)
    assert trial.grasp, trial.detail
    p, _ = pybullet()
    w = build_world(name, np.random.default_rng(7))       # the trial's world, built again
    try:
        lo, hi = p.getAABB(w.obj, physicsClientId=w.client)
        middle = (np.array(lo) + np.array(hi)) / 2
    finally:
        p.disconnect(w.client)
    com = np.array(trial.object_com)
    assert np.linalg.norm(com - middle) == pytest.approx(0.015, abs=0.003)
    centre = np.array(trial.grasp["pose"])[:3, 3]
    assert trial.true_lever_arm == pytest.approx(np.hypot(*(com - centre)[:2]))
    assert trial.to_dict()["true_lever_arm"] == trial.true_lever_arm
    # the grasp's own measures as the planner gave them, its height from the centre of mass too
    assert 0.0 <= trial.grasp["height_arm"] < 0.1 and trial.grasp["lever_arm"] >= 0.0


def test_a_bad_object_folder_is_a_one_line_error_naming_what_is_missing(tmp_path):
    write_object(tmp_path, "NoVisual", write_visual=False)
    with pytest.raises(InvalidParameter, match="names the mesh 'visual.obj', which is not in"):
        object_set(f"ycb:{tmp_path}/NoVisual")
    write_object(tmp_path / "m", "Massless", mass=0.0)
    with pytest.raises(InvalidParameter, match="no positive <inertial><mass>"):
        object_set(f"ycb:{tmp_path}/m")
    with pytest.raises(InvalidParameter, match="no such folder"):
        object_set(f"ycb:{tmp_path}/nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InvalidParameter, match="holds no object folder"):
        object_set(f"ycb:{tmp_path}/empty")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "model.urdf").write_text("<robot><link")
    with pytest.raises(InvalidParameter, match="not readable URDF"):
        object_set(f"ycb:{tmp_path}/broken")


def test_the_described_hand_cells_change_only_what_the_planner_is_told():
    from pairgrasp.config import GripperParams

    g = GripperParams()
    told = CONDITIONS["hand-2mm"].described(g)
    assert told.finger_width == pytest.approx(g.finger_width - 0.002)
    assert told.finger_thickness == pytest.approx(g.finger_thickness - 0.002)
    assert told.palm_width == pytest.approx(g.palm_width - 0.002)
    assert told.max_opening == g.max_opening and told.finger_length == g.finger_length
    assert CONDITIONS["hand+2mm"].described(g).palm_span == pytest.approx(g.palm_span + 0.002)
    assert NOMINAL.described(g) is g
    # the hand that executes is the configured one in both
    assert CONDITIONS["hand-2mm"].real_gripper(g) is g


def test_the_flip_rate_pairs_two_stored_runs_trial_by_trial(tmp_path):
    a = run_benchmark(Study(["box", "random:3", "mug"], 3, ["hold"], seed=11), spread=QUIET)
    b = run_benchmark(Study(["box", "random:3", "mug"], 3, ["hold"], seed=11,
                            cells=(CONDITIONS["friction-0.5"],)), spread=QUIET)
    for name, r in (("a", a), ("b", b)):
        (tmp_path / f"{name}.json").write_text(json.dumps(r))
    a, b = (json.loads((tmp_path / f"{n}.json").read_text()) for n in "ab")
    f = flips(a["trials"], b["trials"])
    ok_a = [x["outcome"] == "success" for x in a["trials"]]
    ok_b = [x["outcome"] == "success" for x in b["trials"]]
    assert f["pairs"] == 3
    assert f["won"] == sum(v and not u for u, v in zip(ok_a, ok_b))
    assert f["lost"] == sum(u and not v for u, v in zip(ok_a, ok_b))
    assert f["flipped"] == f["won"] + f["lost"] and f["share"] == f["flipped"] / 3
    assert f["pairs_fit"] == sum(x["fits"] for x in a["trials"])
    assert flips(a["trials"], a["trials"])["flipped"] == 0
    # a trial without its pair is left out
    assert flips(a["trials"], b["trials"][:2])["pairs"] == 2


def _trial(seed, ok, fits=True, obj="ycb:X"):
    return {"object": obj, "seed": seed, "strategy": "hold", "grasp_rank": 0,
            "outcome": "success" if ok else "dropped on lift", "fits": fits}


def test_the_flip_rate_counts_the_objects_that_fit_apart():
    # four pairs: seeds 1 and 2 fit (1 flips), seeds 3 and 4 do not (both flip); seed 5 unpaired
    a = [_trial(1, True), _trial(2, True), _trial(3, True, False), _trial(4, False, False),
         _trial(5, True)]
    b = [_trial(1, False), _trial(2, True), _trial(3, False, False), _trial(4, True, False)]
    f = flips(a, b)
    assert (f["pairs"], f["flipped"], f["won"], f["lost"]) == (4, 3, 1, 2)
    assert (f["pairs_fit"], f["flipped_fit"]) == (2, 1) and f["share_fit"] == 0.5
    # a record without "fits" (written before it existed) counts as fitting
    old = [{k: v for k, v in x.items() if k != "fits"} for x in a]
    assert flips(old, b)["pairs_fit"] == 4


def test_the_ceiling_counts_frames_where_a_lower_rank_held():
    # frame 1: the first grasp dropped, the second held; frame 2: both held; frame 3 (its object
    # wider than the opening): neither held; another condition is a row of its own
    rank = lambda x, r: {**x, "grasp_rank": r}  # noqa: E731
    trials = [rank(_trial(1, False), 0), rank(_trial(1, True), 1),
              rank(_trial(2, True), 0), rank(_trial(2, True), 1),
              rank(_trial(3, False, False), 0), rank(_trial(3, False, False), 1),
              {**rank(_trial(1, False), 0), "condition": "friction-0.5"}]
    rows = {r["condition"]: r for r in ceiling(trials)}
    assert rows.keys() == {"nominal", "friction-0.5"}
    assert {k: rows["nominal"][k] for k in ("ranks", "frames", "first", "any")} == \
        {"ranks": 2, "frames": 3, "first": 1, "any": 2}
    assert (rows["nominal"]["frames_fit"], rows["nominal"]["first_fit"],
            rows["nominal"]["any_fit"]) == (2, 1, 2)
    assert (rows["friction-0.5"]["frames"], rows["friction-0.5"]["any"]) == (1, 0)


def test_a_run_of_several_ranks_reports_its_ceiling():
    report = run_benchmark(Study(["box"], 1, ["hold"], seed=3, ranks=(0, 1)), spread=QUIET)
    (row,) = report["ceiling"]
    assert row["ranks"] == 2 and row["frames"] == 1
    assert row["any"] == any(t["outcome"] == "success" for t in report["trials"])
    assert "the most a re-ranking of them reaches" in summary_table(report)
    single = run_benchmark(Study(["box"], 1, ["hold"], seed=3), spread=QUIET)
    assert "ceiling" not in single


def test_the_summary_counts_a_no_grasp_on_an_object_that_does_not_fit_as_right():
    """right: a success, or "no grasp" where the object did not fit the opening; a no grasp on
    an object that fit, or a drop on one that did not, is not."""
    from pairgrasp.sim.benchmark import Study, _report, summary_table

    rows = [_trial(1, True), _trial(2, False), _trial(3, False, False), _trial(4, True, False),
            _trial(5, True), _trial(6, True)]
    rows[2]["outcome"] = rows[5]["outcome"] = "no grasp"      # 3 does not fit, 6 fits
    for x in rows:
        x.update(condition="nominal", planning_ms=1.0)
    row = _report(rows, Study(["ycb:X"], 6, ["hold"]), 0.0)["summary"][0]
    assert (row["successes"], row["right"], row["fits"]) == (3, 4, 4)
    assert row["right_rate"] == pytest.approx(4 / 6)
    assert "right 66.7% (a success, or no grasp where it did not fit)" in \
        summary_table(_report(rows, Study(["ycb:X"], 6, ["hold"]), 0.0))
    assert row["moving"] == 0 and "still moving" not in \
        summary_table(_report(rows, Study(["ycb:X"], 6, ["hold"]), 0.0))
    rows[1]["at_rest"] = False                     # its object never came to rest
    report = _report(rows, Study(["ycb:X"], 6, ["hold"]), 0.0)
    assert report["summary"][0]["moving"] == 1
    assert "in 1 of the 6 trials the object was still moving" in summary_table(report)


def test_link_pose_is_the_urdf_links_frame_not_its_centre_of_mass(tmp_path):
    """pybullet reports a body's inertial frame; sim.world.link_pose gives the URDF link's frame
    (the frame its meshes are in: recognition's and bench_completion's truth), here 15 mm from
    the centre of mass, wherever the body was put."""
    from scipy.spatial.transform import Rotation

    from pairgrasp.sim.world import connect, link_pose, pybullet

    folder = write_object(tmp_path, "Offset", com=(0.015, 0.0, 0.0))
    p, _ = pybullet()
    cid = connect()
    try:
        turn = Rotation.from_euler("z", 0.7)
        body = p.loadURDF(str(folder / "model.urdf"), [0.1, 0.2, 0.3], turn.as_quat().tolist(),
                          physicsClientId=cid)
        T = link_pose(cid, body)
        np.testing.assert_allclose(T[:3, 3], [0.1, 0.2, 0.3], atol=1e-6)
        np.testing.assert_allclose(T[:3, :3], turn.as_matrix(), atol=1e-6)
        com = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0]
        np.testing.assert_allclose(com, T[:3, :3] @ [0.015, 0.0, 0.0] + T[:3, 3], atol=1e-6)
    finally:
        p.disconnect(cid)


def test_simulate_names_its_files_after_a_real_objects_folder(tmp_path, capsys):
    """`pairgrasp simulate --object ycb:DIR/NAME` writes NAME's PNG and JSON into --out (the
    object's path is not part of the file name)."""
    from pairgrasp.app.cli import _file_stem, main

    write_object(tmp_path / "objects", "BoxA", size=(0.03, 0.05, 0.07))
    out = tmp_path / "out"
    rc = main(["simulate", "--object", f"ycb:{tmp_path / 'objects' / 'BoxA'}", "--seed", "3",
               "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["ycb_BoxA_seed3_hold.json",
                                                     "ycb_BoxA_seed3_hold.png"]
    assert json.loads((out / "ycb_BoxA_seed3_hold.json").read_text())["object"].endswith("BoxA")
    assert _file_stem("random:7") == "random_7" and _file_stem("mug") == "mug"
    assert _file_stem("ycb:C:\\objs\\Pear\\") == "ycb_Pear"
