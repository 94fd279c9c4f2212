"""Hostile input (issue 16): the committed regression corpus (tests/fixtures/hostile, written by
its make_corpus.py) and property-based fuzzing of every loader and of the planner's parameters.

Native readers may crash the process, so the corpus and the loader fuzzing run in a child
process: a segfault fails the test instead of the run.
"""
import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

FUZZ_EXAMPLES = 3000       # mutated files per run (derandomized: the same ones every run)
CORPUS = Path(__file__).resolve().parent / "fixtures" / "hostile"

RUNNER = textwrap.dedent('''
    import contextlib, io, json, sys
    from pairgrasp.app.cli import main
    out = []
    for case in json.load(open("cases.json")):
        argv = [case["file"] if a == "FILE" else a for a in case["argv"]]
        err = io.StringIO()
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
        except BaseException as exc:
            rc, err = "raised", io.StringIO(f"{type(exc).__name__}: {exc}")
        out.append({"file": case["file"], "rc": rc, "stderr": err.getvalue()})
    print(json.dumps(out))
''')


def _workdir(tmp_path):
    from pairgrasp.perception.camera import KINECT_V1
    from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene
    from pairgrasp.synthetic.shapes import box

    for f in CORPUS.iterdir():
        if f.is_dir():
            if f.name != "__pycache__":
                shutil.copytree(f, tmp_path / f.name)
        elif f.name != "make_corpus.py":
            shutil.copy(f, tmp_path / f.name)
    rng = np.random.default_rng(0)
    np.save(tmp_path / "demo-cloud.npy", rng.random((800, 3)) * [0.04, 0.03, 0.06])
    scene, _ = tabletop_scene([box((0.05, 0.04, 0.08))], seed=0)
    T = camera_on_sphere([0, 0, 0.04], 0.6, np.radians(50), 0.3)
    np.save(tmp_path / "demo-depth.npy", scene.render(T, KINECT_V1, seed=0))
    return tmp_path


