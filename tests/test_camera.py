"""Depth image -> points, intrinsics and extrinsic files, and their bad inputs."""
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pairgrasp.perception.camera import (KINECT_V1, Intrinsics, check_rigid_transform, depth_to_points,
                              load_depth, load_extrinsic, load_intrinsics, save_depth_png,
                              transform_points)
from pairgrasp.errors import CameraError


def test_back_projection_by_hand():
    intr = Intrinsics(fx=500.0, fy=520.0, cx=3.0, cy=2.0, width=6, height=4, depth_scale=1000)
    depth = np.full((4, 6), np.nan)
    depth[0, 0] = 1.0
    depth[2, 5] = 0.5
    depth[3, 3] = 2.0
    pts = depth_to_points(depth, intr).reshape(4, 6, 3)
    assert np.allclose(pts[0, 0], [(0 - 3) * 1.0 / 500, (0 - 2) * 1.0 / 520, 1.0])
    assert np.allclose(pts[2, 5], [(5 - 3) * 0.5 / 500, (2 - 2) * 0.5 / 520, 0.5])
    assert np.allclose(pts[3, 3], [0.0, (3 - 2) * 2.0 / 520, 2.0])
    assert np.isnan(pts[1, 1]).all()
    from pairgrasp.perception.camera import depth_to_valid_points
    valid = depth_to_valid_points(depth, intr)
    assert np.allclose(valid, pts.reshape(-1, 3)[np.isfinite(pts.reshape(-1, 3)).all(axis=1)])
    # placed in the world in the same pass: the same rows, moved by T
    from pairgrasp.perception.camera import depth_to_world_points, transform_points
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.4, -1.2, 2.0]).as_matrix()
    T[:3, 3] = [0.3, -0.2, 0.9]
    depth[1, 2] = np.inf                                 # no reading either
    assert np.allclose(depth_to_world_points(depth, intr, T), transform_points(T, valid),
                       atol=1e-12)
    # and the point projects back onto its pixel
    x, y, z = pts[2, 5]
    assert intr.fx * x / z + intr.cx == pytest.approx(5) and intr.fy * y / z + intr.cy == pytest.approx(2)


def test_extrinsic_round_trip(tmp_path):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [2.1, -0.3, 0.7]).as_matrix()
    T[:3, 3] = [0.4, -0.2, 0.9]
    (tmp_path / "cam.json").write_text(json.dumps({"T_world_camera": T.tolist(), "fx": 1}))
    np.save(tmp_path / "cam.npy", T)
    for f in ("cam.json", "cam.npy"):
        T2 = load_extrinsic(tmp_path / f)
        assert np.allclose(T2, T)
    p = np.random.default_rng(0).random((50, 3))
    back = transform_points(np.linalg.inv(T), transform_points(T, p))
    assert np.allclose(back, p)


@pytest.mark.parametrize("bad,msg", [
    (np.eye(3), "4x4"),
    (np.diag([2.0, 1, 1, 1]), "not a rigid transform"),
    (np.diag([-1.0, 1, 1, 1]), "det"),
    (np.vstack([np.eye(4)[:3], [0, 0, 1, 1]]), "last row"),
    (np.full((4, 4), np.nan), "NaN"),
])
def test_malformed_extrinsic(bad, msg):
    with pytest.raises(CameraError, match=msg):
        check_rigid_transform(bad)


def test_png_round_trip_and_size_check(tmp_path):
    depth = np.full((480, 640), np.nan)
    depth[100:200, 300:400] = 0.734
    save_depth_png(tmp_path / "d.png", depth, KINECT_V1)
    back = load_depth(tmp_path / "d.png", KINECT_V1)
    assert np.allclose(back[150, 350], 0.734) and np.isnan(back[0, 0])
    small = Intrinsics(525.0, 525.0, 159.5, 119.5, 320, 240, 1000.0)
    with pytest.raises(CameraError, match="640x480 pixels but the intrinsics say 320x240"):
        load_depth(tmp_path / "d.png", small)


def test_all_zero_depth(tmp_path):
    np.save(tmp_path / "z.npy", np.zeros((480, 640), dtype=np.uint16))
    with pytest.raises(CameraError, match="no valid depth"):
        load_depth(tmp_path / "z.npy", KINECT_V1)


