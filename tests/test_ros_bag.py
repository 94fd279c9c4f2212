"""ROS bags in, grasps out: bags written with rosbags (ROS 1, ROS 2 sqlite3 and mcap; raw and
compressedDepth) from synthetic depth frames with a tf chain of static and moving links; the
grasps equal the PNG path's; the output bag holds the grasps at the frames' stamps; bad bags
are one-line errors that leave no output behind."""
import json

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.highlevel import AnyReader  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from pairgrasp.app.cli import main  # noqa: E402
from pairgrasp.errors import CameraError  # noqa: E402
from pairgrasp.perception.camera import KINECT_V1, Intrinsics, save_depth_png  # noqa: E402
from pairgrasp.perception.ros_bag import BagSource, BagTopics, Selection  # noqa: E402
from pairgrasp.perception.ros_tf import TF_TOLERANCE, TfTree  # noqa: E402
from pairgrasp.synthetic.bags import BagCamera, DepthFrame, write_depth_bag  # noqa: E402
from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene  # noqa: E402
from pairgrasp.synthetic.shapes import box, revolving_body  # noqa: E402

T0 = 1_700_000_000_000_000_000        # the first frame's stamp, ns
PERIOD = 100_000_000                  # 10 frames per second


@pytest.fixture(scope="module")
def frames():
    scene, _ = tabletop_scene([box((0.04, 0.05, 0.10)), revolving_body(0.55)], seed=3)
    out = []
    for k in range(4):                # the camera moves between frames: a moving tf link
        T = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), -0.3 + 0.15 * k)
        out.append(DepthFrame(T0 + k * PERIOD, scene.render(T, KINECT_V1, seed=k), T))
    return tuple(out)


def _bag(tmp_path, frames, kind="ros2-mcap", encoding="16UC1", **camera):
    name = tmp_path / (f"{kind}-{encoding}" + (".bag" if kind == "ros1" else ""))
    return write_depth_bag(name, BagCamera(frames, KINECT_V1, **camera), kind=kind,
                           encoding=encoding)


@pytest.mark.parametrize("kind", ["ros1", "ros2-sqlite3", "ros2-mcap"])
@pytest.mark.parametrize("encoding", ["16UC1", "32FC1", "compressedDepth-16UC1",
                                      "compressedDepth-32FC1"])
def test_every_kind_and_encoding_reads_the_recorded_depth_and_camera_pose(tmp_path, frames, kind,
                                                                         encoding):
    bag = _bag(tmp_path, frames, kind, encoding)
    placed = BagSource(bag, BagTopics(base_frame="world")).frames(Selection())
    assert [f.meta["index"] for f in placed] == [0, 1, 2, 3]
    for f, truth in zip(placed, frames):
        assert f.meta["stamp_ns"] == truth.stamp
        np.testing.assert_allclose(f.main.T_world_camera, truth.T_world_camera, atol=1e-9)
        depth = f.scene().depth
        assert np.array_equal(np.isnan(depth), np.isnan(truth.depth))
        # millimetres for 16UC1; the transport's inverse-depth quantisation for 32FC1 (a step
        # of depth^2 / 10100 m: 0.06 mm at 0.8 m)
        tol = 5.01e-4 if "16UC1" in encoding else 1e-4 if "compressed" in encoding else 1e-6
        assert np.nanmax(np.abs(depth - truth.depth)) < tol


def _plan_png(tmp_path, depth, T):
    """The PNG path of one frame: depth.png (or .npy for metres), intrinsics, extrinsic."""
    if np.allclose(np.nan_to_num(depth) * 1000, np.round(np.nan_to_num(depth) * 1000), atol=1e-6):
        image = tmp_path / "depth.png"
        save_depth_png(image, depth, KINECT_V1)
    else:
        image = tmp_path / "depth.npy"
        np.save(image, depth)
    (tmp_path / "intrinsics.json").write_text(json.dumps(KINECT_V1.to_dict()))
    np.save(tmp_path / "extrinsic.npy", T)
    out = tmp_path / "png.json"
    assert main(["plan", str(image), "--intrinsics", str(tmp_path / "intrinsics.json"),
                 "--extrinsic", str(tmp_path / "extrinsic.npy"), "--json", str(out),
                 "--quiet"]) == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize("kind,encoding", [("ros1", "16UC1"), ("ros2-mcap", "compressedDepth-16UC1"),
                                           ("ros2-sqlite3", "32FC1")])
