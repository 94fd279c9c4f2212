"""Frames from files to plan documents: one at a time (``plan_file``: the CLI's ``plan``, the
service's ``POST /plan``), or a whole dataset (``run_batch``: ``pairgrasp batch``).

A batch plans every frame once and appends one JSON line per frame to its output (JSON Lines:
the ``pairgrasp.plan/1`` document with ``source``, or ``{"source", "error", "grasps": []}`` for a
frame that failed), flushed line by line: run it again with the same output and the frames
already there are skipped (resumable). Frames are spread over local worker processes
(``workers``) or a Ray cluster (``ray``: parallel.py).

A frame is a cloud file, a depth image (with the batch's ``--intrinsics`` and ``--extrinsic``),
or a folder holding a depth image and its camera files, and perhaps more cameras' (``find_frame``).
"""
from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import PlanParams
from ..errors import CameraError, InvalidParameter, PairgraspError
from ..perception.camera import distortion_warning

DEPTH_NAMES = ("depth.png", "depth.npy")
INTRINSICS_NAMES = ("intrinsics.json", "intrinsics.yaml", "intrinsics.yml", "camera_info.yaml",
                    "camera.json")
EXTRINSIC_NAMES = ("extrinsic.json", "extrinsic.npy", "extrinsic.txt", "T_world_camera.npy")
MAX_VIEWS = 8          # cameras per frame folder: depth.png, then depth_2.png .. depth_8.png


@dataclass(frozen=True)
class Frame:
    """One input: ``path`` (a cloud or a depth image), its camera files (or None), and ``source``
    (what the output line names: the folder or the file); ``views``: the depth images of more
    calibrated cameras of the same scene, each with its intrinsics and extrinsic file."""

    source: str
    path: str
    intrinsics: str | None = None
    extrinsic: str | None = None
    error: str | None = None          # why the input is no frame (recorded as its line)
    views: tuple = ()                 # more cameras: (depth, intrinsics, extrinsic) file names
    depth_unit: float | None = None   # metres per depth unit, overriding the intrinsics file's
    depth_scale: float | None = None  # or depth units per metre
    bag: object = None                # a ROS bag's frame (perception/ros_bag.BagFrame): path is the bag


def plan_file(frame: Frame, params: PlanParams, *, segmented: bool = False,
              all_objects: bool = False, models=None, viewpoint=None, strict: bool = False):
    """Load one frame and plan on it: (scene, ScenePlan). A cloud in its own frame has the sensor
    at params.viewpoint (or ``viewpoint``); in the world frame, what the support plane says about
    the extrinsic, and with more cameras whether they agree on the table, is a warning in
    ScenePlan.warnings (an error with ``strict``)."""
    from ..perception.camera import extrinsic_warnings
    from ..perception.scene_input import agreeing_views, fuse_views, load_scene
    from ..method.scene import plan_scene

    depth_unit, depth_scale = frame.depth_unit, frame.depth_scale
    t0 = time.perf_counter()
    if frame.bag is not None:
        scene = frame.bag.scene()
    else:
        scene = load_scene(frame.path, intrinsics=frame.intrinsics, extrinsic=frame.extrinsic,
                           viewpoint=viewpoint, max_points=params.scene.max_points,
                           depth_unit=depth_unit, depth_scale=depth_scale)
    if frame.views:
        scene = fuse_views([_main_view(scene, frame)] + [
            _view(load_scene(depth, intrinsics=intr, extrinsic=ext, depth_unit=depth_unit,
                             depth_scale=depth_scale), depth)
            for depth, intr, ext in frame.views])
    if scene.frame == "cloud":
        scene = dataclasses.replace(scene, camera_position=np.asarray(params.viewpoint, dtype=float))
    sc = params.scene
    scene, left_out = agreeing_views(scene, distance=sc.plane_distance,
                                     iterations=sc.plane_iterations, seed=sc.seed)
    if left_out and strict:
        raise CameraError(left_out[0].removesuffix("; planned without it"))
    load_ms = 1000.0 * (time.perf_counter() - t0)
    sp = plan_scene(scene, params, segmented=segmented, all_objects=all_objects, models=models)
    sp.timing_ms["load"] = load_ms
    warnings = [w for w in {distortion_warning(v.intrinsics): None
                            for v in (scene.views or (scene,)) if v.intrinsics is not None} if w]
    warnings += list(frame.bag.warnings) if frame.bag is not None else []
    warnings += left_out
    if scene.frame == "world":
        warnings += extrinsic_warnings(sp.plane)
        warnings += [w for w in (_no_table_warning(sp),) if w]
    for warning in warnings:
        if strict:
            raise CameraError(warning)
        sp.warnings.append(warning)
    return scene, sp


