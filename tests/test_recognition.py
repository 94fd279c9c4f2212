"""Recognition (SAC-IA on FPFH + ICP) against the built-in model database."""
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pairgrasp.perception.camera import KINECT_V1, depth_to_valid_points, transform_points
from pairgrasp.app.cli import main
from pairgrasp.recognition import (CACHE_NAME, ModelDatabaseError, build_database, recognize,
                                   rotation_error)
from pairgrasp.synthetic.models import BUILTIN_MODELS, write_builtin_models, write_obj
from pairgrasp.synthetic.scenes import Scene, camera_on_sphere


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    folder = tmp_path_factory.mktemp("models")
    write_builtin_models(folder)
    models, info = build_database(folder)
    return folder, models, info


def single_view(name, seed):
    """One Kinect-like view (0.5-0.8 m, noise) of a built-in model in a random pose."""
    rng = np.random.default_rng(seed)
    v, f = BUILTIN_MODELS[name][0]()
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
    T[:3, 3] = [0.0, 0.0, 0.1]
    cam = camera_on_sphere([0, 0, 0.1], rng.uniform(0.5, 0.8), np.radians(rng.uniform(35, 70)),
                           rng.uniform(0, 2 * np.pi))
    depth = Scene().add(v, f, T=T).render(cam, seed=seed)
    return transform_points(cam, depth_to_valid_points(depth, KINECT_V1)), T, cam


def test_cache_is_used_rebuilt_on_change_and_on_corruption(db, tmp_path):
    folder, models, info = db
    assert info["cache"] == "rebuilt" and len(models) == 10
    again, info2 = build_database(folder)
    assert info2["cache"] == "used" and [m.name for m in again] == [m.name for m in models]
    assert np.array_equal(again[0].fpfh, models[0].fpfh)
    # the prefilter's view descriptors come from the cache, not computed again
    assert "views" in again[0].__dict__ and np.array_equal(again[0].views, models[0].views)
    # a changed model file, changed parameters, a corrupt cache: rebuilt each time
    own = tmp_path / "m"
    write_builtin_models(own)
    build_database(own)
    v, f = BUILTIN_MODELS["box"][0]()
    write_obj(own / "box.obj", v * 1.1, f)
    assert build_database(own)[1]["reason"] == "a model file changed"
    assert build_database(own, voxel_size=0.006)[1]["reason"] == "parameters changed"
    (own / CACHE_NAME).write_bytes(b"not an npz")
    _, info3 = build_database(own, voxel_size=0.006)
    assert info3["cache"] == "rebuilt" and "unreadable" in info3["reason"]


def test_bad_model_folders(tmp_path):
    with pytest.raises(ModelDatabaseError, match="not found"):
        build_database(tmp_path / "nope")
    with pytest.raises(ModelDatabaseError, match="no model files"):
        build_database(tmp_path)
    (tmp_path / "bad.obj").write_text("this is no mesh\n")
    with pytest.raises(ModelDatabaseError, match="unreadable model bad.obj"):
        build_database(tmp_path)
    (tmp_path / "bad.obj").unlink()
    np.save(tmp_path / "tiny.npy", np.random.default_rng(0).random((10, 3)) * 0.01)
    with pytest.raises(ModelDatabaseError, match="too few points"):
        build_database(tmp_path)


def test_recognition_on_a_fixed_set_of_views(db):
    """Twenty views, two per model: the issue's targets, the right model in at least 90% of the
    views and, of those, the pose within 5 degrees and 5 mm in at least 90% (the measured rates
    over more views are in benchmarks/bench_recognition.py)."""
    _, models, _ = db
    right, good_pose = 0, 0
    for k, name in enumerate(sorted(BUILTIN_MODELS)):
        for s in range(2):
            pts, T, cam = single_view(name, 100 + 2 * k + s)
            match, table = recognize(pts, models, viewpoint=cam[:3, 3])
            assert len(table) == 10
            if match is None or match.model.name != name:
                continue
            right += 1
            sym = BUILTIN_MODELS[name][1]
            err_r = rotation_error(match.pose[:3, :3], T[:3, :3], sym)
            err_t = np.linalg.norm(match.centroid() - (T[:3, :3] @ match.model.centroid + T[:3, 3]))
            good_pose += err_r <= np.radians(5) and err_t <= 0.005
    assert right >= 18                # measured 20 of 20 here
    assert good_pose >= 0.9 * right   # measured 19 of those 20