def test_a_frame_planned_from_the_bag_has_the_grasps_of_its_png_intrinsics_and_extrinsic(
        tmp_path, frames, kind, encoding):
    bag = _bag(tmp_path, frames, kind, encoding)
    out = tmp_path / "plans.jsonl"
    assert main(["plan", str(bag), "--base-frame", "world", "--json", str(out), "--quiet",
                 "--start", "0.15", "--max-frames", "1"]) == 0
    (doc,) = [json.loads(line) for line in out.read_text().splitlines()]
    assert doc["bag"]["index"] == 2 and doc["bag"]["frame_id"] == "camera_depth_optical_frame"
    assert doc["bag"]["topic"].startswith("/camera/depth/image_rect_raw")
    assert doc["bag"]["stamp"] == pytest.approx((T0 + 2 * PERIOD) / 1e9)
    placed = BagSource(bag, BagTopics(base_frame="world")).frames(Selection())[2]
    png = _plan_png(tmp_path, placed.scene().depth, placed.main.T_world_camera)
    assert len(doc["grasps"]) == len(png["grasps"]) > 0
    for a, b in zip(doc["grasps"], png["grasps"]):
        np.testing.assert_allclose(a["pose"], b["pose"], atol=1e-9)
        assert a["score"] == pytest.approx(b["score"], abs=1e-9)
    assert doc["scene"]["camera"]["extrinsic_format"] == "tf" and doc["frame"] == "world"


def test_the_output_bag_holds_each_frames_grasps_and_markers_at_its_stamp(tmp_path, frames):
    bag = _bag(tmp_path, frames)
    out, jsonl = tmp_path / "grasps_bag", tmp_path / "plans.jsonl"
    assert main(["plan", str(bag), "--base-frame", "world", "--every", "2", "--json", str(jsonl),
                 "--bag-out", str(out), "--quiet"]) == 0
    docs = [json.loads(line) for line in jsonl.read_text().splitlines()]
    assert [d["bag"]["index"] for d in docs] == [0, 2]
    seen = {}
    with AnyReader([out]) as reader:
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            seen.setdefault(conn.topic, []).append((t, msg))
    assert {k: len(v) for k, v in seen.items()} == {"/pairgrasp/grasps": 2,
                                                    "/pairgrasp/markers": 2, "/pairgrasp/plan": 2}
    for doc, (t, poses), (_, markers), (_, plan) in zip(docs, *seen.values()):
        stamp = poses.header.stamp.sec * 10**9 + poses.header.stamp.nanosec
        assert stamp == doc["bag"]["stamp_ns"] and t == doc["bag"]["log_time_ns"]
        assert poses.header.frame_id == "world" and len(poses.poses) == len(doc["grasps"]) > 0
        best, p = np.asarray(doc["grasps"][0]["pose"]), poses.poses[0]
        np.testing.assert_allclose([p.position.x, p.position.y, p.position.z], best[:3, 3])
        q = [p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]
        np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), best[:3, :3], atol=1e-9)
        kinds = [(m.ns, m.type, m.action) for m in markers.markers]
        assert kinds[0][2] == 3                                          # DELETEALL first
        assert sum(ns == "grasp 1" and typ == 1 for ns, typ, _ in kinds) == 3   # fingers, palm
        assert any(typ == 9 and ns == "objects" for ns, typ, _ in kinds)    # the objects' ids
        assert json.loads(plan.data) == doc


