"""The command-line program: outputs, the JSON contract, and one-line errors for bad input."""
import json
import subprocess
import sys

import numpy as np
import pytest

from pairgrasp.app.cli import main
from pairgrasp.perception.cloud_io import save_cloud
from pairgrasp.synthetic.shapes import box, revolving_body_cloud, sample_surface


@pytest.fixture(scope="module")
def body_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("clouds") / "body.ply"
    save_cloud(path, revolving_body_cloud(n=8000, seed=1, noise=0.0002))
    return path


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code, err, *needles):
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pairgrasp: error: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]


def test_plan_writes_the_documented_json(body_file, tmp_path, capsys):
    out = tmp_path / "plan.json"
    code, text, _ = run(["plan", body_file, "--max-opening", 0.085, "--top-k", 3,
                         "--include-boundary", "--json", out], capsys)
    assert code == 0 and "rank" in text and "theta_i" in text
    doc = json.loads(out.read_text())
    assert doc["schema"] == "pairgrasp.plan/1"
    for key in ("units", "frame", "gripper", "strategy", "weights", "object", "boundary",
                "candidates", "grasps", "diagnostics", "timing_ms"):
        assert key in doc
    assert doc["gripper"]["max_opening"] == 0.085 and doc["gripper"]["width_margin"] == 0.1
    assert doc["weights"] == {"angle": 0.75, "centroid": 0.25}
    assert len(doc["object"]["axes"]) == 3 and doc["object"]["n_points"] == 8000
    assert len(doc["grasps"]) == 3
    g = doc["grasps"][0]
    for key in ("rank", "indices", "contacts", "normals", "center", "closing_axis", "approach_axis",
                "width", "theta", "centroid_distance", "score_angle", "score_centroid", "score", "pose"):
        assert key in g
    assert g["rank"] == 1 and np.array(g["pose"]).shape == (4, 4)
    pts = np.array(doc["boundary"]["points"])
    i, j = g["indices"]
    # the boundary points, moved with the grasp along its approach by depth_offset
    moved = np.array([pts[i], pts[j]]) + g["depth_offset"] * np.array(g["approach_axis"])
    assert np.allclose(g["contacts"], moved)
    assert doc["candidates"]["count"] > 0 and doc["candidates"]["max_centroid_distance"] > 0
    assert "total" in doc["timing_ms"]