LOW_APPROACH = np.radians(45.0)   # a grasp this far off straight down, with no table known


def _no_table_warning(sp) -> str:
    """A warning when no support plane is known (``--no-plane``, a workspace that crops the
    table out) and the best grasp comes from low: nothing kept it off the table ("" else)."""
    if (sp.plane is not None and sp.plane.support) or not len(sp.grasps):
        return ""
    down = float(np.degrees(np.arccos(np.clip(-sp.grasps.approach_axes[0][2], -1.0, 1.0))))
    if np.radians(down) <= LOW_APPROACH:
        return ""
    return (f"no support plane is known (--no-plane, or a workspace that crops the table out), "
            f"so the table is no obstacle, and grasps[0] approaches {down:.0f} degrees off "
            "straight down: check that it clears the table, or let the plane be found")


def _main_view(scene, frame: Frame):
    """The first of several views: a depth image with its camera's pose."""
    if scene.depth is None:
        raise InvalidParameter(f"more cameras (--view) go with a depth image; {frame.path} is a cloud")
    if scene.frame != "world":
        raise InvalidParameter(f"{frame.path} needs --extrinsic: with more cameras (--view) every "
                               "camera's T_world_camera is needed, in one world frame")
    return scene


def _view(scene, path: str):
    """One more camera's view: a depth image with its camera's pose."""
    if scene.depth is None:
        raise InvalidParameter(f"--view {path}: not a depth image (a 16-bit .png or a 2-D .npy)")
    return scene


def plan_document(scene, sp, *, source: str, include_boundary: bool = False,
                  all_objects: bool = False) -> dict:
    """The plan document of one frame, with what its camera files were."""
    from ..output.report import scene_document

    doc = scene_document(sp, include_boundary=include_boundary, source=source,
                         all_objects=all_objects)
    doc["scene"]["camera"] = scene.camera
    return doc


def error_document(source: str, exc: Exception) -> dict:
    """The line of a frame that failed: its one-line reason."""
    from ..output.report import SCHEMA

    return {"schema": SCHEMA, "source": source, "error": str(exc), "grasps": []}


def _first(folder: Path, names) -> str | None:
    for name in names:
        if (folder / name).is_file():
            return str(folder / name)
    return None


def find_frame(name: str, intrinsics: str | None = None, extrinsic: str | None = None) -> Frame:
    """The frame an input names (``error`` set when it names none): a file (cloud, or depth image
    with the given camera files), or a folder with ``depth.png``/``depth.npy`` (or its only .png) and its camera: intrinsics in
    ``intrinsics.json|yaml``, ``camera_info.yaml`` or ``camera.json``, T_world_camera in
    ``extrinsic.json|npy|txt``, ``T_world_camera.npy`` or the ``camera.json`` holding both; the
    given files stand in for what the folder lacks. More cameras of the same scene:
    ``depth_2.png`` with ``camera_2.json`` (or ``intrinsics_2.json`` and ``extrinsic_2.npy``, the
    same names with ``_2``), ``depth_3.png`` ... (as ``pairgrasp plan --view``)."""
    path = Path(name)
    if not path.is_dir():
        return Frame(str(path), str(path), intrinsics, extrinsic)
    depth = _first(path, DEPTH_NAMES)
    if depth is None:
        pngs = sorted(path.glob("*.png"))
        if len(pngs) != 1:
            return Frame(str(path), str(path), error=f"{path}: no depth image (depth.png or "
                                                     "depth.npy, or a single .png) in the folder")
        depth = str(pngs[0])
    intr, ext = _camera_files(path)
    views = []
    for k in range(2, MAX_VIEWS + 1):
        more = _first(path, [n.replace(".", f"_{k}.") for n in DEPTH_NAMES])
        if more is None:
            continue
        files = _camera_files(path, f"_{k}")
        if None in files:
            return Frame(str(path), str(path), error=f"{path}: {Path(more).name} has no "
                         f"camera_{k}.json (or intrinsics_{k}.json and extrinsic_{k}.npy|txt|json)")
        views.append((more, *files))
    return Frame(str(path), depth, intr or intrinsics, ext or extrinsic, views=tuple(views))