def test_intrinsics_file(tmp_path):
    f = tmp_path / "i.json"
    f.write_text(json.dumps({**KINECT_V1.to_dict(), "model": "kinect"}))
    assert load_intrinsics(f) == KINECT_V1
    f.write_text(json.dumps({"fx": 525}))
    with pytest.raises(CameraError, match="lacks fy"):
        load_intrinsics(f)
    f.write_text("{not json")
    with pytest.raises(CameraError, match="not readable JSON"):
        load_intrinsics(f)
    # a principal point off the image (cx in millimetres, a width from another camera)
    f.write_text(json.dumps({**KINECT_V1.to_dict(), "cx": 5000.0}))
    with pytest.raises(CameraError, match="cx = 5000 px lies outside the 640-pixel wide image"):
        load_intrinsics(f)
    f.write_text(json.dumps({**KINECT_V1.to_dict(), "cy": -3.0}))
    with pytest.raises(CameraError, match="cy = -3 px lies outside the 480-pixel high image"):
        load_intrinsics(f)


def test_a_truncated_depth_png_is_refused(tmp_path):
    import numpy as np
    import pytest

    from pairgrasp.errors import CloudFileError
    from pairgrasp.perception.camera import KINECT_V1, load_depth, save_depth_png

    depth = np.full((480, 640), 0.8) + np.random.default_rng(0).normal(0, 0.002, (480, 640))
    whole = tmp_path / "d.png"
    save_depth_png(whole, depth, KINECT_V1)
    assert np.isfinite(load_depth(whole, KINECT_V1)).all()
    cut = tmp_path / "cut.png"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    with pytest.raises(CloudFileError, match="truncated"):
        load_depth(cut, KINECT_V1)


# ------------------------------------------------------------------ camera files as users have them
FIXTURES = __import__("pathlib").Path(__file__).resolve().parent / "fixtures"
FRAME = FIXTURES / "frame.png"
CAM = json.loads((FIXTURES / "frame_camera.json").read_text())
FX, FY, CX, CY, W, H = (CAM[k] for k in ("fx", "fy", "cx", "cy", "width", "height"))

# real-shaped samples of each format (the values of the recorded frame's camera)
SAMPLES = {
    "realsense.json": json.dumps({"width": W, "height": H, "ppx": CX, "ppy": CY, "fx": FX,
                                  "fy": FY, "model": "distortion.brown_conrady",
                                  "coeffs": [0, 0, 0, 0, 0], "depth_scale": 0.001}),
    "camera_info.yaml": f"""header:
  frame_id: camera_color_optical_frame
height: {H}
width: {W}
distortion_model: plumb_bob
D: [0.0, 0.0, 0.0, 0.0, 0.0]
K: [{FX}, 0.0, {CX}, 0.0, {FY}, {CY}, 0.0, 0.0, 1.0]
R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
P: [{FX}, 0.0, {CX}, 0.0, 0.0, {FY}, {CY}, 0.0, 0.0, 0.0, 1.0, 0.0]
""",
    "camera_info_ros2.yaml": f"""height: {H}
width: {W}
distortion_model: plumb_bob
d: [0.0, 0.0, 0.0, 0.0, 0.0]
k: [{FX}, 0.0, {CX}, 0.0, {FY}, {CY}, 0.0, 0.0, 1.0]
""",
    "ost.yaml": f"""image_width: {W}
image_height: {H}
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [{FX}, 0, {CX}, 0, {FY}, {CY}, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0, 0, 0, 0, 0]
""",
    "open3d.json": json.dumps({"width": W, "height": H,
                               "intrinsic_matrix": [FX, 0, 0, 0, FY, 0, CX, CY, 1]}),
}
FORMATS = {"realsense.json": "realsense", "camera_info.yaml": "ros",
           "camera_info_ros2.yaml": "ros", "ost.yaml": "camera_calibration",
           "open3d.json": "open3d"}


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_each_intrinsics_format_gives_the_same_points(tmp_path, name):
    from pairgrasp.perception.camera import load_intrinsics

    path = tmp_path / name
    path.write_text(SAMPLES[name])
    ours = load_intrinsics(FIXTURES / "frame_camera.json")
    unit = {} if name == "realsense.json" else {"depth_unit": 0.001}   # RealSense's file says it
    theirs = load_intrinsics(path, **unit)
    assert theirs.format == FORMATS[name] and ours.format == "pairgrasp"
    assert theirs == ours
    a = depth_to_points(load_depth(FRAME, ours), ours)
    b = depth_to_points(load_depth(FRAME, theirs), theirs)
    assert np.array_equal(np.isnan(a), np.isnan(b)) and np.allclose(a[~np.isnan(a)], b[~np.isnan(b)])