def test_same_input_same_match(db):
    _, models, _ = db
    pts, _, cam = single_view("t-profile", 7)
    a, _ = recognize(pts, models, viewpoint=cam[:3, 3])
    b, _ = recognize(pts.copy(), models, viewpoint=cam[:3, 3])
    assert a.model.name == b.model.name and np.array_equal(a.pose, b.pose)   # bit for bit
    assert a.fitness == b.fitness and a.rmse == b.rmse


def test_the_cache_never_follows_a_symlink_and_checks_its_arrays(db, tmp_path):
    """A symlinked cache is replaced by a file (its target untouched); a cache with valid
    metadata but NaN arrays is rebuilt, not trusted."""
    own = tmp_path / "m"
    write_builtin_models(own)
    target = tmp_path / "elsewhere.npz"
    target.write_bytes(b"keep me")
    (own / CACHE_NAME).symlink_to(target)
    _, info = build_database(own)
    assert info["cache"] == "rebuilt" and "symbolic link" in info["reason"]
    assert target.read_bytes() == b"keep me" and not (own / CACHE_NAME).is_symlink()
    with np.load(own / CACHE_NAME, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["p0"] = np.full_like(arrays["p0"], np.nan)
    np.savez_compressed(own / CACHE_NAME, **arrays)
    _, info2 = build_database(own)
    assert info2["cache"] == "rebuilt" and "invalid arrays" in info2["reason"]
    assert build_database(own)[1]["cache"] == "used"


def test_rotation_error_modulo_symmetry():
    R = Rotation.from_euler("z", 0.7).as_matrix()
    assert rotation_error(R, np.eye(3), "zinf") == pytest.approx(0.0, abs=1e-9)
    assert rotation_error(Rotation.from_euler("z", np.pi).as_matrix(), np.eye(3), "z2") == pytest.approx(0.0, abs=1e-7)
    assert rotation_error(R, np.eye(3), "none") == pytest.approx(0.7)


def test_plan_with_models_uses_the_template(db, tmp_path, capsys):
    from pairgrasp.synthetic.scenes import tabletop_scene

    folder, _, _ = db
    scene, placed = tabletop_scene([BUILTIN_MODELS["t-profile"][0]()], seed=3)
    cam = camera_on_sphere([0, 0, 0.04], 0.6, np.radians(55), 0.8)
    np.save(tmp_path / "d.npy", scene.render(cam, seed=2))
    (tmp_path / "cam.json").write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": cam.tolist()}))
    out = tmp_path / "plan.json"
    assert main(["plan", str(tmp_path / "d.npy"), "--intrinsics", str(tmp_path / "cam.json"),
                 "--extrinsic", str(tmp_path / "cam.json"), "--models", str(folder),
                 "--json", str(out), "--quiet"]) == 0
    rec = json.loads(out.read_text())["object"]["recognition"]
    assert rec["matched"] and rec["model"] == "t-profile" and rec["centroid_kind"] == "volume"
    # upright, its volume centroid about 0.0268 m above the table (the plane removal also takes
    # the bottom 6 mm of the view, so the fit may ride up a little)
    pose = np.array(rec["pose"])
    assert pose.shape == (4, 4) and pose[2, 2] > 0.95
    assert rec["centroid"][2] == pytest.approx(0.0268, abs=0.012)


def test_a_smaller_look_alike_is_never_registered_and_the_prefilter_keeps_k(tmp_path):
    """The box and the same box at 0.7x: a view of the full-size box is too large for the
    look-alike, which the size test drops before any registration (its row says why); the
    full-size box is recognised. With prefilter = 1 only one model is registered, and the
    others' rows say they were not among the nearest (of 4 left; 2 or fewer are all registered)."""
    v, f = BUILTIN_MODELS["box"][0]()
    write_obj(tmp_path / "box.obj", v, f)
    write_obj(tmp_path / "box-0.7x.obj", v * 0.7, f)
    for other in ("cylinder", "hex-prism", "plate"):      # more than 2 x prefilter left
        v2, f2 = BUILTIN_MODELS[other][0]()
        write_obj(tmp_path / f"{other}.obj", v2, f2)
    models, _ = build_database(tmp_path)
    hits = 0
    for seed in (11, 12, 13):
        pts, T, cam = single_view("box", seed)
        match, table = recognize(pts, models, viewpoint=cam[:3, 3])
        small = next(r for r in table if r["name"] == "box-0.7x")
        assert "smaller than the view" in small["skipped"]
        hits += match is not None and match.model.name == "box"
        _, one = recognize(pts, models, viewpoint=cam[:3, 3], prefilter=1)
        registered = [r for r in one if "skipped" not in r]
        assert len(registered) == 1
        assert any("not among the 1 nearest" in r.get("skipped", "") for r in one)
    assert hits == 3
    small_hits = 0
    for seed in (21, 22, 23):       # and the look-alike's views: the small box, not the big one
        rng = np.random.default_rng(seed)
        T = np.eye(4)
        T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
        T[:3, 3] = [0.0, 0.0, 0.1]
        cam = camera_on_sphere([0, 0, 0.1], rng.uniform(0.5, 0.7), np.radians(50), rng.uniform(0, 6))
        depth = Scene().add(v * 0.7, f, T=T).render(cam, seed=seed)
        pts = transform_points(cam, depth_to_valid_points(depth, KINECT_V1))
        match, _ = recognize(pts, models, viewpoint=cam[:3, 3])
        small_hits += match is not None and match.model.name == "box-0.7x"
    assert small_hits == 3


def test_a_face_on_view_on_a_table_is_the_model_resting_there(db):
    """A box lying flat seen from nearly straight above shows one face, which a plate floating
    at its height fits as well; with the support plane the resting poses are hypotheses too and,
    among near-equal fits, the pose resting on the table wins. The same box standing up, seen
    from straight above, likewise (its top face fits several parts in free space)."""
    from pairgrasp.config import PlanParams
    from pairgrasp.perception.scene_input import scene_from_depth
    from pairgrasp.method.scene import segment
    from pairgrasp.synthetic.scenes import tabletop_scene
    from pairgrasp.synthetic.shapes import box

    _, models, _ = db
    right = {}
    for size, elev in (((0.05, 0.08, 0.035), 85), ((0.035, 0.05, 0.08), 89)):
        for seed in range(3):
            scene, _ = tabletop_scene([box(size)], seed=seed)
            T = camera_on_sphere([0, 0, 0.02], 0.6, np.radians(elev), 0.3 * seed)
            sc = scene_from_depth(scene.render(T, KINECT_V1, seed=seed), KINECT_V1, T)
            seg = segment(sc, PlanParams())
            pts = seg.cloud[seg.clusters[0]]
            match, _ = recognize(pts, models, viewpoint=sc.camera_position, support=seg.support)
            right[size] = right.get(size, 0) + (match is not None and match.model.name == "box")
            if match is not None and match.model.name == "box":     # resting on the table
                low = (match.template() @ seg.support[:3] + seg.support[3]).min()
                assert abs(low) <= 0.012
    assert right[(0.05, 0.08, 0.035)] == 3 and right[(0.035, 0.05, 0.08)] >= 2


def test_an_object_not_in_the_catalogue_is_unknown_not_the_nearest_model(tmp_path):
    """Issue 35: 'unknown' is an answer. A ball (6.4 cm, a tennis ball's size) seen against a
    catalogue of a small box, a can and a plate is no match, although the box fits inside its
    view everywhere (its coverage is 1.0: fitness alone told them apart before, at 0.7, and
    matched it); the box seen against the ball and the can is no match either; each is found
    against the catalogue that holds it."""
    from pairgrasp._common import o3d
    from pairgrasp.synthetic.shapes import box, cylinder

    ball = o3d.geometry.TriangleMesh.create_sphere(radius=0.032, resolution=40)
    shapes = {"ball": (np.asarray(ball.vertices), np.asarray(ball.triangles)),
              "small-box": box((0.035, 0.045, 0.025)), "can": cylinder(0.033, 0.1),
              "plate": box((0.09, 0.07, 0.008))}
    folders = {}
    for label, names in (("all", shapes), ("no-ball", ("small-box", "can", "plate")),
                         ("no-box", ("ball", "can", "plate"))):
        folders[label] = tmp_path / label
        folders[label].mkdir()
        for name in names:
            v, f = shapes[name]
            write_obj(folders[label] / f"{name}.obj", v - (v.min(axis=0) + v.max(axis=0)) / 2, f)
    dbs = {label: build_database(folder)[0] for label, folder in folders.items()}
    for k, (name, without) in enumerate((("ball", "no-ball"), ("small-box", "no-box"))):
        for seed in range(3):
            rng = np.random.default_rng([35, k, seed])
            v, f = shapes[name]
            T = np.eye(4)
            T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
            T[:3, 3] = [0.0, 0.0, 0.1]
            cam = camera_on_sphere([0, 0, 0.1], rng.uniform(0.5, 0.8),
                                   np.radians(rng.uniform(35, 70)), rng.uniform(0, 2 * np.pi))
            depth = Scene().add(v - (v.min(axis=0) + v.max(axis=0)) / 2, f, T=T).render(cam, seed=seed)
            pts = transform_points(cam, depth_to_valid_points(depth, KINECT_V1))
            match, table = recognize(pts, dbs[without], viewpoint=cam[:3, 3])
            assert match is None, (name, match.model.name, match.fitness, match.coverage)
            assert all("normal_rmse" in row for row in table if "skipped" not in row)
            found, _ = recognize(pts, dbs["all"], viewpoint=cam[:3, 3])
            assert found is not None and found.model.name == name


def test_an_object_folder_is_a_model_its_quads_and_scale_read(tmp_path):
    """The pybullet-object-models layout: a folder with model.urdf names its visual mesh and
    scale; an OBJ of quads (which Open3D's reader skips) is read as triangles; the model is
    named after the folder, at the URDF's scale."""
    v, f = BUILTIN_MODELS["box"][0]()
    folder = tmp_path / "YcbLikeBox"
    folder.mkdir()
    # the box's triangles paired into quads where two share an edge (as a scan's mesh holds them)
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v * 2.0]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f[1::2]]
    lines += [f"f {a + 1} {b + 1} {c + 1} {a + 1}" for a, b, c in f[::2]]   # degenerate quads
    (folder / "visual.obj").write_text("\n".join(lines) + "\n")
    (folder / "model.urdf").write_text(
        '<robot name="b"><link name="base"><inertial><mass value="0.1"/></inertial><visual>'
        '<geometry><mesh filename="visual.obj" scale="0.5 0.5 0.5"/></geometry></visual>'
        '</link></robot>')
    write_obj(tmp_path / "plain.obj", v, f)
    models, _ = build_database(tmp_path)
    by_name = {m.name: m for m in models}
    assert set(by_name) == {"YcbLikeBox", "plain"}
    ext = np.ptp(by_name["YcbLikeBox"].points, axis=0)
    np.testing.assert_allclose(ext, np.ptp(by_name["plain"].points, axis=0), atol=0.006)
    (folder / "model.urdf").write_text('<robot name="b"><link name="base"/></robot>')
    with pytest.raises(ModelDatabaseError, match="names no <visual> mesh"):
        build_database(tmp_path, rebuild=True)


