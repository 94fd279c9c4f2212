"""Scenes: a table and objects seen by a Kinect-like camera; segmentation and planning."""
import json

import numpy as np
import pytest

from pairgrasp.perception.camera import KINECT_V1, save_depth_png
from pairgrasp.app.cli import main
from pairgrasp.config import PlanParams
from pairgrasp.errors import SegmentationError
from pairgrasp.method.scene import plan_scene, scene_from_cloud, scene_from_depth
from pairgrasp.synthetic.shapes import box, revolving_body
from pairgrasp.synthetic.scenes import Scene, camera_on_sphere, tabletop_scene

U = 0.085


def _inside(points, lo, hi, margin=0.01):
    return np.all((points >= lo - margin) & (points <= hi + margin), axis=-1)


@pytest.fixture(scope="module")
def one_object():
    """A table and a 0.05 x 0.06 x 0.12 m box; camera 0.65 m away at 50 degrees elevation."""
    scene, placed = tabletop_scene([box((0.05, 0.06, 0.12))], seed=4)
    T = camera_on_sphere([0, 0, 0.06], 0.65, np.radians(50), 0.4)
    depth = scene.render(T, seed=1)
    return depth, T, scene


@pytest.fixture(scope="module")
def three_objects():
    """Three objects in a row at x = -0.15, 0, 0.15; the camera looks at the middle one."""
    objs = [box((0.04, 0.05, 0.09)), revolving_body(0.5), box((0.03, 0.07, 0.05))]
    scene, placed = tabletop_scene(objs, seed=2)
    T = camera_on_sphere([0, 0, 0.05], 0.7, np.radians(55), -0.2)
    return scene.render(T, seed=3), T, placed


def test_table_is_removed_and_the_grasp_is_on_the_object(one_object):
    depth, T, _ = one_object
    sp = plan_scene(scene_from_depth(depth, KINECT_V1, T))
    assert sp.mode == "scene" and sp.frame == "world" and sp.n_clusters == 1
    obj = sp.objects[sp.target]
    # the table (z <= 0) is gone: every object point stands above it
    assert obj.points[:, 2].min() > 0.003
    # the object's points are the box: x, y within its (rotated) footprint, z up to 0.12
    assert np.linalg.norm(obj.points[:, :2], axis=1).max() < 0.045
    assert obj.points[:, 2].max() == pytest.approx(0.12, abs=0.01)
    g = sp.result.grasps
    assert len(g) > 0
    # the grasp's contacts and centre lie on / in the object (world frame)
    assert _inside(g.centers, np.array([-0.04, -0.04, 0.0]), np.array([0.04, 0.04, 0.12])).all()
    assert np.all(g.widths <= 0.9 * U)
    # the paper's approach (tilt 0) points from the camera toward the object; tilted ones are
    # rotations of it about the closing axis, and none comes from below the table
    paper = g.approach_tilts == 0
    assert np.all(g.approach_axes[paper] @ (sp.result.frame.centroid - T[:3, 3]) > 0)
    assert np.all((g.centers - 0.1 * g.approach_axes)[:, 2] > 0)


def test_target_is_nearest_the_optical_axis(three_objects):
    depth, T, placed = three_objects
    sp = plan_scene(scene_from_depth(depth, KINECT_V1, T), PlanParams().replace(scene={"target": "axis"}))
    assert sp.n_clusters == 3
    c = sp.objects[sp.target].centroid
    assert np.linalg.norm(c[:2] - placed[1][:2, 3]) < 0.03       # the middle one