def test_boundary_only_when_asked(body_file, tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert run(["plan", body_file, "--json", out, "--quiet"], capsys)[0] == 0
    assert "boundary" not in json.loads(out.read_text())


def test_compare_prints_three_strategies(body_file, capsys):
    code, text, _ = run(["compare", body_file, "--max-opening", 0.085], capsys)
    assert code == 0
    for s in ("strategy: angle", "strategy: centroid", "strategy: combined"):
        assert s in text


def test_config_file_and_flags(body_file, tmp_path, capsys):
    cfg = tmp_path / "p.toml"
    cfg.write_text('top_k = 2\n[scoring]\nstrategy = "angle"\n[gripper]\nmax_opening = 0.1\n')
    out = tmp_path / "plan.json"
    assert run(["plan", body_file, "--config", cfg, "--json", out, "--quiet"], capsys)[0] == 0
    doc = json.loads(out.read_text())
    assert doc["strategy"] == "angle" and len(doc["grasps"]) == 2 and doc["gripper"]["max_opening"] == 0.1
    assert run(["plan", body_file, "--config", cfg, "--top-k", 4, "--json", out, "--quiet"], capsys)[0] == 0
    assert len(json.loads(out.read_text())["grasps"]) == 4


def test_formats_load_the_same_points(tmp_path):
    from pairgrasp.perception.cloud_io import load_cloud
    pts = revolving_body_cloud(n=500, seed=2)
    for ext in (".ply", ".pcd", ".xyz", ".npy"):
        save_cloud(tmp_path / f"c{ext}", pts)
        assert np.allclose(load_cloud(tmp_path / f"c{ext}"), pts, atol=1e-6), ext


# ----------------------------------------------------------------------------- bad input
def test_missing_file(tmp_path, capsys):
    assert_one_line_error(*run(["plan", tmp_path / "nope.ply"], capsys)[::2], "not found")


def test_empty_file(tmp_path, capsys):
    (tmp_path / "e.ply").write_bytes(b"")
    assert_one_line_error(*run(["plan", tmp_path / "e.ply"], capsys)[::2], "empty")


def test_unreadable_file(tmp_path, capsys):
    (tmp_path / "bad.ply").write_bytes(b"this is not a ply file\n\x00\x01")
    assert_one_line_error(*run(["plan", tmp_path / "bad.ply"], capsys)[::2], "not a PLY file")
    (tmp_path / "bad.npy").write_bytes(b"garbage")
    assert_one_line_error(*run(["plan", tmp_path / "bad.npy"], capsys)[::2], "cannot read")


def test_unknown_extension(tmp_path, capsys):
    (tmp_path / "c.stl").write_text("solid x")
    assert_one_line_error(*run(["plan", tmp_path / "c.stl"], capsys)[::2], "extension", ".stl")


def test_wrong_shape(tmp_path, capsys):
    np.save(tmp_path / "c.npy", np.zeros((100, 2)))
    assert_one_line_error(*run(["plan", tmp_path / "c.npy"], capsys)[::2], "(N, 3)", "(100, 2)")


def test_nan_points_too_few_remain(tmp_path, capsys):
    pts = revolving_body_cloud(n=200, seed=1)
    pts[5:] = np.nan
    np.save(tmp_path / "c.npy", pts)
    assert_one_line_error(*run(["plan", tmp_path / "c.npy"], capsys)[::2], "too few points",
                          "195 dropped")


def test_too_few_points(tmp_path, capsys):
    np.save(tmp_path / "c.npy", np.random.default_rng(0).random((4, 3)))
    assert_one_line_error(*run(["plan", tmp_path / "c.npy"], capsys)[::2], "too few points")


def test_collinear_points(tmp_path, capsys):
    t = np.linspace(0, 0.1, 200)
    np.save(tmp_path / "c.npy", np.c_[t, t, t])
    assert_one_line_error(*run(["plan", tmp_path / "c.npy"], capsys)[::2], "degenerate")


@pytest.mark.parametrize("u", ["0", "-0.05"])
def test_nonpositive_opening(body_file, capsys, u):
    assert_one_line_error(*run(["plan", body_file, "--max-opening", u], capsys)[::2], "max_opening")


def test_object_too_wide(tmp_path, capsys):
    v, f = box((0.2, 0.15, 0.12))
    np.save(tmp_path / "big.npy", sample_surface(v, f, 6000, seed=0))
    code, _, err = run(["plan", tmp_path / "big.npy", "--max-opening", 0.085], capsys)
    assert_one_line_error(code, err, "too wide", "0.085", "0.0765")
    width = float(err.split("smallest outline width is ")[1].split(" m")[0])
    assert 0.148 < width < 0.165          # the 0.15 m side, seen along the PCA normal


def test_a_cloud_in_millimetres_is_named_as_such(tmp_path, capsys):
    """The same box given in millimetres: as a scene no cluster forms (its points lie metres
    apart), as one object (--segmented) it is 150 m wide; both errors say what went wrong. In
    metres neither says anything of units."""
    v, f = box((0.2, 0.15, 0.12))
    pts = sample_surface(v, f, 6000, seed=0)
    np.save(tmp_path / "mm.npy", pts * 1000.0)
    code, _, err = run(["plan", tmp_path / "mm.npy", "--max-opening", 0.085], capsys)
    assert_one_line_error(code, err, "no cluster", "millimetres", "must be metres")
    code, _, err = run(["plan", tmp_path / "mm.npy", "--segmented", "--max-opening", 0.085],
                       capsys)
    assert_one_line_error(code, err, "too wide", "millimetres", "must be metres")
    np.save(tmp_path / "m.npy", pts)
    for extra in ([], ["--segmented"]):
        code, _, err = run(["plan", tmp_path / "m.npy", "--max-opening", 0.085, *extra], capsys)
        assert code == 2 and "too wide" in err and "millimetres" not in err


def test_console_script_runs_without_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pairgrasp", "plan", str(tmp_path / "x.xyz")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "not found" in r.stderr


def test_json_is_written_whole_or_not_at_all(tmp_path, monkeypatch):
    """A failure while writing (here: the final rename, as when the disk fills) leaves the earlier
    plan in place and no temporary file behind."""
    import os

    from pairgrasp.output.report import write_json

    out = tmp_path / "plan.json"
    write_json(out, {"a": 1})
    monkeypatch.setattr(os, "replace", lambda *a: (_ for _ in ()).throw(OSError(28, "No space left on device")))
    with pytest.raises(OSError):
        write_json(out, {"a": 2})
    assert json.loads(out.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]


@pytest.mark.parametrize("name,data,match", [
    ("cut.ply", b"ply\nformat ascii 1.0\ncomment", "no complete header"),
    ("info.ply", b"ply\nformat ascii 1.0\nobj_info", "no complete header"),
    ("count.pcd", b"FIELDS x y z\nCOUNT 1 \x11 0\nDATA\n-", "COUNT must be whole numbers"),
    ("short.ply", b"ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n"
                  b"property float z\nend_header\n0 0 0\n1 1 1\n", "truncated: its header declares 8"),
    ("huge.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 100000000\nproperty float x\n"
                 b"property float y\nproperty float z\nend_header\n" + bytes(48000), "more than the limit"),
])
def test_malformed_cloud_files_get_one_line_errors(tmp_path, capsys, name, data, match):
    """Files that crashed Open3D's readers (segfault) or were read as if whole: the header is
    checked first. Run in a subprocess, so that a crash fails the test, not the run."""
    import subprocess
    import sys

    path = tmp_path / name
    path.write_bytes(data)
    run = subprocess.run([sys.executable, "-m", "pairgrasp", "plan", str(path), "--quiet"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, (run.returncode, run.stderr)
    assert match in run.stderr and len(run.stderr.strip().splitlines()) == 1


def test_a_binary_ply_cut_in_half_is_refused(tmp_path):
    from pairgrasp.errors import CloudFileError
    from pairgrasp.perception.cloud_io import load_cloud

    whole = tmp_path / "whole.ply"
    save_cloud(whole, revolving_body_cloud(n=2000, seed=0))
    assert load_cloud(whole).shape == (2000, 3)
    half = tmp_path / "half.ply"
    half.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    with pytest.raises(CloudFileError, match="truncated"):
        load_cloud(half)


def test_outputs_are_checked_before_anything_is_written(tmp_path, capsys):
    cloud = tmp_path / "c.ply"
    save_cloud(cloud, revolving_body_cloud(n=3000, seed=2))
    js = tmp_path / "plan.json"
    code, _, err = run(["plan", cloud, "--json", js, "--plot", tmp_path / "p.xyzabc"], capsys)
    assert code == 2 and "--plot" in err and "must end in .png" in err and not js.exists()
    code, _, err = run(["plan", cloud, "--json", js, "--format", "graspnet", "--export",
                        tmp_path / "g.json"], capsys)
    assert code == 2 and "must end in .npy" in err and not js.exists()
    assert run(["plan", cloud, "--format", "graspnet", "--export", tmp_path / "g.NPY"], capsys)[0] == 0
    assert (tmp_path / "g.NPY").exists() and not (tmp_path / "g.NPY.npy").exists()


@pytest.mark.parametrize("content,match", [
    (b"", "cannot read"),
    (b"{\"schema\": \"pairgrasp.method.clutter/1\"}", "not a single-object benchmark report"),
])
def test_benchmark_against_a_bad_report_is_a_one_line_error(tmp_path, capsys, content, match):
    path = tmp_path / "benchmark.json"
    path.write_bytes(content)
    code, _, err = run(["benchmark", "--against", path, "--out", tmp_path / "out"], capsys)
    assert_one_line_error(code, err, match)


def test_benchmark_against_a_missing_report_is_a_one_line_error(tmp_path, capsys):
    code, _, err = run(["benchmark", "--against", tmp_path / "none.json"], capsys)
    assert_one_line_error(code, err, "none.json")


def test_benchmark_against_a_run_planned_with_another_hand_warns(tmp_path, capsys):
    pytest.importorskip("pybullet")
    code, _, _ = run(["benchmark", "--objects", "box", "--trials", "1", "--strategies", "hold",
                      "--out", tmp_path / "a"], capsys)
    stored = tmp_path / "a" / "benchmark.json"
    assert code == 0 and json.loads(stored.read_text())["gripper"]["name"] == "robotiq-2f85"
    code, _, err = run(["benchmark", "--against", stored, "--out", tmp_path / "b"], capsys)
    assert code == 0 and "another hand" not in err
    code, _, err = run(["benchmark", "--against", stored, "--gripper", "franka",
                        "--out", tmp_path / "c"], capsys)
    assert code == 0
    assert "was planned with another hand (name, max_opening, finger_length, finger_width" in err