def test_an_object_folders_model_is_in_its_urdf_links_frame(tmp_path):
    """A URDF's <visual> <origin> places the mesh in the link's frame (the frame a simulator
    reports the object's pose in): the model is that placed mesh, so that T_scene_model is the
    link's pose (the YCB mustard bottle's visual is turned 1.57 rad about z)."""
    v, f = BUILTIN_MODELS["box"][0]()
    folder = tmp_path / "Turned"
    folder.mkdir()
    write_obj(folder / "visual.obj", v, f)
    urdf = ('<robot name="b"><link name="base"><inertial><mass value="0.1"/></inertial><visual>'
            '<origin rpy="{rpy}" xyz="0.01 0.02 0.0"/><geometry><mesh filename="visual.obj" '
            'scale="1 1 1"/></geometry></visual></link></robot>')
    (folder / "model.urdf").write_text(urdf.format(rpy="0 0 1.5708"))
    write_obj(tmp_path / "plain.obj", v, f)
    models, _ = build_database(tmp_path)
    by_name = {m.name: m for m in models}
    turned, plain = by_name["Turned"], by_name["plain"]
    ext, ext0 = np.ptp(turned.points, axis=0), np.ptp(plain.points, axis=0)
    assert abs(ext0[0] - ext0[1]) > 0.01                      # the box's x and y differ
    np.testing.assert_allclose(ext, ext0[[1, 0, 2]], atol=0.006)
    # the centroid turned a quarter about z (x, y -> -y, x) and moved by xyz
    c0 = plain.centroid
    np.testing.assert_allclose(turned.centroid, [-c0[1] + 0.01, c0[0] + 0.02, c0[2]], atol=1e-3)
    from pairgrasp.recognition.database import _load_mesh_of
    mv, _ = _load_mesh_of(folder)
    np.testing.assert_allclose(mv.mean(axis=0), [-v[:, 1].mean() + 0.01, v[:, 0].mean() + 0.02,
                                                 v[:, 2].mean()], atol=1e-4)
    (folder / "model.urdf").write_text(urdf.format(rpy="0 0 zero"))
    with pytest.raises(ModelDatabaseError, match="visual <origin> must give three numbers"):
        build_database(tmp_path, rebuild=True)


