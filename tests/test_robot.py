"""What the robot gets (output/robot.py): quaternions, pre-grasp and retreat poses, the flange
frame through [gripper] tcp_from_flange."""
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pairgrasp.app.cli import main
from pairgrasp.config import PlanParams, transform_from_values
from pairgrasp.errors import InvalidParameter
from pairgrasp.method.planner import plan
from pairgrasp.output.report import plan_document

# the flange offset of a hand mounted 0.15 m in front of the flange, turned 45 degrees about it
XYZ, RPY = [0.01, -0.02, 0.15], [0.0, 0.0, np.pi / 4]
R = Rotation.from_euler("xyz", RPY)
T_FLANGE_TCP = np.eye(4)
T_FLANGE_TCP[:3, :3], T_FLANGE_TCP[:3, 3] = R.as_matrix(), XYZ


@pytest.mark.parametrize("values", [
    XYZ + RPY,
    XYZ + list(R.as_quat()),
    T_FLANGE_TCP.ravel().tolist(),
    T_FLANGE_TCP.tolist(),                       # a TOML 4x4: four rows
])
def test_the_three_spellings_of_the_flange_offset_are_one_transform(values):
    p = PlanParams().replace(gripper={"tcp_from_flange": values})
    assert np.allclose(transform_from_values(p.gripper.tcp_from_flange), T_FLANGE_TCP, atol=1e-12)


@pytest.mark.parametrize("values, message", [
    ([0, 0, 0.1, 0, 0], "6 numbers"),
    ([0, 0, 0.1, 0, 0, 0, 2.0], "length 1"),
    (np.diag([1.0, 1.0, -1.0, 1.0]).ravel().tolist(), "rigid transform"),
])
def test_a_bad_flange_offset_is_named(values, message):
    with pytest.raises(InvalidParameter, match=message):
        PlanParams().replace(gripper={"tcp_from_flange": values})


def test_flange_pre_grasp_retreat_and_quaternion_of_every_grasp(small_box):
    p = PlanParams().replace(gripper={"tcp_from_flange": XYZ + RPY},
                             collision={"approach_distance": 0.12, "retreat_distance": 0.07})
    doc = plan_document(plan(small_box, params=p, viewpoint=(0.0, 0.0, 1.0)))
    assert len(doc["grasps"]) == 5
    for g in doc["grasps"]:
        pose = np.array(g["pose"])
        flange = np.array(g["pose_flange"])
        assert np.allclose(flange @ T_FLANGE_TCP, pose, atol=1e-12)   # the TCP lands on the grasp
        q = np.array(g["quaternion_xyzw"])
        assert q[3] >= 0 and np.linalg.norm(q) == pytest.approx(1.0)
        assert np.allclose(Rotation.from_quat(q).as_matrix(), pose[:3, :3], atol=1e-12)
        assert np.allclose(Rotation.from_quat(g["quaternion_xyzw_flange"]).as_matrix(),
                           flange[:3, :3], atol=1e-12)
        z = pose[:3, 2]
        for key, d in (("pre_grasp_pose", 0.12), ("retreat_pose", 0.07)):
            T = np.array(g[key])
            assert np.allclose(T[:3, :3], pose[:3, :3])
            assert np.allclose(T[:3, 3], pose[:3, 3] - d * z, atol=1e-12)
            assert np.allclose(np.array(g[key + "_flange"]) @ T_FLANGE_TCP, T, atol=1e-12)


def test_without_a_flange_offset_no_flange_keys(small_box):
    doc = plan_document(plan(small_box, viewpoint=(0.0, 0.0, 1.0)))
    g = doc["grasps"][0]
    assert "quaternion_xyzw" in g and "pre_grasp_pose" in g and "retreat_pose" in g
    assert not any(k.endswith("_flange") for k in g)


def test_flange_offset_from_the_command_line(tmp_path, capsys):
    cloud = tmp_path / "box.npy"
    from pairgrasp.synthetic.shapes import box
    from pairgrasp._common import sample_surface

    v, f = box((0.04, 0.12, 0.07))
    np.save(cloud, sample_surface(v, f, 8000, seed=5, noise=0.0002))
    out = tmp_path / "plan.json"
    assert main(["plan", str(cloud), "--viewpoint", "0,0,1", "--tcp-from-flange",
                 ",".join(str(v) for v in XYZ + RPY), "--json", str(out)]) == 0
    g = json.loads(out.read_text())["grasps"][0]
    assert np.allclose(np.array(g["pose_flange"]) @ T_FLANGE_TCP, np.array(g["pose"]), atol=1e-12)
    with pytest.raises(SystemExit) as exit_:
        main(["plan", str(cloud), "--tcp-from-flange", "1,2,3", "--json", str(out)])
    assert exit_.value.code == 2
    assert "6, 7 or 16 comma-separated numbers" in capsys.readouterr().err


