"""`pairgrasp batch`: every frame once, one JSON line each, failures recorded, resumable; local
worker processes and Ray give the same lines."""
import json

import numpy as np
import pytest

from pairgrasp.app.batch import BatchJob, find_frame, run_batch
from pairgrasp.app.cli import main
from pairgrasp.config import PlanParams
from pairgrasp.perception.camera import KINECT_V1, save_depth_png
from pairgrasp.perception.cloud_io import save_cloud
from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene
from pairgrasp.synthetic.shapes import box, revolving_body, revolving_body_cloud


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("dataset")
    for k, objects in enumerate([[box((0.04, 0.05, 0.10)), revolving_body(0.55)],
                                 [box((0.03, 0.07, 0.06))]]):
        scene, _ = tabletop_scene(objects, seed=k)
        T = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), 0.4 * k)
        folder = root / f"frame{k}"
        folder.mkdir()
        save_depth_png(folder / "depth.png", scene.render(T, KINECT_V1, seed=k), KINECT_V1)
        if k == 0:       # one JSON with both, or two files
            (folder / "camera.json").write_text(json.dumps({**KINECT_V1.to_dict(),
                                                            "T_world_camera": T.tolist()}))
        else:
            (folder / "intrinsics.json").write_text(json.dumps(KINECT_V1.to_dict()))
            np.save(folder / "extrinsic.npy", T)
    save_cloud(root / "body.ply", revolving_body_cloud(n=5000, seed=2, noise=0.0002))
    (root / "empty.ply").write_text("")
    (root / "no_depth").mkdir()
    return root


def _inputs(root):
    return [root / "frame0", root / "frame1", root / "body.ply", root / "empty.ply",
            root / "no_depth"]


def _lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_every_frame_once_with_failures_recorded_and_the_clis_grasps(dataset, tmp_path, capsys):
    out = tmp_path / "results.jsonl"
    assert main(["batch", *map(str, _inputs(dataset)), "--out", str(out), "--workers", "2"]) == 0
    assert "5 frames: 0 already" in capsys.readouterr().out
    lines = {d["source"]: d for d in _lines(out)}
    assert len(lines) == 5
    assert lines[str(dataset / "frame0")]["grasps"] and lines[str(dataset / "frame1")]["grasps"]
    assert lines[str(dataset / "frame1")]["frame"] == "world"     # extrinsic.npy was found
    assert lines[str(dataset / "body.ply")]["grasps"]
    assert "empty" in lines[str(dataset / "empty.ply")]["error"]
    assert "no depth image" in lines[str(dataset / "no_depth")]["error"]
    one = tmp_path / "one.json"
    assert main(["plan", str(dataset / "frame0" / "depth.png"), "--intrinsics",
                 str(dataset / "frame0" / "camera.json"), "--extrinsic",
                 str(dataset / "frame0" / "camera.json"), "--json", str(one), "--quiet"]) == 0
    cli = json.loads(one.read_text())["grasps"]
    got = lines[str(dataset / "frame0")]["grasps"]
    assert [g["pose"] for g in got] == [g["pose"] for g in cli]


def test_a_second_run_skips_what_is_done_and_mends_a_cut_last_line(dataset, tmp_path):
    out = tmp_path / "results.jsonl"
    frames = [find_frame(str(p)) for p in _inputs(dataset)]
    job = BatchJob(PlanParams())
    first = run_batch(frames[:3], out, job, progress=False)
    assert first["planned"] == 3 and first["skipped"] == 0
    again = run_batch(frames[:3], out, job, progress=False)
    assert again["planned"] == 0 and again["skipped"] == 3 and len(_lines(out)) == 3
    text = out.read_text()
    out.write_text(text[:text.rstrip("\n").rfind("\n") + 1] + text.rstrip("\n").rsplit("\n", 1)[1][:40])
    mended = run_batch(frames, out, job, progress=False)       # the cut frame and two new ones
    assert mended["planned"] == 3 and mended["skipped"] == 2
    assert sorted(d["source"] for d in _lines(out)) == sorted(f.source for f in frames)


def test_retry_errors_plans_the_failed_frames_again_and_replaces_their_lines(dataset, tmp_path,
                                                                            capsys):
    """A frame that failed (its depth image missing) is done for a plain re-run; once its cause
    is fixed, --retry-errors plans it again, its error line replaced, the others skipped."""
    import shutil

    frame = tmp_path / "late"
    frame.mkdir()
    for name in ("intrinsics.json", "extrinsic.npy"):
        shutil.copy(dataset / "frame1" / name, frame / name)
    out = tmp_path / "results.jsonl"
    args = ["batch", str(dataset / "frame0"), str(frame), "--out", str(out)]
    assert main(args) == 0
    assert "no depth image" in {d["source"]: d for d in _lines(out)}[str(frame)]["error"]
    shutil.copy(dataset / "frame1" / "depth.png", frame / "depth.png")      # the cause fixed
    capsys.readouterr()
    assert main(args) == 0
    assert "2 already in" in capsys.readouterr().out
    assert main(args + ["--retry-errors"]) == 0
    said = capsys.readouterr().out
    assert "1 already in" in said and "1 planned" in said
    lines = _lines(out)
    assert sorted(d["source"] for d in lines) == sorted([str(dataset / "frame0"), str(frame)])
    late = {d["source"]: d for d in lines}[str(frame)]
    assert "error" not in late and late["grasps"]