def test_a_symmetric_models_pose_and_grasp_do_not_depend_on_which_turn_icp_found(tmp_path):
    """Issue 35: a can (turns about its axis) and a ball (any turn) match their view in a family
    of poses; recognition returns the member the camera fixes, so that the template and the
    grasp planned on it are the same whichever member ICP found. A box with a square section
    and a hex prism (whose turns a grasp sees) are not taken for symmetric."""
    import pairgrasp
    from pairgrasp._common import o3d
    from pairgrasp.recognition.symmetry import canonical_pose, symmetry_of
    from pairgrasp.synthetic.shapes import box, cylinder, hex_prism

    ball = o3d.geometry.TriangleMesh.create_sphere(radius=0.032, resolution=40)
    meshes = {"can": cylinder(0.033, 0.1), "ball": (np.asarray(ball.vertices),
                                                    np.asarray(ball.triangles)),
              "square-box": box((0.05, 0.05, 0.1)), "hex": hex_prism(0.045, 0.03)}
    for name, (v, f) in meshes.items():
        write_obj(tmp_path / f"{name}.obj", v, f)
    models = {m.name: m for m in build_database(tmp_path)[0]}
    kinds = {name: symmetry_of(m, 0.005) for name, m in models.items()}
    assert {k: s.kind for k, s in kinds.items()} == {"can": "axis", "ball": "ball",
                                                      "square-box": "none", "hex": "none"}
    assert abs(kinds["can"].axis[2]) > 0.99                  # the cylinder's own axis (z)
    viewpoint = np.array([0.1, -0.5, 0.6])
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [20, 10, 5], degrees=True).as_matrix()
    T[:3, 3] = [0.1, 0.0, 0.05]
    for name in ("can", "ball"):
        sym, m = kinds[name], models[name]
        axis = sym.axis if sym.kind == "axis" else np.array([0.3, 0.5, 0.8]) / np.sqrt(0.98)
        grasps, poses = [], []
        for degrees in (0.0, 60.0, 133.0):
            M = np.eye(4)
            M[:3, :3] = Rotation.from_rotvec(np.radians(degrees) * axis).as_matrix()
            M[:3, 3] = sym.centre - M[:3, :3] @ sym.centre          # turned about its centre
            Tc = canonical_pose(sym, T @ M, viewpoint)
            poses.append(Tc)
            g = pairgrasp.plan(m.points @ Tc[:3, :3].T + Tc[:3, 3], max_opening=0.085,
                               viewpoint=viewpoint).grasps
            grasps.append((g.centers[0], g.approach_axes[0], g.widths[0]))
        for Tc, (c, a, w) in zip(poses[1:], grasps[1:]):
            np.testing.assert_allclose(Tc, poses[0], atol=1e-9)
            np.testing.assert_allclose(c, grasps[0][0], atol=1e-9)
            np.testing.assert_allclose(a, grasps[0][1], atol=1e-9)