# the message definitions (ROS 2 Humble's .msg files, fields in order), quoted as data
MSG = {
    "geometry_msgs/PoseStamped": [("header", "std_msgs/Header"), ("pose", "geometry_msgs/Pose")],
    "std_msgs/Header": [("stamp", "builtin_interfaces/Time"), ("frame_id", "string")],
    "builtin_interfaces/Time": [("sec", "int32"), ("nanosec", "uint32")],
    "geometry_msgs/Pose": [("position", "geometry_msgs/Point"),
                           ("orientation", "geometry_msgs/Quaternion")],
    "geometry_msgs/Point": [("x", "float64"), ("y", "float64"), ("z", "float64")],
    "geometry_msgs/Quaternion": [("x", "float64"), ("y", "float64"), ("z", "float64"),
                                 ("w", "float64")],
    "geometry_msgs/Vector3": [("x", "float64"), ("y", "float64"), ("z", "float64")],
    "geometry_msgs/Vector3Stamped": [("header", "std_msgs/Header"),
                                     ("vector", "geometry_msgs/Vector3")],
    "moveit_msgs/GripperTranslation": [("direction", "geometry_msgs/Vector3Stamped"),
                                       ("desired_distance", "float32"),
                                       ("min_distance", "float32")],
    "trajectory_msgs/JointTrajectory": [("header", "std_msgs/Header"),
                                        ("joint_names", "string[]"),
                                        ("points", "trajectory_msgs/JointTrajectoryPoint[]")],
    "moveit_msgs/Grasp": [("id", "string"),
                          ("pre_grasp_posture", "trajectory_msgs/JointTrajectory"),
                          ("grasp_posture", "trajectory_msgs/JointTrajectory"),
                          ("grasp_pose", "geometry_msgs/PoseStamped"),
                          ("grasp_quality", "float64"),
                          ("pre_grasp_approach", "moveit_msgs/GripperTranslation"),
                          ("post_grasp_retreat", "moveit_msgs/GripperTranslation"),
                          ("post_place_retreat", "moveit_msgs/GripperTranslation"),
                          ("max_contact_force", "float32"),
                          ("allowed_touch_objects", "string[]")],
}
PRIMITIVE = {"string": str, "float64": float, "float32": float, "int32": int, "uint32": int}


def _conforms(value, kind: str, path: str = ""):
    if kind.endswith("[]"):
        assert isinstance(value, list), path
        for k, v in enumerate(value):
            _conforms(v, kind[:-2], f"{path}[{k}]")
    elif kind in PRIMITIVE:
        assert isinstance(value, PRIMITIVE[kind]) and not isinstance(value, bool), path
    else:
        fields = MSG[kind]
        assert isinstance(value, dict) and list(value)[:len(fields)] == [f for f, _ in fields], path
        # the message's fields, in order; only ros-poses' top level carries extras after them
        extra = list(value)[len(fields):]
        assert extra == ([] if path else [k for k in value if k in ROS_POSES_EXTRAS]), path
        for f, t in fields:
            _conforms(value[f], t, f"{path}.{f}")


ROS_POSES_EXTRAS = ("rank", "score", "width", "pre_grasp_pose")


@pytest.mark.parametrize("fmt, ext, kind", [("ros-poses", "yaml", "geometry_msgs/PoseStamped"),
                                            ("ros-poses", "json", "geometry_msgs/PoseStamped"),
                                            ("moveit-grasps", "yaml", "moveit_msgs/Grasp"),
                                            ("moveit-grasps", "json", "moveit_msgs/Grasp")])