def test_tf_moving_links_are_interpolated_static_ones_hold_and_gaps_are_refused():
    tree = TfTree()
    tree.add("world", "mount", 0, (0.0, 0.0, 0.0), (0, 0, 0, 1), static=False)
    q90 = Rotation.from_euler("z", 90, degrees=True).as_quat()
    tree.add("/world", "mount", 10**9, (1.0, 0.0, 0.0), q90, static=False)
    tree.add("mount", "camera", 0, (0.0, 0.0, 0.5), (0, 0, 0, 1), static=True)
    T = tree.lookup("world", "/camera", 10**9 // 2)
    np.testing.assert_allclose(T[:3, 3], [0.5, 0.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], Rotation.from_euler("z", 45, degrees=True).as_matrix(),
                               atol=1e-12)
    np.testing.assert_allclose(tree.lookup("camera", "world", 0), np.linalg.inv(
        tree.lookup("world", "camera", 0)), atol=1e-12)
    np.testing.assert_allclose(tree.lookup("world", "camera", 10**9 + TF_TOLERANCE)[:3, 3],
                               [1.0, 0.0, 0.5])
    with pytest.raises(CameraError, match="recorded from 0.000 s to 1.000 s"):
        tree.lookup("world", "camera", 10**9 + 2 * TF_TOLERANCE)
    tree.add("table", "marker", 0, (0, 0, 0), (0, 0, 0, 1), static=True)
    with pytest.raises(CameraError, match="no tf chain from world to marker: their trees"):
        tree.lookup("world", "marker", 0)


def test_frame_selection_start_end_every_and_max_frames(tmp_path, frames):
    source = BagSource(_bag(tmp_path, frames), BagTopics())
    pick = lambda **kw: [m.index for m in source.chosen(Selection(**kw))]  # noqa: E731
    assert pick() == [0, 1, 2, 3]
    assert pick(every=2) == [0, 2] and pick(max_frames=3) == [0, 1, 2]
    assert pick(start=0.05, end=0.25) == [1, 2] and pick(start=0.15, every=2) == [2]
    placed = source.frames(Selection(max_frames=1))[0]
    assert placed.main.T_world_camera is None       # no base frame: the camera's own frame


def test_another_cameras_topic_is_fused_per_stamp(tmp_path, frames):
    scene, _ = tabletop_scene([box((0.04, 0.05, 0.10)), revolving_body(0.55)], seed=3)
    T2 = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(55.0), 2.4)
    side = tuple(DepthFrame(f.stamp + 3_000_000, scene.render(T2, KINECT_V1, seed=9), T2)
                 for f in frames[:2])          # 3 ms after the first camera's, two frames only
    bag = write_depth_bag(tmp_path / "two", [BagCamera(frames, KINECT_V1),
                                             BagCamera(side, KINECT_V1, name="side")])
    out = tmp_path / "fused.jsonl"
    assert main(["plan", str(bag), "--depth-topic", "/camera/depth/image_rect_raw",
                 "--view-topic", "/side/depth/image_rect_raw", "--base-frame", "world",
                 "--max-frames", "3", "--json", str(out), "--quiet"]) == 0
    docs = [json.loads(line) for line in out.read_text().splitlines()]
    assert [d["scene"]["camera"].get("views") for d in docs] == [2, 2, None]
    assert "planned without that camera" in " ".join(docs[2]["warnings"])
    assert all(d["grasps"] for d in docs)


def _fails(argv, capsys, match: str, *outputs) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err, err
    for path in outputs:
        assert not path.exists(), f"{path} left behind"