def _camera_files(folder: Path, k: str = "") -> tuple[str | None, str | None]:
    """A folder's intrinsics and extrinsic files for its camera ``k`` ('' the first, '_2' ...),
    camera{k}.json standing for both when it holds T_world_camera."""
    names = [n.replace(".", f"{k}.") for n in INTRINSICS_NAMES]
    intr = _first(folder, names)
    ext = _first(folder, [n.replace(".", f"{k}.") for n in EXTRINSIC_NAMES])
    camera = folder / f"camera{k}.json"
    if ext is None and camera.is_file() and "T_world_camera" in camera.read_text(errors="replace"):
        ext = str(camera)
    return intr, ext


def bag_frames(path: str, topics, selection) -> list[Frame]:
    """The frames of a ROS bag to plan (perception/ros_bag.py: ``topics`` a BagTopics,
    ``selection`` a Selection), each named ``BAG:TOPIC#INDEX``. What holds for every frame is
    checked first, and the first frame's pixels are read: a bag that fails there is an error
    before anything is planned or written."""
    from ..perception.ros_bag import BagSource

    out = []
    for bf in BagSource(path, topics).frames(selection):
        out.append(Frame(f"{path}:{bf.meta['topic']}#{bf.meta['index']}", str(path),
                         error=bf.error, bag=bf))
    first = next((f for f in out if f.error is None), None)
    if first is not None:
        first.bag.scene()
    return out


@dataclass(frozen=True)
class BatchJob:
    """What every frame of a batch is planned with (sent to each worker once per frame)."""

    params: PlanParams
    segmented: bool = False
    all_objects: bool = False
    include_boundary: bool = False
    models: str | None = None
    depth_unit: float | None = None
    depth_scale: float | None = None


_MODELS: dict = {}       # a worker's model databases, built once per folder


def plan_line(task) -> str:
    """One frame's output line (a worker's job: ``task`` = (Frame, BatchJob)); never raises for
    a frame's own problems."""
    from ..output.report import json_line

    frame, job = task
    try:
        if frame.error:
            raise InvalidParameter(frame.error)
        models = None
        if job.models:
            if job.models not in _MODELS:
                from ..recognition import build_database

                _MODELS[job.models] = build_database(job.models, params=job.params.recognition,
                                                     seed=job.params.scene.seed)[0]
            models = _MODELS[job.models]
        frame = dataclasses.replace(frame, depth_unit=job.depth_unit, depth_scale=job.depth_scale)
        scene, sp = plan_file(frame, job.params, segmented=job.segmented,
                              all_objects=job.all_objects, models=models)
        doc = plan_document(scene, sp, source=frame.source, include_boundary=job.include_boundary,
                            all_objects=job.all_objects)
    except PairgraspError as exc:
        doc = error_document(frame.source, exc)
    except Exception as exc:     # one frame's fault must not stop the batch: recorded, one line
        doc = error_document(frame.source, RuntimeError(
            f"internal error: {type(exc).__name__}: {exc}".splitlines()[0]))
    if frame.bag is not None:
        doc["bag"] = frame.bag.meta
    return json_line(doc)


LINE_START = '{"schema": "pairgrasp.plan/1"'    # how every line pairgrasp writes begins


def _stamped(line: str, fingerprint: str) -> str:
    """A plan line with ``batch_params`` (the job's fingerprint) after its schema."""
    if line.startswith(LINE_START):
        return f'{LINE_START}, "batch_params": "{fingerprint}"{line[len(LINE_START):]}'
    from ..output.report import json_line

    return json_line({**json.loads(line), "batch_params": fingerprint})


def job_fingerprint(job: BatchJob) -> str:
    """A short name of what a batch plans with (every parameter and option): its lines carry it
    as ``batch_params``, so that a re-run with other parameters is told."""
    import hashlib

    key = {"params": job.params.to_dict(), **{f.name: getattr(job, f.name)
                                              for f in dataclasses.fields(job) if f.name != "params"}}
    return hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:16]