def test_a_depth_unit_is_given_once_and_is_needed_for_integer_depth(tmp_path):
    from pairgrasp.perception.camera import load_intrinsics

    path = tmp_path / "camera_info.yaml"
    path.write_text(SAMPLES["camera_info.yaml"])
    with pytest.raises(CameraError, match="--depth-unit 0.001"):
        load_depth(FRAME, load_intrinsics(path))             # ROS says nothing of the unit
    assert load_intrinsics(path, depth_scale=1000).depth_scale == 1000.0
    assert load_intrinsics(path, depth_unit=0.001).depth_scale == pytest.approx(1000.0)
    with pytest.raises(CameraError, match="not both"):
        load_intrinsics(path, depth_unit=0.001, depth_scale=1000)


def test_a_realsense_depth_scale_given_as_units_per_metre_is_named(tmp_path):
    from pairgrasp.perception.camera import load_intrinsics

    path = tmp_path / "realsense.json"
    path.write_text(SAMPLES["realsense.json"])
    # the user passes RealSense's 0.001 where pairgrasp's units per metre are meant
    with pytest.raises(CameraError, match=r"outside 0.1-10 m: the depth unit looks wrong.*"
                                          r"--depth-scale 1000"):
        load_depth(FRAME, load_intrinsics(path, depth_scale=0.001))


def test_an_unknown_intrinsics_file_names_the_formats(tmp_path):
    from pairgrasp.perception.camera import load_intrinsics

    path = tmp_path / "cam.json"
    path.write_text(json.dumps({"focal": 500}))
    with pytest.raises(CameraError, match="RealSense intrinsics JSON.*CameraInfo"):
        load_intrinsics(path)


@pytest.mark.parametrize("order", ["quaternion_xyzw", "quaternion_wxyz"])
def test_an_extrinsic_as_translation_and_quaternion(tmp_path, order):
    from pairgrasp.perception.camera import read_extrinsic

    T = np.array(CAM["T_world_camera"])
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    q = q if order == "quaternion_xyzw" else np.roll(q, 1)
    path = tmp_path / "handeye.json"
    path.write_text(json.dumps({"translation": T[:3, 3].tolist(), order: q.tolist()}))
    got, fmt = read_extrinsic(path)
    assert fmt == "json-quaternion" and np.allclose(got, T, atol=1e-12)
    txt = tmp_path / "T.txt"
    np.savetxt(txt, T)
    assert np.allclose(read_extrinsic(txt)[0], T) and read_extrinsic(txt)[1] == "text"
    path.write_text(json.dumps({"translation": [0, 0, 0], "quaternion": [0, 0, 0, 1]}))
    with pytest.raises(CameraError, match="name the quaternion's order"):
        read_extrinsic(path)