def test_largest_and_point_targets_and_all_objects(three_objects):
    depth, T, placed = three_objects
    scene = scene_from_depth(depth, KINECT_V1, T)
    largest = plan_scene(scene, PlanParams().replace(scene={"target": "largest"}))
    sizes = [o.size for o in plan_scene(scene, all_objects=True).objects]
    assert largest.objects[largest.target].size == max(sizes)
    assert [o.planned for o in largest.objects].count(True) == 1      # one object planned
    near = plan_scene(scene, PlanParams().replace(scene={"target": "point", "target_point": (0.15, 0, 0)}))
    assert np.linalg.norm(near.objects[near.target].centroid[:2] - placed[2][:2, 3]) < 0.03
    # the same objects, in the same order, whatever the target
    assert [o.size for o in near.objects] == sizes == [o.size for o in largest.objects]
    every = plan_scene(scene, all_objects=True)
    assert len(every.objects) == 3
    for o in every.objects:
        assert o.result is not None and len(o.result.grasps) > 0
        assert _inside(o.result.grasps.centers, o.bbox_min, o.bbox_max).all()


def test_scene_cloud_in_camera_frame_equals_depth_path(one_object):
    depth, T, _ = one_object
    from pairgrasp.perception.camera import depth_to_points
    cam_pts = depth_to_points(depth, KINECT_V1)
    a = plan_scene(scene_from_depth(depth, KINECT_V1, T))
    b = plan_scene(scene_from_cloud(cam_pts, T_world_camera=T))
    assert b.mode == "scene"
    assert np.allclose(a.result.grasps.poses, b.result.grasps.poses)
    # without the extrinsic the grasps come out in the camera frame: the same object, moved by
    # T^-1 (the voxel grid is aligned with the frame, so the points differ slightly)
    c = plan_scene(scene_from_cloud(cam_pts))
    assert c.frame == "cloud" and c.mode == "scene"
    Ti = np.linalg.inv(T)
    assert np.linalg.norm(c.result.frame.centroid - (Ti[:3, :3] @ a.result.frame.centroid + Ti[:3, 3])) < 0.004
    # (a 5 x 6 cm footprint: grasps across either side score alike, so compare with a's top 5)
    assert np.abs(a.result.grasps.widths - c.result.grasps.widths[0]).min() < 0.01


def test_same_seed_same_result(one_object):
    depth, T, _ = one_object
    a = plan_scene(scene_from_depth(depth, KINECT_V1, T))
    b = plan_scene(scene_from_depth(depth.copy(), KINECT_V1, T))
    assert np.array_equal(a.result.grasps.poses, b.result.grasps.poses)


def test_object_cloud_is_detected_as_segmented(revolving_body):
    sp = plan_scene(scene_from_cloud(revolving_body))
    assert sp.mode == "segmented" and sp.result.diagnostics["n_points"] == len(revolving_body)


def test_no_plane_where_required():
    scene = Scene().add(*box((0.05, 0.06, 0.12)))           # a box floating, no table
    T = camera_on_sphere([0, 0, 0.06], 0.6, np.radians(40), 0.0)
    with pytest.raises(SegmentationError, match="--no-plane"):
        plan_scene(scene_from_depth(scene.render(T, seed=0), KINECT_V1, T))
    sp = plan_scene(scene_from_depth(scene.render(T, seed=0), KINECT_V1, T),
                    PlanParams().replace(scene={"plane": "none"}))
    assert sp.mode == "scene-no-plane" and len(sp.result.grasps) > 0


def test_no_cluster_left_gives_counts(one_object):
    depth, T, _ = one_object
    with pytest.raises(SegmentationError, match=r"no cluster.*points per stage: input 307200"):
        plan_scene(scene_from_depth(depth, KINECT_V1, T),
                   PlanParams().replace(scene={"min_cluster_size": 100000}))


# ------------------------------------------------------------------------------ the CLI
@pytest.fixture(scope="module")
def scene_files(one_object, tmp_path_factory):
    depth, T, _ = one_object
    d = tmp_path_factory.mktemp("scene")
    save_depth_png(d / "depth.png", depth, KINECT_V1)
    (d / "camera.json").write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": T.tolist()}))
    return d