@dataclass
class Stored:
    """What an output file holds: the sources done, and those of them planned with other
    parameters (kept and skipped; with ``force`` planned again)."""

    done: set
    stale_sources: set = dataclasses.field(default_factory=set)


def read_out(out: Path) -> list[tuple[str, dict]]:
    """The output's complete lines, each with its document (a last line cut short by a crash
    removed from the file); InvalidParameter when the file is not pairgrasp's JSON Lines (never
    appended to then)."""
    data = out.read_bytes()
    complete, tail = data[:data.rfind(b"\n") + 1], data[data.rfind(b"\n") + 1:]
    start = LINE_START.encode()
    if tail and not (tail.startswith(start) or start.startswith(tail)):
        raise InvalidParameter(f"--out {out} is not pairgrasp's JSON Lines (its last line is no "
                               "plan document): name another file")
    rows = []
    for k, line in enumerate(complete.decode("utf-8", errors="replace").splitlines(keepends=True), 1):
        try:
            doc = json.loads(line)
            ok = isinstance(doc, dict) and doc.get("schema") == "pairgrasp.plan/1" and \
                isinstance(doc.get("source"), str)
        except (json.JSONDecodeError, RecursionError, ValueError):
            ok = False
        if not ok:
            raise InvalidParameter(f"--out {out} is not pairgrasp's JSON Lines (line {k} is no "
                                   "plan document with a source): name another file")
        rows.append((line, doc))
    if tail:
        out.write_bytes(complete)
    return rows


def done_sources(out: Path, *, retry_errors: bool = False, fingerprint: str | None = None,
                 force: bool = False) -> Stored:
    """The sources already in an output file (its complete lines; a last line cut short by a
    crash is removed, so that appending goes on from a clean end). ``retry_errors``: the lines
    with an "error" are removed, and their frames are not done (planned again). Lines planned
    with other parameters than ``fingerprint`` are told (``stale_sources``), and with ``force``
    removed and planned again."""
    if not out.is_file():
        return Stored(set())
    stored, keep, changed = Stored(set()), [], False
    for line, doc in read_out(out):
        other = fingerprint is not None and doc.get("batch_params") != fingerprint
        if (retry_errors and "error" in doc) or (force and other):
            changed = True
            continue
        if other:
            stored.stale_sources.add(doc["source"])
        stored.done.add(doc["source"])
        keep.append(line)
    if changed:
        out.write_text("".join(keep), encoding="utf-8")
    return stored


def run_batch(frames: list[Frame], out: str | Path, job: BatchJob, *, workers: int = 1,
              ray: str | None = None, progress: bool = True, retry_errors: bool = False,
              force: bool = False) -> dict:
    """Plan every frame not yet in ``out`` (``retry_errors``: nor there with an error;
    ``force``: nor planned there with other parameters; their lines are replaced) and append its
    line; returns the counts (frames, skipped, planned, with_grasps, failed, stale: the lines
    skipped that were planned with other parameters) and frames_per_s."""
    from .parallel import map_jobs

    out = Path(out)
    if not out.parent.is_dir():
        raise InvalidParameter(f"cannot write {out}: no folder {out.parent}")
    if out.is_dir():
        raise InvalidParameter(f"cannot write {out}: it is a folder")
    fingerprint = job_fingerprint(job)
    stored = done_sources(out, retry_errors=retry_errors, fingerprint=fingerprint, force=force)
    todo = [f for f in frames if f.source not in stored.done]
    counts = {"frames": len(frames), "skipped": len(frames) - len(todo), "planned": 0,
              "with_grasps": 0, "failed": 0,
              "stale": sum(1 for f in frames if f.source in stored.stale_sources)}
    t0 = time.perf_counter()
    with out.open("a", encoding="utf-8") as fh:
        for line in map_jobs(plan_line, [(f, job) for f in todo], workers=workers, ray=ray,
                             progress=progress, unit="frames"):
            line = _stamped(line, fingerprint)
            fh.write(line + "\n")
            fh.flush()
            counts["planned"] += 1
            doc = json.loads(line)
            if "error" in doc:
                counts["failed"] += 1
            elif doc["grasps"]:
                counts["with_grasps"] += 1
    seconds = time.perf_counter() - t0
    counts["seconds"] = seconds
    counts["frames_per_s"] = counts["planned"] / seconds if seconds > 0 else 0.0
    return counts