def test_an_inverted_extrinsic_warns_and_fails_with_strict(tmp_path, capsys):
    from pairgrasp.app.cli import main

    T = np.array(CAM["T_world_camera"])
    np.save(tmp_path / "inverted.npy", np.linalg.inv(T))
    np.save(tmp_path / "right.npy", T)
    args = ["plan", str(FRAME), "--intrinsics", str(FIXTURES / "frame_camera.json"), "--quiet"]
    out = tmp_path / "plan.json"
    assert main(args + ["--extrinsic", str(tmp_path / "right.npy"), "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["warnings"] == [] and doc["scene"]["camera"] == {
        "intrinsics_format": "pairgrasp", "depth_scale": 1000.0, "extrinsic_format": "npy"}
    capsys.readouterr()
    main(args + ["--extrinsic", str(tmp_path / "inverted.npy"), "--json", str(out)])
    err = capsys.readouterr().err
    assert "warning:" in err and "inverted" in err
    assert "inverted" in json.loads(out.read_text())["warnings"][0]
    assert main(args + ["--extrinsic", str(tmp_path / "inverted.npy"), "--strict"]) == 2
    assert "error:" in capsys.readouterr().err


def test_json_to_stdout_is_the_document_alone(capsys):
    from pairgrasp.app.cli import main

    assert main(["plan", str(FRAME), "--intrinsics", str(FIXTURES / "frame_camera.json"),
                 "--extrinsic", str(FIXTURES / "frame_camera.json"), "--json", "-"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["schema"] == "pairgrasp.plan/1" and len(doc["grasps"]) > 0
    assert doc["scene"]["camera"]["extrinsic_format"] == "json-matrix"


def test_a_glob_of_three_frames_gives_three_json_lines(tmp_path, capsys):
    import shutil

    from pairgrasp.app.cli import main

    for name in ("a", "b", "c"):
        shutil.copy(FRAME, tmp_path / f"{name}.png")
    (tmp_path / "broken.png").write_bytes(b"not a png")
    out = tmp_path / "plans.jsonl"
    assert main(["plan", str(tmp_path / "[abc].png"), str(tmp_path / "broken.png"),
                 "--intrinsics", str(FIXTURES / "frame_camera.json"), "--json", str(out)]) == 0
    docs = [json.loads(line) for line in out.read_text().splitlines()]
    assert [d["source"] for d in docs] == [str(tmp_path / f"{n}.png") for n in "abc"] + \
        [str(tmp_path / "broken.png")]
    assert all(len(d["grasps"]) > 0 for d in docs[:3])
    assert docs[0]["grasps"] == docs[1]["grasps"]            # same frame, same plan
    assert "PNG" in docs[3]["error"] and docs[3]["grasps"] == []
    assert main(["plan", str(tmp_path / "*.npy"), "--json", str(out)]) == 2
    assert "no input matches" in capsys.readouterr().err


def test_a_second_camera_is_fused_with_view_and_bad_views_are_one_line_errors(tmp_path, capsys):
    """plan INPUT --view DEPTH INTRINSICS EXTRINSIC: two calibrated cameras of one scene planned
    as one (the document counts the views and has more points); a view with a wrong extrinsic
    is a warning (an error with --strict); a view that is no depth image,
    an INPUT that is a cloud or has no extrinsic, and --view with several inputs are refused."""
    from pairgrasp.app.cli import main
    from pairgrasp.perception.cloud_io import save_cloud
    from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene
    from pairgrasp.synthetic.shapes import box

    scene, _ = tabletop_scene([box((0.04, 0.05, 0.07))], seed=3)
    files = []
    for k, azimuth in enumerate((0.4, 0.4 + np.pi)):
        T = camera_on_sphere([0.0, 0.0, 0.035], 0.6, np.radians(50.0), azimuth)
        save_depth_png(tmp_path / f"d{k}.png", scene.render(T, KINECT_V1, seed=k), KINECT_V1)
        (tmp_path / f"c{k}.json").write_text(json.dumps({**KINECT_V1.to_dict(),
                                                         "T_world_camera": T.tolist()}))
        files.append((str(tmp_path / f"d{k}.png"), str(tmp_path / f"c{k}.json")))
    (d0, c0), (d1, c1) = files
    one, two = tmp_path / "one.json", tmp_path / "two.json"
    assert main(["plan", d0, "--intrinsics", c0, "--extrinsic", c0, "--json", str(one)]) == 0
    assert main(["plan", d0, "--intrinsics", c0, "--extrinsic", c0, "--view", d1, c1, c1,
                 "--json", str(two)]) == 0
    a, b = json.loads(one.read_text()), json.loads(two.read_text())
    assert b["frame"] == "world" and len(b["grasps"]) > 0
    assert b["scene"]["camera"]["views"] == 2 and "views" not in a["scene"]["camera"]
    assert b["objects"][0]["cluster"]["size"] > 1.3 * a["objects"][0]["cluster"]["size"]
    assert b["warnings"] == []
    # the second camera's extrinsic 3 cm off along x, or 2 cm too high: the cameras disagree
    T1 = np.array(json.loads((tmp_path / "c1.json").read_text())["T_world_camera"])
    for shift, needle in (([0.03, 0, 0], "where the first camera saw free space"),
                          ([0, 0, 0.02], "20 mm off the first camera's")):
        np.save(tmp_path / "wrong.npy", T1 + np.pad(np.array(shift)[:, None], ((0, 1), (3, 0))))
        wrong = [d0, "--intrinsics", c0, "--extrinsic", c0, "--view", d1, c1,
                 str(tmp_path / "wrong.npy"), "--quiet"]
        assert main(["plan", *wrong, "--json", str(two)]) == 0
        left_out = json.loads(two.read_text())
        warning, = left_out["warnings"]
        assert warning.startswith("camera 2: ") and needle in warning, warning
        assert "extrinsic may be wrong" in warning and warning.endswith("planned without it")
        # planned on the first camera alone: its plan, not one made on a misplaced table
        assert [g["pose"] for g in left_out["grasps"]] == [g["pose"] for g in a["grasps"]]
        assert "views" not in left_out["scene"]["camera"]
        assert main(["plan", *wrong, "--strict"]) == 2
    capsys.readouterr()
    save_cloud(tmp_path / "c.ply", np.random.default_rng(0).uniform(size=(500, 3)))
    bad = [([d0, "--intrinsics", c0, "--extrinsic", c0, "--view", str(tmp_path / "c.ply"), c1, c1],
            "not a depth image"),
           ([str(tmp_path / "c.ply"), "--view", d1, c1, c1], "is a cloud"),
           ([d0, "--intrinsics", c0, "--view", d1, c1, c1], "d0.png needs --extrinsic"),
           ([d0, d1, "--intrinsics", c0, "--view", d1, c1, c1], "one INPUT"),
           ([d0, "--intrinsics", c0, "--extrinsic", c0, "--view", d1, str(tmp_path / "none.json"),
             c1], "none.json")]
    for argv, needle in bad:
        assert main(["plan", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("pairgrasp: error: ") and needle in err[0], err


def test_a_camera_info_echoed_by_ros_ends_with_dashes_and_is_read(tmp_path):
    """`rostopic echo -n1 .../camera_info > info.yaml` (and ros2's) end the message with `---`; a
    dump of several messages holds one document each: the first is read."""
    from pairgrasp.perception.camera import load_intrinsics

    for name in ("camera_info.yaml", "camera_info_ros2.yaml"):
        one = tmp_path / f"echo-{name}"
        one.write_text(SAMPLES[name] + "---\n")
        many = tmp_path / f"dump-{name}"
        many.write_text(SAMPLES[name] + "---\n" + SAMPLES[name].replace(str(W), "1280") + "---\n")
        want = load_intrinsics(FIXTURES / "frame_camera.json")
        assert load_intrinsics(one, depth_unit=0.001) == want
        assert load_intrinsics(many, depth_unit=0.001) == want


def test_lens_distortion_in_the_camera_info_is_a_warning_of_the_plan(tmp_path):
    from pairgrasp.app.cli import main
    from pairgrasp.perception.camera import distortion_warning, load_intrinsics

    info = tmp_path / "info.yaml"
    info.write_text(SAMPLES["camera_info.yaml"].replace("D: [0.0, 0.0, 0.0, 0.0, 0.0]",
                                                        "D: [0.12, -0.25, 0.0, 0.0, 0.0]") + "---\n")
    intr = load_intrinsics(info, depth_unit=0.001)
    assert intr.distortion == (0.12, -0.25, 0.0, 0.0, 0.0)
    assert "rectified" in distortion_warning(intr)
    zero = tmp_path / "zero.yaml"
    zero.write_text(SAMPLES["camera_info.yaml"])
    assert distortion_warning(load_intrinsics(zero, depth_unit=0.001)) == ""
    out = tmp_path / "plan.json"
    assert main(["plan", str(FRAME), "--intrinsics", str(info), "--depth-unit", "0.001",
                 "--extrinsic", str(FIXTURES / "frame_camera.json"), "--json", str(out),
                 "--quiet"]) == 0
    assert any("lens distortion" in w for w in json.loads(out.read_text())["warnings"])


def test_a_plan_with_the_table_cropped_out_warns_when_its_best_grasp_comes_from_low(tmp_path):
    """--workspace above the table with --plane none: no support plane, so nothing keeps the
    grasps off the table; grasps[0] from more than 45 degrees off straight down is a warning."""
    from pairgrasp.app.cli import main

    cam = str(FIXTURES / "frame_camera.json")
    out = tmp_path / "plan.json"
    base = ["plan", str(FRAME), "--intrinsics", cam, "--extrinsic", cam, "--json", str(out),
            "--quiet"]
    assert main(base + ["--plane", "none", "--workspace=-1,-1,0.006,1,1,1"]) == 0
    doc = json.loads(out.read_text())
    down = np.degrees(np.arccos(-doc["grasps"][0]["approach_axis"][2]))
    assert down > 45 and any("no support plane is known" in w for w in doc["warnings"])
    assert main(base) == 0
    assert not any("no support plane" in w for w in json.loads(out.read_text())["warnings"])