def test_bad_bags_and_topics_are_one_line_errors_with_no_output(tmp_path, frames, capsys):
    good = _bag(tmp_path, frames[:2], "ros1")
    outs = [tmp_path / "o.jsonl", tmp_path / "o_bag"]
    flags = ["--json", str(outs[0]), "--bag-out", str(outs[1]), "--base-frame", "world"]
    noise = tmp_path / "noise.bag"
    noise.write_bytes(np.random.default_rng(0).bytes(4000))
    _fails(["plan", str(noise), *flags], capsys, "is not a ROS 1 bag", *outs)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(good.read_bytes()[:good.stat().st_size // 2])
    _fails(["plan", str(cut), *flags], capsys, "cut.bag is not a readable ROS 1 bag", *outs)
    mcap = next(_bag(tmp_path, frames[:2]).glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    data[-8 - 29 + 9:-8 - 29 + 17] = bytes(8)        # the footer's summary offset: none
    (tmp_path / "nosummary.mcap").write_bytes(data)
    _fails(["plan", str(tmp_path / "nosummary.mcap"), *flags], capsys, "without a summary", *outs)
    (tmp_path / "cut.mcap").write_bytes(data[:len(data) // 2])
    _fails(["plan", str(tmp_path / "cut.mcap"), *flags], capsys, "cut short", *outs)
    _fails(["plan", str(good), "--depth-topic", "/camera/color/image_raw", *flags], capsys,
           "its image topics: /camera/depth/image_rect_raw", *outs)
    _fails(["plan", str(good), "--base-frame", "base_link", "--json", str(outs[0])], capsys,
           "no tf chain from base_link to camera_depth_optical_frame", outs[0])


def test_a_depth_topic_without_camera_info_an_unknown_frame_a_wrong_size(tmp_path, frames, capsys):
    outs = [tmp_path / "o.jsonl", tmp_path / "o_bag"]
    flags = ["--json", str(outs[0]), "--bag-out", str(outs[1]), "--base-frame", "world"]
    for sub in "abc":
        (tmp_path / sub).mkdir()
    bag = _bag(tmp_path / "a", frames[:2], info=False)
    _fails(["plan", str(bag), *flags], capsys,
           "no intrinsics for /camera/depth/image_rect_raw: its camera_info "
           "/camera/depth/camera_info is not a CameraInfo topic", *outs)
    bag = _bag(tmp_path / "b", frames[:2], "ros1", frame_id="ir_frame")
    _fails(["plan", str(bag), *flags], capsys,
           "no tf chain from world to ir_frame: the image's frame_id ir_frame is not in", *outs)
    half = Intrinsics(fx=262.5, fy=262.5, cx=159.5, cy=119.5, width=320, height=240)
    for encoding, size in (("16UC1", "640x480 pixels, its camera_info"),
                           ("compressedDepth-16UC1", "640x480 pixels, its camera_info says")):
        bag = _bag(tmp_path / "c", frames[:2], "ros2-sqlite3", encoding, info=half)
        _fails(["plan", str(bag), *flags], capsys, size, *outs)


def test_with_a_flange_the_pose_array_holds_the_flanges_poses(tmp_path, frames):
    bag, out, jsonl = _bag(tmp_path, frames[:1]), tmp_path / "flange_bag", tmp_path / "f.jsonl"
    assert main(["plan", str(bag), "--base-frame", "world", "--tcp-from-flange", "0,0,0.1,0,0,0",
                 "--json", str(jsonl), "--bag-out", str(out), "--quiet"]) == 0
    doc = json.loads(jsonl.read_text())
    with AnyReader([out]) as reader:
        conn = [c for c in reader.connections if c.topic == "/pairgrasp/grasps"]
        poses = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conn)][0]
    flange = np.asarray(doc["grasps"][0]["pose_flange"])
    p = poses.poses[0].position
    np.testing.assert_allclose([p.x, p.y, p.z], flange[:3, 3])
    tcp = np.asarray(doc["grasps"][0]["pose"])
    np.testing.assert_allclose(flange[:3, 3], tcp[:3, 3] - 0.1 * tcp[:3, 2], atol=1e-12)


def test_without_rosbags_a_bag_is_a_one_line_error_naming_the_extra(tmp_path, frames, capsys,
                                                                      monkeypatch):
    import sys

    from pairgrasp.perception import ros_bag

    bag = _bag(tmp_path, frames[:1])
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)     # import fails
    monkeypatch.setattr(ros_bag, "_READERS", {})
    _fails(["plan", str(bag)], capsys, 'pip install "pairgrasp[ros]"')


FUZZ_RUNNER = '''
import contextlib, io, json, sys
from pairgrasp.app.cli import main
out = []
for path in json.load(open(sys.argv[1])):
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(["plan", path, "--base-frame", "world", "--quiet"])
    except SystemExit as exc:
        rc = exc.code
    except BaseException as exc:
        rc, err = "raised", io.StringIO(f"{type(exc).__name__}: {exc}")
    out.append({"file": path, "rc": rc, "stderr": err.getvalue()})
print(json.dumps(out))
'''


def test_mutated_and_cut_bags_are_planned_or_refused_in_one_line(tmp_path):
    """Bags with bytes overwritten or cut short at random (60 per kind, seeded), each planned in
    a child process: exit 0 (with at most warnings) or exit 2 with one line, never a crash."""
    import subprocess
    import sys

    small = Intrinsics(fx=131.25, fy=131.25, cx=79.5, cy=59.5, width=160, height=120)
    scene, _ = tabletop_scene([box((0.04, 0.05, 0.10))], seed=1)
    T = camera_on_sphere([0.0, 0.0, 0.05], 0.5, np.radians(55.0), 0.2)
    frames = (DepthFrame(T0, scene.render(T, small, seed=0), T),)
    rng = np.random.default_rng(36)
    cases = []
    for kind in ("ros1", "ros2-sqlite3", "ros2-mcap"):
        bag = write_depth_bag(tmp_path / (kind + (".bag" if kind == "ros1" else "")),
                              BagCamera(frames, small), kind=kind)
        file = bag if bag.is_file() else next(f for f in bag.iterdir() if f.suffix != ".yaml")
        data = file.read_bytes()
        for k in range(60):
            bad = np.frombuffer(data, dtype=np.uint8).copy()
            if k % 3 == 0:
                bad = bad[:int(rng.integers(1, len(bad)))]
            else:
                at = rng.integers(0, len(bad), size=int(rng.integers(1, 24)))
                bad[at] = rng.integers(0, 256, size=len(at))
            if bag.is_file():
                target = tmp_path / f"{kind}-{k}.bag"
            else:
                target = tmp_path / f"{kind}-{k}"
                target.mkdir()
                (target / "metadata.yaml").write_text((bag / "metadata.yaml").read_text()
                                                      .replace(bag.name, target.name))
                target = target / file.name.replace(bag.name, target.name)
            target.write_bytes(bad.tobytes())
            cases.append(str(target if bag.is_file() else target.parent))
    (tmp_path / "cases.json").write_text(json.dumps(cases))
    run = subprocess.run([sys.executable, "-c", FUZZ_RUNNER, str(tmp_path / "cases.json")],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    results = json.loads(run.stdout)
    assert len(results) == len(cases)
    for r in results:
        lines = r["stderr"].strip().splitlines()
        assert r["rc"] in (0, 2), r
        if r["rc"] == 2:
            assert len(lines) == 1 and lines[0].startswith("pairgrasp: error: "), r
        else:
            assert all(line.startswith("pairgrasp: warning: ") for line in lines), r
    assert sum(r["rc"] == 2 for r in results) >= len(cases) // 3     # the cut ones at least


def test_batch_plans_a_bags_frames_over_workers_resumably_as_plan_does(tmp_path, frames, capsys):
    bag = _bag(tmp_path, frames[:3], "ros2-sqlite3")
    out, plan = tmp_path / "batch.jsonl", tmp_path / "plan.jsonl"
    assert main(["batch", str(bag), "--base-frame", "world", "--out", str(out), "--workers", "2",
                 "--max-frames", "2", "--quiet"]) == 0
    assert main(["batch", str(bag), "--base-frame", "world", "--out", str(out), "--bag-out",
                 str(tmp_path / "b"), "--every", "1"]) == 0
    assert "3 frames: 2 already in" in capsys.readouterr().out
    assert main(["plan", str(bag), "--base-frame", "world", "--json", str(plan), "--quiet"]) == 0
    batch = sorted((json.loads(line) for line in out.read_text().splitlines()),
                   key=lambda d: d["bag"]["index"])
    planned = [json.loads(line) for line in plan.read_text().splitlines()]
    assert [d["source"] for d in batch] == [d["source"] for d in planned]
    for a, b in zip(batch, planned):
        assert [g["pose"] for g in a["grasps"]] == [g["pose"] for g in b["grasps"]]
    with AnyReader([tmp_path / "b"]) as reader:
        assert sum(c.msgcount for c in reader.connections if c.topic == "/pairgrasp/grasps") == 3