def test_cli_plans_a_depth_image(scene_files, tmp_path, capsys):
    out = tmp_path / "plan.json"
    cam = scene_files / "camera.json"
    code = main(["plan", str(scene_files / "depth.png"), "--intrinsics", str(cam), "--extrinsic",
                 str(cam), "--json", str(out)])
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["frame"] == "world" and doc["scene"]["mode"] == "scene"
    assert doc["object"]["cluster"]["size"] > 100 and len(doc["object"]["cluster"]["bbox_min"]) == 3
    stages = [s["stage"] for s in doc["diagnostics"]["stages"]]
    assert stages[:7] == ["input", "valid", "workspace", "plane", "voxel", "denoise", "cluster"]
    assert all("points" in s and "ms" in s for s in doc["diagnostics"]["stages"])
    assert len(doc["grasps"]) > 0
    assert np.allclose(doc["scene"]["camera_position"], json.loads(cam.read_text())["T_world_camera"][0][3:] +
                       [r[3] for r in json.loads(cam.read_text())["T_world_camera"][1:3]])


def test_cli_all_objects(three_objects, tmp_path, capsys):
    depth, T, _ = three_objects
    np.save(tmp_path / "depth.npy", depth)
    (tmp_path / "cam.json").write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": T.tolist()}))
    out = tmp_path / "plan.json"
    assert main(["plan", str(tmp_path / "depth.npy"), "--intrinsics", str(tmp_path / "cam.json"),
                 "--extrinsic", str(tmp_path / "cam.json"), "--all-objects", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert len(doc["objects"]) == 3 and sum(o["target"] for o in doc["objects"]) == 1
    assert all(len(o["grasps"]) > 0 for o in doc["objects"])


def _one_line_error(capsys, argv, *needles):
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pairgrasp: error:"), err
    for n in needles:
        assert n in err[0], err[0]


def test_cli_bad_scene_inputs(scene_files, tmp_path, capsys):
    png, cam = scene_files / "depth.png", scene_files / "camera.json"
    _one_line_error(capsys, ["plan", png], "needs --intrinsics")
    small = tmp_path / "small.json"
    small.write_text(json.dumps({**KINECT_V1.to_dict(), "width": 320, "height": 240}))
    _one_line_error(capsys, ["plan", png, "--intrinsics", small], "640x480", "320x240")
    zero = tmp_path / "zero.npy"
    np.save(zero, np.zeros((480, 640)))
    _one_line_error(capsys, ["plan", zero, "--intrinsics", cam], "no valid depth")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"T_world_camera": (2 * np.eye(4)).tolist()}))
    _one_line_error(capsys, ["plan", png, "--intrinsics", cam, "--extrinsic", bad], "not a rigid transform")
    _one_line_error(capsys, ["plan", png, "--intrinsics", cam, "--min-cluster-size", 100000],
                    "no cluster", "input 307200")


def test_a_table_whose_noise_tail_reaches_above_the_band_is_still_the_support():
    """A table whose readings scatter above the inlier band all over it (1 in 100 points 7-12 mm
    up) with a small box on it: the convex hull of what lies above the plane spans the table,
    but what stands on it covers a box's few grid cells: the plane is the support."""
    from pairgrasp.perception.segmentation import remove_support_plane

    rng = np.random.default_rng(34)
    table = np.column_stack([rng.uniform(-0.4, 0.4, 40000), rng.uniform(-0.3, 0.3, 40000),
                             rng.normal(0.0, 0.001, 40000)])
    table[::100, 2] = rng.uniform(0.007, 0.012, 400)       # the noise tail, above the band
    box_pts = rng.random((3000, 3)) * [0.05, 0.05, 0.08] + [0.1, 0.0, 0.0]
    above, fit = remove_support_plane(np.vstack([table, box_pts]), np.array([0.0, -0.5, 0.6]),
                                      distance=0.006)
    assert fit.support, fit.reason
    assert len(above) >= 2900