def test_ros_and_moveit_exports_carry_every_field_of_their_messages(tmp_path, small_box, fmt, ext,
                                                                    kind):
    import yaml

    from pairgrasp.output.export import write_export

    p = PlanParams().replace(gripper={"tcp_from_flange": XYZ + RPY})
    result = plan(small_box, params=p, viewpoint=(0.0, 0.0, 1.0))
    out = tmp_path / f"g.{ext}"
    write_export(out, fmt, result.grasps, p.gripper, params=p, frame="base_link")
    data = yaml.safe_load(out.read_text()) if ext == "yaml" else json.loads(out.read_text())
    assert len(data) == len(result.grasps) == 5
    for k, msg in enumerate(data):
        _conforms(msg, kind)
        pose = msg["grasp_pose"] if fmt == "moveit-grasps" else msg
        assert pose["header"]["frame_id"] == "base_link"
        o, t = pose["pose"]["orientation"], pose["pose"]["position"]
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat([o["x"], o["y"], o["z"], o["w"]]).as_matrix()
        T[:3, 3] = [t["x"], t["y"], t["z"]]
        # the flange's pose: with the mounting it puts the TCP on the grasp
        assert np.allclose(T @ T_FLANGE_TCP, result.grasps.poses[k], atol=1e-9)
        if fmt == "moveit-grasps":
            v = msg["pre_grasp_approach"]["direction"]["vector"]
            assert np.allclose([v["x"], v["y"], v["z"]], result.grasps.poses[k][:3, 2])
            assert msg["pre_grasp_approach"]["desired_distance"] == p.collision.approach_distance
            # the score / 100, never above the one before: sorting by it keeps the list's order
            assert msg["grasp_quality"] <= result.grasps.scores[k] / 100 + 1e-12
            assert k == 0 or msg["grasp_quality"] < data[k - 1]["grasp_quality"]
        else:
            assert msg["rank"] == k + 1 and msg["width"] == pytest.approx(result.grasps.widths[k])
            _conforms(msg["pre_grasp_pose"], "geometry_msgs/PoseStamped", "pre")


def test_an_export_ending_that_does_not_fit_its_format_is_refused(tmp_path):
    from pairgrasp.output.export import check_export_path

    with pytest.raises(InvalidParameter, match="moveit-grasps writes a .yaml or .yml or .json"):
        check_export_path(tmp_path / "g.npy", "moveit-grasps")
    check_export_path(tmp_path / "g.yml", "ros-poses")


def test_a_cells_moveit_export_names_its_frame_moves_the_fingers_and_lifts(tmp_path):
    """From a depth frame with its extrinsic: --frame-id in every header, the postures move the
    named finger joint (open, then to the grasp's width), the retreat lifts along world +z, and
    grasp_quality falls along the list."""
    import yaml

    from pairgrasp.app.cli import main

    fixtures = Path(__file__).resolve().parent / "fixtures"
    cam = str(fixtures / "frame_camera.json")
    out, doc = tmp_path / "g.yaml", tmp_path / "plan.json"
    assert main(["plan", str(fixtures / "frame.png"), "--intrinsics", cam, "--extrinsic", cam,
                 "--format", "moveit-grasps", "--export", str(out), "--frame-id", "base_link",
                 "--finger-joint", "finger_joint", "--json", str(doc), "--quiet"]) == 0
    grasps = yaml.safe_load(out.read_text())
    plan_doc = json.loads(doc.read_text())
    assert len(grasps) == len(plan_doc["grasps"]) > 1
    for k, g in enumerate(grasps):
        assert g["grasp_pose"]["header"]["frame_id"] == "base_link"
        assert g["post_grasp_retreat"]["direction"]["vector"] == {"x": 0.0, "y": 0.0, "z": 1.0}
        assert g["pre_grasp_posture"]["joint_names"] == ["finger_joint"]
        assert g["pre_grasp_posture"]["points"][0]["positions"] == [0.0]
        closed = g["grasp_posture"]["points"][0]["positions"][0]
        width = plan_doc["grasps"][k]["width"]
        assert closed == pytest.approx(0.8 * (1 - width / 0.085))
        assert k == 0 or g["grasp_quality"] < grasps[k - 1]["grasp_quality"]
    # the JSON's retreat pose: the grasp lifted, its orientation kept
    g0 = plan_doc["grasps"][0]
    lift = np.array(g0["retreat_pose"]) - np.array(g0["pose"])
    assert np.allclose(lift[:3, :3], 0) and np.allclose(lift[:3, 3], [0, 0, 0.1])