def test_ray_gives_the_same_lines_as_local_processes(dataset, tmp_path):
    ray = pytest.importorskip("ray")
    frames = [find_frame(str(p)) for p in _inputs(dataset)[:3]]
    job = BatchJob(PlanParams())
    local, remote = tmp_path / "local.jsonl", tmp_path / "ray.jsonl"
    run_batch(frames, local, job, workers=2, progress=False)
    try:
        counts = run_batch(frames, remote, job, ray="", progress=False)
    finally:
        ray.shutdown()
    assert counts["planned"] == 3

    def grasps(path):
        return {d["source"]: [g["pose"] for g in d["grasps"]] for d in _lines(path)}

    assert grasps(local) == grasps(remote)


def test_a_batch_where_no_frame_has_a_grasp_exits_2_with_one_line(dataset, tmp_path, capsys):
    out = tmp_path / "bad.jsonl"
    code = main(["batch", str(dataset / "empty.ply"), str(dataset / "no_depth"), "--out", str(out),
                 "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "no frame of the 2 planned has a grasp" in err[0]
    assert len(_lines(out)) == 2
    assert main(["batch", str(dataset / "body.ply"), "--out", str(tmp_path), "--quiet"]) == 2
    assert "must end in .jsonl" in capsys.readouterr().err


def test_a_frame_folder_with_a_second_camera_is_planned_as_plan_view(dataset, tmp_path):
    """depth_2.png with camera_2.json (or intrinsics_2.json and extrinsic_2.npy) beside a frame's
    own: the line is the document of plan --view; a second image without its camera is the
    frame's error."""
    import shutil

    scene, _ = tabletop_scene([box((0.04, 0.05, 0.10)), revolving_body(0.55)], seed=0)
    T2 = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), np.pi)
    two, split, bad = tmp_path / "two", tmp_path / "split", tmp_path / "bad"
    for folder in (two, split, bad):
        shutil.copytree(dataset / "frame0", folder)
        save_depth_png(folder / "depth_2.png", scene.render(T2, KINECT_V1, seed=9), KINECT_V1)
    (two / "camera_2.json").write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": T2.tolist()}))
    (split / "intrinsics_2.json").write_text(json.dumps(KINECT_V1.to_dict()))
    np.save(split / "extrinsic_2.npy", T2)
    (bad / "intrinsics_2.json").write_text(json.dumps(KINECT_V1.to_dict()))
    out = tmp_path / "results.jsonl"
    assert main(["batch", str(two), str(split), str(bad), "--out", str(out)]) == 0
    lines = {d["source"]: d for d in _lines(out)}
    cli = tmp_path / "cli.json"
    cam, cam2 = str(two / "camera.json"), str(two / "camera_2.json")
    assert main(["plan", str(two / "depth.png"), "--intrinsics", cam, "--extrinsic", cam,
                 "--view", str(two / "depth_2.png"), cam2, cam2, "--json", str(cli), "--quiet"]) == 0
    want = [g["pose"] for g in json.loads(cli.read_text())["grasps"]]
    assert want and [g["pose"] for g in lines[str(two)]["grasps"]] == want
    assert [g["pose"] for g in lines[str(split)]["grasps"]] == want
    assert lines[str(two)]["scene"]["camera"]["views"] == 2
    assert "depth_2.png has no camera_2.json" in lines[str(bad)]["error"]


def test_an_out_that_is_no_plan_lines_is_refused_and_a_rerun_with_other_parameters_told(
        dataset, tmp_path, capsys):
    noise = tmp_path / "noise.jsonl"
    noise.write_bytes(np.random.default_rng(0).bytes(3000))
    before = noise.read_bytes()
    assert main(["batch", str(dataset / "body.ply"), "--out", str(noise), "--quiet"]) == 2
    assert "is not pairgrasp's JSON Lines" in capsys.readouterr().err
    assert noise.read_bytes() == before                      # neither cut nor appended to
    other = tmp_path / "other.jsonl"
    other.write_text('{"a": 1}\n')
    assert main(["batch", str(dataset / "body.ply"), "--out", str(other), "--quiet"]) == 2
    assert "line 1 is no plan document" in capsys.readouterr().err
    out = tmp_path / "re.jsonl"
    args = ["batch", str(dataset / "body.ply"), str(dataset / "frame1"), "--out", str(out)]
    assert main(args + ["--quiet"]) == 0
    first = _lines(out)
    assert main(args + ["--max-opening", "0.05"]) == 0
    captured = capsys.readouterr()
    assert "2 already in" in captured.out and "2 of the frames already in" in captured.err
    assert _lines(out) == first
    assert main(args + ["--max-opening", "0.05", "--force", "--quiet"]) == 0
    lines = _lines(out)
    assert len(lines) == 2 and all(d["gripper"]["max_opening"] == 0.05 for d in lines)
    assert len({d["batch_params"] for d in lines + first}) == 2
    assert main(args + ["--max-opening", "0.05"]) == 0
    assert "frames already in" not in capsys.readouterr().err