def test_the_regression_corpus_gives_one_line_errors(tmp_path):
    cases = json.loads((CORPUS / "cases.json").read_text())
    work = _workdir(tmp_path)
    run = subprocess.run([sys.executable, "-c", RUNNER], cwd=work, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, f"the corpus run crashed (exit {run.returncode}): {run.stderr[-2000:]}"
    results = {r["file"]: r for r in json.loads(run.stdout.splitlines()[-1])}
    bad = []
    for case in cases:
        r = results[case["file"]]
        lines = r["stderr"].strip().splitlines()
        if r["rc"] != 2 or len(lines) != 1 or not lines[0].startswith("pairgrasp: error: ") \
                or case["error"] not in lines[0]:
            bad.append(f"{case['file']}: exit {r['rc']}, stderr {r['stderr'].strip()[:300]!r}, "
                       f"expected {case['error']!r}")
    assert not bad, "\n".join(bad)
    # nothing written by the failed commands (view's out.html, plan's default outputs)
    assert not list(work.glob("*.html")) and not list(work.glob(".*.tmp"))
    assert len(cases) >= 35


FUZZ = textwrap.dedent('''
    import json, os, sys
    from hypothesis import given, settings, strategies as st, HealthCheck
    from pairgrasp.errors import PairgraspError
    from pairgrasp.perception.cloud_io import load_cloud
    from pairgrasp.perception.camera import load_depth, load_intrinsics, KINECT_V1
    from pairgrasp.config import load_params

    SEEDS = {
        ".ply": open("seed.ply", "rb").read(), ".pcd": open("seed.pcd", "rb").read(),
        ".xyz": b"0 0 0\\n0.01 0 0\\n0 0.01 0\\n", ".npy": open("seed.npy", "rb").read(),
        ".png": open("seed.png", "rb").read(),
        ".json": json.dumps(KINECT_V1.to_dict()).encode(), ".toml": b"[gripper]\\nmax_opening = 0.08\\n",
    }
    bad = []

    def load(suffix, data):
        path = "case" + suffix
        with open(path, "wb") as fh:
            fh.write(data)
        with open("last_case", "wb") as fh:          # what a crash was reading
            fh.write(suffix.encode() + b"\\n" + data)
        try:
            if suffix == ".png":
                load_depth(path, KINECT_V1)
            elif suffix == ".json":
                load_intrinsics(path)
            elif suffix == ".toml":
                load_params(path)
            else:
                load_cloud(path)
        except PairgraspError as exc:
            if "\\n" in str(exc):
                bad.append(f"{suffix}: a message of several lines: {str(exc)[:200]!r}")
        except Exception as exc:
            bad.append(f"{suffix}: {type(exc).__name__}: {exc}"[:300])

    @st.composite
    def mutated(draw):
        suffix = draw(st.sampled_from(sorted(SEEDS)))
        data = bytearray(SEEDS[suffix])
        for _ in range(draw(st.integers(1, 6))):
            how = draw(st.sampled_from(["flip", "cut", "insert", "random"]))
            k = draw(st.integers(0, max(0, len(data) - 1)))
            if how == "flip" and data:
                data[k] = draw(st.integers(0, 255))
            elif how == "cut":
                data = data[:k]
            elif how == "insert":
                data[k:k] = draw(st.binary(max_size=16))
            else:
                data = bytearray(draw(st.binary(max_size=200)))
        return suffix, bytes(data)

    @settings(max_examples=int(sys.argv[1]), deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(mutated())
    def fuzz(case):
        load(*case)

    fuzz()
    print(json.dumps(bad))
''')


def test_fuzzed_files_never_crash_a_loader(tmp_path):
    """Random and mutated bytes of every input format (PLY, PCD, XYZ, NPY, depth PNG,
    intrinsics JSON, TOML): each loader either reads them or raises a one-line PairgraspError."""
    import hypothesis  # noqa: F401  (the child process uses it: fail here when it is missing)

    from pairgrasp.perception.camera import KINECT_V1, save_depth_png
    from pairgrasp.perception.cloud_io import save_cloud

    pts = np.random.default_rng(1).random((40, 3)) * 0.05
    save_cloud(tmp_path / "seed.ply", pts)
    save_cloud(tmp_path / "seed.pcd", pts)
    np.save(tmp_path / "seed.npy", pts)
    depth = np.full((KINECT_V1.height, KINECT_V1.width), 0.7)
    save_depth_png(tmp_path / "seed.png", depth, KINECT_V1)
    run = subprocess.run([sys.executable, "-c", FUZZ, str(FUZZ_EXAMPLES)], cwd=tmp_path, capture_output=True,
                         text=True, timeout=900)
    last = (tmp_path / "last_case").read_bytes()[:300] if (tmp_path / "last_case").exists() else b""
    assert run.returncode == 0, f"a loader crashed (exit {run.returncode}) on {last!r}: {run.stderr[-1500:]}"
    bad = json.loads(run.stdout.splitlines()[-1])
    assert not bad, "\n".join(bad[:20])


def test_random_parameters_plan_or_say_why():
    """plan and plan_scene with random values of every declared parameter inside its range: a
    GraspSet or a PairgraspError, nothing else."""
    import hypothesis
    from hypothesis import given, settings, strategies as st

    from pairgrasp.config import GROUPS, PlanParams, declared
    from pairgrasp.errors import PairgraspError
    from pairgrasp.method.planner import plan
    from pairgrasp.synthetic.shapes import box
    from pairgrasp._common import sample_surface

    v, f = box((0.04, 0.03, 0.06))
    cloud = sample_surface(v, f, 1500, seed=0)
    fields = [(g, name, md) for g, name, md in declared()
              if md["kind"] in ("float", "int", "bool") and g in ("gripper", "boundary", "normals",
                                                                  "scoring", "collision")]

    def value(md):
        lo = md["low"] if md["low"] is not None else -10.0
        hi = md["high"] if md["high"] is not None else 10.0
        if md["kind"] == "bool":
            return st.booleans()
        if md["kind"] == "int":
            return st.integers(int(np.ceil(lo)), int(min(hi, lo + 200)))
        return st.floats(lo, min(hi, lo + 2.0), allow_nan=False)

    @settings(max_examples=60, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(hypothesis.HealthCheck))
    @given(st.data())
    def check(data):
        g, name, md = data.draw(st.sampled_from(fields))
        try:
            params = PlanParams().replace(**{g: {name: data.draw(value(md))}})
        except PairgraspError:
            return                                   # an open end of a range, or a cross-check
        try:
            r = plan(cloud, params=params)
            assert len(r.grasps) >= 1
        except PairgraspError:
            pass

    check()
    assert GROUPS


def test_random_scene_parameters_plan_or_say_why():
    """plan_scene on a depth frame with random values of the scene group's parameters."""
    import hypothesis
    from hypothesis import given, settings, strategies as st

    from pairgrasp.config import PlanParams, declared
    from pairgrasp.errors import PairgraspError
    from pairgrasp.perception.camera import KINECT_V1
    from pairgrasp.method.scene import plan_scene, scene_from_depth
    from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene
    from pairgrasp.synthetic.shapes import box

    scene, _ = tabletop_scene([box((0.05, 0.04, 0.08)), box((0.03, 0.06, 0.05))], seed=0)
    T = camera_on_sphere([0, 0, 0.04], 0.6, np.radians(50), 0.3)
    frame = scene_from_depth(scene.render(T, KINECT_V1, seed=0), KINECT_V1, T)
    fields = [(name, md) for g, name, md in declared() if g == "scene"
              and md["kind"] in ("float", "int", "bool", "str")]

    def value(md):
        if md["choices"]:
            return st.sampled_from(md["choices"])
        if md["kind"] == "bool":
            return st.booleans()
        lo = md["low"] if md["low"] is not None else 0.0
        hi = md["high"] if md["high"] is not None else 10.0
        if md["kind"] == "int":
            return st.integers(int(np.ceil(lo)), int(min(hi, lo + 500)))
        if md["kind"] == "str":
            return st.text(max_size=8)
        return st.floats(lo, min(hi, lo + 0.05), allow_nan=False)

    @settings(max_examples=25, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(hypothesis.HealthCheck))
    @given(st.data())
    def check(data):
        name, md = data.draw(st.sampled_from(fields))
        try:
            params = PlanParams().replace(scene={name: data.draw(value(md))})
        except PairgraspError:
            return
        try:
            sp = plan_scene(frame, params)
            assert len(sp.grasps) >= 1
        except PairgraspError:
            pass

    check()


def test_a_cloud_far_from_the_origin_plans_like_one_at_it():
    """Within the accepted range (1e4 m) the normals and the ranking do not depend on where the
    frame's origin is (points are centred before PCA and normals)."""
    import pairgrasp
    from pairgrasp.synthetic.shapes import revolving_body_cloud

    pts = revolving_body_cloud(n=5000, seed=3, noise=0.0002)
    p = pairgrasp.PlanParams().replace(collision={"enabled": False})
    vp = np.array([0.5, 0.5, -0.5])
    off = np.array([5000.0, -3000.0, 2000.0])
    a = pairgrasp.plan(pts, params=p, viewpoint=vp)
    b = pairgrasp.plan(pts + off, params=p, viewpoint=vp + off)
    assert (a.grasps.indices == b.grasps.indices).all()
    assert np.allclose(a.grasps.scores, b.grasps.scores, atol=1e-6)
    assert np.allclose(a.boundary_normals, b.boundary_normals, atol=1e-6)


@pytest.mark.parametrize("segmented", [False, True])
def test_a_cloud_with_a_few_nonfinite_rows_plans_as_the_cloud_without_them(tmp_path, segmented):
    """Issue 34: every 50th row inf (and one coordinate NaN) crashed the scene ranking's k-d
    tree; the rows are dropped where the points enter and the grasps are those of the rest."""
    from pairgrasp.app.cli import main
    from pairgrasp.synthetic.shapes import revolving_body_cloud

    clean = revolving_body_cloud(3000, seed=0)
    bad = clean.copy()
    bad[::50] = np.inf
    bad[7, 1] = np.nan
    keep = np.isfinite(bad).all(axis=1)
    docs = []
    for name, pts in (("bad", bad), ("clean", clean[keep])):
        np.save(tmp_path / f"{name}.npy", pts)
        out = tmp_path / f"{name}.json"
        argv = ["plan", str(tmp_path / f"{name}.npy"), "--quiet", "--json", str(out)]
        assert main(argv + (["--segmented"] if segmented else [])) == 0
        docs.append(json.loads(out.read_text()))
    assert [g["pose"] for g in docs[0]["grasps"]] == [g["pose"] for g in docs[1]["grasps"]]
    valid = {s["stage"]: s["points"] for s in docs[0]["diagnostics"]["stages"]}
    assert valid["input"] - valid["valid"] == int((~keep).sum())


def test_no_collision_on_an_object_cloud_is_the_papers_pair_count(tmp_path):
    """`plan object.npy --no-collision`: every boundary pair no wider than 0.9 u is a candidate
    (eqs. 1-2), none dropped for being narrower than a voxel grid the cloud never went through."""
    import json

    from scipy.spatial.distance import pdist

    from pairgrasp.app.cli import main
    from pairgrasp.synthetic.shapes import revolving_body_cloud

    cloud = tmp_path / "body.npy"
    np.save(cloud, revolving_body_cloud(n=5000, seed=1))
    out = tmp_path / "plan.json"
    assert main(["plan", str(cloud), "--max-opening", "0.085", "--strategy", "combined",
                 "--no-collision", "--include-boundary", "--quiet", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    widths = pdist(np.array(doc["boundary"]["points"]))
    assert doc["candidates"]["count"] == int(np.count_nonzero(widths <= 0.9 * 0.085))
    assert np.count_nonzero(widths < 0.006) > 0      # (so the test tells the two apart)


@pytest.mark.parametrize("outputs", [["--plot", "{depth}"], ["--json", "{camera}"],
                                     ["--format", "poses", "--export", "{depth}.npy"],
                                     ["--json", "{out}", "--format", "poses", "--export", "{out}"]])
def test_a_plan_never_writes_over_its_own_inputs_or_one_output_over_another(tmp_path, outputs,
                                                                          capsys):
    import shutil

    from pairgrasp.app.cli import main

    fixtures = Path(__file__).resolve().parent / "fixtures"
    depth, camera = tmp_path / "depth.png", tmp_path / "camera.json"
    shutil.copy(fixtures / "frame.png", depth)
    shutil.copy(fixtures / "frame_camera.json", camera)
    np.save(tmp_path / "depth.png.npy", np.zeros((3, 3)))       # an input named like an output
    before = {p: p.read_bytes() for p in (depth, camera)}
    names = {"depth": str(depth), "camera": str(camera), "out": str(tmp_path / "same.json")}
    args = [a.format(**names) for a in outputs]
    src = str(tmp_path / "depth.png.npy") if "{depth}.npy" in outputs else str(depth)
    argv = ["plan", src] + ([] if src.endswith(".npy") else ["--intrinsics", str(camera),
                                                             "--extrinsic", str(camera)])
    assert main(argv + args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and ("overwrite" in err or "two outputs" in err)
    assert all(p.read_bytes() == b for p, b in before.items())
    assert not (tmp_path / "same.json").exists()


def test_a_scene_cloud_without_a_viewpoint_is_told_to_give_one(tmp_path, capsys):
    """A table of 20,000 points with a box on it, no --viewpoint: taken as one object and too
    wide, the error says the cloud looks like a scene and names --viewpoint; with it, planned."""
    from pairgrasp.app.cli import main

    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(-0.3, 0.3, 20000), rng.uniform(-0.3, 0.3, 20000),
                             rng.normal(0.0, 0.0005, 20000)])
    x, y, z = np.meshgrid(np.linspace(-0.02, 0.02, 15), np.linspace(-0.03, 0.03, 20),
                          np.linspace(0.0, 0.08, 30))
    cloud = tmp_path / "scene.npy"
    np.save(cloud, np.concatenate([table, np.column_stack([x.ravel(), y.ravel(), z.ravel()])]))
    assert main(["plan", str(cloud), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "too wide" in err and "give --viewpoint" in err
    assert main(["plan", str(cloud), "--viewpoint", "0,0,0.6", "--quiet"]) == 0
    # --plane required without a viewpoint: the error says the viewpoint decides what is above
    assert main(["plan", str(cloud), "--plane", "required", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the viewpoint decides which side" in err


def test_an_output_onto_a_folder_is_refused_naming_it(tmp_path, capsys):
    from pairgrasp.app.cli import main

    cloud = tmp_path / "c.npy"
    np.save(cloud, np.random.default_rng(0).random((800, 3)) * [0.04, 0.03, 0.06])
    (tmp_path / "d.json").mkdir()
    assert main(["plan", str(cloud), "--json", str(tmp_path / "d.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "it is a folder" in err and ".tmp" not in err


def test_an_xyz_line_that_is_not_three_numbers_is_named(tmp_path, capsys):
    """Open3D skips an .xyz line it cannot parse without a word: a header row or a short line
    is named with its number; blank lines, comments, CRLF endings and nan rows are fine."""
    from pairgrasp.app.cli import main
    from pairgrasp.perception.cloud_io import load_cloud

    pts = np.random.default_rng(0).random((300, 3)) * [0.04, 0.03, 0.06]
    rows = [" ".join(f"{v:.6f}" for v in p) for p in pts]
    good = tmp_path / "good.xyz"
    good.write_text("# x y z, metres\r\n" + "\r\n".join(rows[:100]) + "\r\n\r\nnan nan nan\r\n"
                    + "\r\n".join(rows[100:]) + "\r\n")
    assert load_cloud(good).shape == (301, 3)
    for name, text, line in (("header.xyz", "x y z\n" + "\n".join(rows), 1),
                             ("short.xyz", "\n".join(rows[:5] + ["0.01 0.02"] + rows[5:]), 6)):
        (tmp_path / name).write_text(text)
        assert main(["plan", str(tmp_path / name), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"line {line} is not 'x y z'" in err, err


def _write_cloud(path: Path, pts: np.ndarray) -> None:
    """``pts`` written as the file's ending says, non-finite values as they are (binary PLY and
    PCD float32 hold NaN and inf as a sensor writes them; .xyz as text)."""
    suffix = path.suffix
    if suffix == ".npy":
        np.save(path, pts)
    elif suffix == ".xyz":
        np.savetxt(path, pts, fmt="%.9g")
    elif suffix == ".ply":
        path.write_bytes(f"ply\nformat binary_little_endian 1.0\nelement vertex {len(pts)}\n"
                         "property float x\nproperty float y\nproperty float z\nend_header\n"
                         .encode() + pts.astype("<f4").tobytes())
    else:
        path.write_bytes(f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
                         f"COUNT 1 1 1\nWIDTH {len(pts)}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
                         f"POINTS {len(pts)}\nDATA binary\n".encode() + pts.astype("<f4").tobytes())


def _same_document(a: dict, b: dict) -> None:
    """Two plan documents equal but for what the dropped rows change: the input counts, the
    source and the timings."""
    def strip(doc):
        doc = json.loads(json.dumps(doc))
        doc.pop("source", None)
        doc["scene"].pop("timing_ms", None)
        doc.pop("timing_ms", None)
        for key in ("n_input_points", "n_nonfinite_dropped", "stages"):
            doc["diagnostics"].pop(key, None)
        return doc
    assert strip(a) == strip(b)


@pytest.mark.parametrize("kind", ["npy", "ply", "pcd", "xyz", "api-scene", "depth"])
def test_nonfinite_rows_or_pixels_inserted_anywhere_change_nothing_but_the_count(tmp_path, kind):
    """Metamorphic (issue 34): for an object cloud as .npy, .ply, .pcd or .xyz through the CLI,
    a scene cloud through the Python API, and a depth image as .npy, NaN / inf rows inserted at
    random places (or the pixels without a reading written as NaN, inf, 0 or negative) give the
    same grasps and the same JSON apart from the dropped count."""
    from hypothesis import HealthCheck, given, settings, strategies as st

    import pairgrasp
    from pairgrasp.app.cli import main
    from pairgrasp.output.report import scene_document
    from pairgrasp.perception.camera import KINECT_V1
    from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene
    from pairgrasp.synthetic.shapes import box, revolving_body_cloud

    obj = revolving_body_cloud(1500, seed=5).astype(np.float32).astype(np.float64)
    scene, _ = tabletop_scene([box((0.04, 0.05, 0.09))], seed=2)
    T = camera_on_sphere([0, 0, 0.04], 0.6, np.radians(55), 0.4)
    depth = scene.render(T, KINECT_V1, seed=2)
    np.save(tmp_path / "depth.npy", depth)
    (tmp_path / "kinect.json").write_text(json.dumps(KINECT_V1.to_dict()))
    np.save(tmp_path / "T.npy", T)
    scene_pts = pairgrasp.scene_from_depth(depth, KINECT_V1, T).points
    params = pairgrasp.PlanParams()
    reference = {}

    def plan_cli(path, extra=()):
        out = path.with_suffix(".json")
        assert main(["plan", str(path), "--quiet", "--json", str(out), *extra]) == 0
        return json.loads(out.read_text())

    bad_values = st.sampled_from([np.nan, np.inf, -np.inf])
    nonfinite = st.lists(st.tuples(st.floats(0, 1), st.integers(0, 3), bad_values), min_size=1,
                         max_size=12)

    def spoiled(pts, spec):
        rows = pts.copy()
        for where, col, value in spec:       # col 3: the whole row
            row = np.full(3, value) if col == 3 else np.array([0.01, 0.02, 0.03])
            if col < 3:
                row[col] = value
            rows = np.insert(rows, int(where * len(rows)), row, axis=0)
        return rows

    @settings(max_examples=8, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(nonfinite, st.sampled_from([np.nan, np.inf, 0.0, -1.0]))
    def check(spec, no_reading):
        if kind == "depth":
            if kind not in reference:
                reference[kind] = plan_cli(tmp_path / "depth.npy",
                                           ["--intrinsics", str(tmp_path / "kinect.json"),
                                            "--extrinsic", str(tmp_path / "T.npy")])
            d = depth.copy()
            d[~np.isfinite(depth)] = no_reading
            np.save(tmp_path / "depth_b.npy", d)
            doc = plan_cli(tmp_path / "depth_b.npy", ["--intrinsics", str(tmp_path / "kinect.json"),
                                                     "--extrinsic", str(tmp_path / "T.npy")])
        elif kind == "api-scene":
            if kind not in reference:
                reference[kind] = scene_document(pairgrasp.plan_scene(
                    pairgrasp.scene_from_cloud(scene_pts, viewpoint=T[:3, 3]), params))
            sp = pairgrasp.plan_scene(pairgrasp.scene_from_cloud(spoiled(scene_pts, spec),
                                                                 viewpoint=T[:3, 3]), params)
            doc = scene_document(sp)
        else:
            if kind not in reference:
                _write_cloud(tmp_path / f"clean.{kind}", obj)
                reference[kind] = plan_cli(tmp_path / f"clean.{kind}")
            _write_cloud(tmp_path / f"spoiled.{kind}", spoiled(obj, spec))
            doc = plan_cli(tmp_path / f"spoiled.{kind}")
        assert doc["grasps"], kind
        _same_document(reference[kind], doc)
        seen.append(spec)

    seen = []
    check()
    assert len(seen) >= 4