def test_a_lift_blocked_by_another_object_retreats_back_along_the_approach():
    """lift_clear: the closed hand lifted 0.1 m up meets a shelf of another object's points over
    it, not one beside it; robot_poses then backs that grasp off along its approach instead."""
    from pairgrasp.config import GripperParams
    from pairgrasp.output.robot import robot_poses
    from pairgrasp.reach.collision import Obstacles, lift_clear

    g = GripperParams()
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])        # approach straight down
    T[:3, 3] = [0.0, 0.0, 0.05]
    x, y = np.meshgrid(np.linspace(-0.05, 0.05, 21), np.linspace(-0.05, 0.05, 21))
    shelf = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.05 + g.palm_depth
                                                             + g.finger_length + 0.01)])
    up = np.array([0.0, 0.0, 1.0])
    above, beside = Obstacles.of(shelf), Obstacles.of(shelf + [0.4, 0.0, 0.0])
    assert not lift_clear(above, T[None], [0.04], g, up, 0.1)[0]
    assert lift_clear(beside, T[None], [0.04], g, up, 0.1)[0]
    assert lift_clear(above, T[None], [0.04], g, up, 0.005)[0]          # a short lift stops below
    # the grasped object's own points (exempt) move with the hand: no obstacle to its lift
    own = dataclasses.replace(above, exempt=np.ones(len(above.points), dtype=bool))
    assert lift_clear(own, T[None], [0.04], g, up, 0.1)[0]
    p = PlanParams()
    two = np.stack([T, T])
    out = robot_poses(two, p, np.array([[0.0, 0.0, 1.0], [np.nan] * 3]))["retreat_pose"]
    assert np.allclose(out[0][:3, 3], T[:3, 3] + [0, 0, p.collision.retreat_distance])
    assert np.allclose(out[1][:3, 3], T[:3, 3] - p.collision.retreat_distance * T[:3, 2])


def test_a_scene_grasp_whose_lift_meets_another_object_retreats_along_its_approach():
    """The scene's wiring of lift_clear: a shelf of another object's points put over grasps[0]
    turns its retreat (the document's retreat_pose) from the lift into the way back along its
    approach; the other grasps keep the lift."""
    from pairgrasp.camera import load_depth, load_extrinsic, load_intrinsics
    from pairgrasp.method.scene import plan_scene
    from pairgrasp.output.report import scene_document
    from pairgrasp.perception.scene_input import scene_from_depth

    fixtures = Path(__file__).resolve().parent / "fixtures"
    intr = load_intrinsics(fixtures / "frame_camera.json")
    scene = scene_from_depth(load_depth(fixtures / "frame.png", intr), intr,
                             load_extrinsic(fixtures / "frame_camera.json"))
    sp = plan_scene(scene)
    assert sp.frame == "world" and np.allclose(sp.retreat_up, [0.0, 0.0, 1.0])
    k = int(sp.grasp_objects[0])
    obs = sp.objects[k].result.obstacles
    c = sp.grasps.poses[0][:3, 3]
    x, y = np.meshgrid(np.linspace(-0.06, 0.06, 25), np.linspace(-0.06, 0.06, 25))
    shelf = np.column_stack([c[0] + x.ravel(), c[1] + y.ravel(), np.full(x.size, c[2] + 0.2)])
    blocked = dataclasses.replace(obs, points=np.concatenate([obs.points, shelf]),
                                  exempt=np.concatenate([obs.exempt, np.zeros(len(shelf), bool)]))
    objects = list(sp.objects)
    objects[k] = dataclasses.replace(objects[k], result=dataclasses.replace(
        objects[k].result, obstacles=blocked))
    sp2 = dataclasses.replace(sp, objects=objects)
    assert np.isnan(sp2.retreat_up[0]).all()
    doc = scene_document(sp2)
    g0 = doc["grasps"][0]
    back = np.array(g0["pose"])[:3, 3] - PlanParams().collision.retreat_distance * \
        np.array(g0["pose"])[:3, 2]
    assert np.allclose(np.array(g0["retreat_pose"])[:3, 3], back)
    lifted = [g for g, u in zip(doc["grasps"], sp2.retreat_up) if np.isfinite(u).all()]
    assert all(np.allclose(np.array(g["retreat_pose"])[:3, 3] - np.array(g["pose"])[:3, 3],
                           [0, 0, 0.1]) for g in lifted)
