"""The ``pairgrasp`` command-line program: parse, load the config, call one library function,
write the result. Every PairgraspError becomes one line on stderr and exit code 2."""
from __future__ import annotations

import argparse
import logging
import re
import sys
import warnings
from pathlib import Path

from .. import __version__
from ..config import PRESETS, STRATEGIES, PlanParams, add_flags, dump_toml, load_params, params_from_flags
from ..errors import InvalidParameter, NoGraspFound, PairgraspError
from ..output.formats import FORMATS, SUFFIXES as EXPORT_SUFFIXES

EXIT_ERROR = 2


def _add_planning_options(p: argparse.ArgumentParser, *, skip: tuple = ()) -> None:
    """Every parameter's flag (generated from its declaration in config.py), and the inputs that
    go with a scene."""
    p.add_argument("--config", metavar="TOML",
                   help="parameters from a TOML file (flags override it; 'pairgrasp config --dump' "
                        "prints every key)")
    g = p.add_argument_group("scene input (depth image or scene cloud)")
    g.add_argument("--intrinsics", metavar="FILE",
                   help="the camera's intrinsics (needed for a depth image): pairgrasp's JSON "
                        "(fx fy cx cy width height depth_scale), a RealSense intrinsics JSON "
                        "(ppx ppy; depth_scale in metres per unit), a ROS CameraInfo YAML (K or k) "
                        "or camera_calibration YAML (camera_matrix), an Open3D "
                        "PinholeCameraIntrinsic JSON (intrinsic_matrix); told by its keys")
    u = g.add_mutually_exclusive_group()
    u.add_argument("--depth-unit", metavar="M", type=float,
                   help="metres per depth unit of an integer depth image (0.001: millimetres); "
                        "overrides the intrinsics file's")
    u.add_argument("--depth-scale", metavar="X", type=float,
                   help="depth units per metre (1000: millimetres), the same thing the other way up")
    g.add_argument("--extrinsic", metavar="FILE",
                   help="T_world_camera (camera to world): a 4x4 as .npy, text or JSON (key "
                        "T_world_camera), or JSON translation + quaternion_xyzw/quaternion_wxyz: "
                        "grasps are then reported in the world frame")
    g.add_argument("--strict", action="store_true",
                   help="fail, not only warn, when the support plane says the extrinsic looks "
                        "inverted (table normal more than 15 degrees from world +z, or the camera "
                        "below the table)")
    g.add_argument("--segmented", action="store_true",
                   help="the cloud is one object already: skip plane removal, denoising, clustering")
    g.add_argument("--no-plane", action="store_true", help="do not look for a support plane (--plane none)")
    g.add_argument("--models", metavar="DIR",
                   help="model database: recognise each object (SAC-IA + ICP) and plan on the "
                        "matched model in its pose (see 'pairgrasp models')")
    add_flags(p, skip=skip, brief=not HELP_ALL[0])


def _add_view_option(p: argparse.ArgumentParser) -> None:
    """--view: another calibrated camera's depth image of the same scene (plan and compare)."""
    p.add_argument("--view", nargs=3, action="append", metavar=("DEPTH", "INTRINSICS", "EXTRINSIC"),
                   help="another camera's depth image of the same scene, taken at the same time, "
                        "with its own intrinsics and T_world_camera (the same world frame as "
                        "INPUT's --extrinsic); repeat for more cameras. Their points are fused "
                        "with INPUT's, and what each camera saw to be free tells where the pads "
                        "may land. INPUT must be a depth image with --intrinsics and --extrinsic")


def _add_bag_options(p: argparse.ArgumentParser) -> None:
    """A ROS bag as the input (docs/ros.md): which topics, frames and messages."""
    g = p.add_argument_group("ROS bag input (INPUT a .bag, .mcap or .db3 file, or a ROS 2 bag "
                             'folder; pip install "pairgrasp[ros]")')
    g.add_argument("--depth-topic", metavar="TOPIC",
                   help="the depth images (sensor_msgs/Image 16UC1 or 32FC1, or CompressedImage "
                        "compressedDepth); default the bag's only image topic")
    g.add_argument("--info-topic", metavar="TOPIC",
                   help="their sensor_msgs/CameraInfo (default camera_info beside the depth "
                        "topic: /camera/depth/camera_info for /camera/depth/image_rect_raw)")
    g.add_argument("--base-frame", metavar="FRAME",
                   help="the tf frame to plan in (e.g. base_link): each image's camera pose is "
                        "the /tf + /tf_static chain from it to the image's frame_id at its stamp; "
                        "without it (and without --extrinsic) grasps are in the camera's frame")
    g.add_argument("--view-topic", action="append", metavar="TOPIC",
                   help="another depth camera's topic of the same bag, fused with each frame "
                        "(the image nearest in time, within 0.05 s); repeatable; needs --base-frame")
    g.add_argument("--every", type=int, default=1, metavar="N", help="plan every N-th depth image")
    g.add_argument("--start", type=float, metavar="S", help="from S seconds after the bag's start")
    g.add_argument("--end", type=float, metavar="S", help="up to S seconds after the bag's start")
    g.add_argument("--max-frames", type=int, metavar="N", help="plan at most N frames")
    g.add_argument("--bag-out", metavar="DIR",
                   help="also write a ROS 2 bag (mcap) with each frame's /pairgrasp/grasps "
                        "(PoseArray), /pairgrasp/markers (MarkerArray) and /pairgrasp/plan "
                        "(String: the JSON line), stamped like the frame")


BAG_FLAGS = ("depth_topic", "info_topic", "base_frame", "view_topic", "max_frames", "bag_out",
             "start", "end")


def _bag_input(args, inputs: list[str]) -> str | None:
    """The bag named, when INPUT is one; a bag flag without a bag is an error."""
    from ..perception.ros_bag import is_bag

    if len(inputs) == 1 and is_bag(inputs[0]):
        return inputs[0]
    given = [f"--{k.replace('_', '-')}" for k in BAG_FLAGS if getattr(args, k, None) is not None]
    if getattr(args, "every", 1) != 1:
        given.append("--every")
    if given:
        raise InvalidParameter(f"{given[0]} is for a ROS bag input (a .bag, .mcap or .db3 file, "
                               f"or a ROS 2 bag folder with metadata.yaml); got {', '.join(inputs)}")
    return None


def _bag_frames(args, bag: str) -> list:
    """The frames of the bag ``bag`` the flags choose (batch.bag_frames)."""
    from ..perception.ros_bag import BagTopics, Selection
    from .batch import bag_frames

    refused = {"intrinsics": "a bag's intrinsics come from its camera_info (--info-topic)",
               "depth_unit": "a bag's depth unit is its encoding's (16UC1 millimetres, 32FC1 "
                             "metres: REP 118)",
               "view": "a bag's other cameras are its topics (--view-topic)"}
    refused["depth_scale"] = refused["depth_unit"]
    for flag, why in refused.items():
        if getattr(args, flag, None):
            raise InvalidParameter(f"--{flag.replace('_', '-')} does not go with a bag: {why}")
    topics = BagTopics(args.depth_topic, args.info_topic, args.base_frame,
                       tuple(args.view_topic or ()), args.extrinsic)
    return bag_frames(bag, topics, Selection(args.every, args.start, args.end, args.max_frames))


HELP_ALL = [False]     # --help-all: every tuning flag in the help (else the common ones)


class _Parser(argparse.ArgumentParser):
    """Argument errors in one line (the reason and where the options are listed), not the
    usage: a wrong flag among fifty is found by its name."""

    def error(self, message: str):
        command = self.prog.removeprefix("pairgrasp").strip()
        where = f"pairgrasp {command} --help" if command else "pairgrasp --help"
        self.exit(EXIT_ERROR, f"pairgrasp: error: {command + ': ' if command else ''}{message} "
                              f"({where} lists the options)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="pairgrasp",
        description="Parallel-gripper grasp planning by normal angle and centroid distance. "
                    "A command's --help shows its common options; --help-all every tuning "
                    "parameter (pairgrasp config --dump lists them with their meaning).")
    parser.add_argument("--version", action="version", version=f"pairgrasp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_plan_parsers, _view_and_sim_parsers, _benchmark_parser,
                _models_and_config_parsers, _batch_and_serve_parsers):
        add(sub)
    return parser


def _plan_parsers(sub) -> None:
    p = sub.add_parser("plan", help="rank grasps on an object or a scene (cloud or depth image)")
    p.add_argument("cloud", metavar="INPUT", nargs="+",
                   help="point cloud (.ply .pcd .xyz .npy N x 3, metres) or depth image "
                        "(16-bit .png, or .npy H x W float metres) with --intrinsics; several "
                        "(or a quoted glob such as 'frames/*.png'): planned one after another, "
                        "--json then writes JSON Lines, one document per input")
    p.add_argument("--include-boundary", action="store_true",
                   help="write the boundary points and normals into the JSON")
    p.add_argument("--json", metavar="OUT.json", help="write the plan as JSON (schema pairgrasp.plan/1); "
                                                      "'-': to stdout, nothing else printed there")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument("--explain", action="store_true",
                   help="print why the top grasps came first and which test decided against "
                        "the best candidates that did not (the ranking policy: docs/method.md)")
    p.add_argument("--all-objects", action="store_true",
                   help="plan on every object and write each one's own plan into the JSON's "
                        "objects (with --target best, the default, every object is planned anyway "
                        "and grasps holds all their grasps, ranked across the scene)")
    p.add_argument("--format", choices=FORMATS,
                   help="also export the grasps: graspnet (GraspNet-1Billion 17-column .npy), "
                        "poses (4x4 matrices, .npy or .json with frame, scores, widths), "
                        "ros-poses (geometry_msgs/PoseStamped-shaped list) or moveit-grasps "
                        "(moveit_msgs/Grasp-shaped list), both .yaml or .json; needs --export")
    p.add_argument("--export", metavar="FILE", help="where --format writes")
    p.add_argument("--frame-id", metavar="NAME",
                   help="the frame name in the ROS/MoveIt exports' headers (e.g. base_link; "
                        "default the plan's frame, world with an extrinsic)")
    p.add_argument("--plot", metavar="OUT.png",
                   help="a figure: for one object its outline plane (outline, normals, top pairs); "
                        "for a scene of several, the objects from above, each one's best grasp "
                        "and the order of execution")
    p.add_argument("--html", metavar="OUT.html",
                   help="an interactive 3D page of the scene, object and grasps (works "
                        "offline: plotly.min.js is written beside it)")
    _add_planning_options(p)
    _add_view_option(p)
    _add_bag_options(p)

    c = sub.add_parser("compare", help="the paper's Table 2: top 5 pairs of each strategy")
    c.add_argument("cloud", metavar="INPUT", help="as for plan: an object or scene cloud, or a depth image")
    c.add_argument("--top-k", type=int, default=5, help="pairs per strategy (default 5)")
    c.add_argument("--plot", metavar="OUT.png", help="the three strategies' A, B, C as grouped bars")
    _add_planning_options(c, skip=("top_k", "strategy"))
    _add_view_option(c)


def _view_and_sim_parsers(sub) -> None:
    v = sub.add_parser("view", help="an interactive 3D page of a plan JSON")
    v.add_argument("plan_json", metavar="PLAN.json")
    v.add_argument("--html", metavar="OUT.html", help="where to write (default: PLAN.html)")

    sm = sub.add_parser("simulate", help="one simulated grasp trial in pybullet")
    sm.add_argument("--object", required=True, metavar="NAME",
                    help="mug, duck, teddy, revolving-body, box, l-bracket, t-profile, stepped-shaft, "
                         "hex-prism, or random:N (pybullet_data's random_urdfs, N = 0..999)")
    sm.add_argument("--seed", type=int, default=0, help="seeds the object's drop and the camera pose")
    sm.add_argument("--strategy", choices=STRATEGIES, default="hold")
    sm.add_argument("--mode", choices=("hand", "arm"), default="hand",
                    help="hand: a floating gripper of the planner's geometry (fast); arm: the Franka "
                         "Panda arm and hand, moved by inverse kinematics")
    sm.add_argument("--rank", type=int, default=1, help="execute the grasp of this rank (default 1)")
    sm.add_argument("--condition", default="nominal", metavar="NAME",
                    help="the cell, as one of benchmark's --conditions (e.g. tips-10mm, "
                         "two-cameras, friction-0.5+two-cameras; default nominal)")
    sm.add_argument("--out", default="sim-output", help="folder for the PNG and JSON (default sim-output)")
    sm.add_argument("--gripper", metavar="NAME", choices=sorted(PRESETS), help="gripper preset")
    sm.add_argument("--config", metavar="TOML", help="planner parameters")


def _benchmark_parser(sub) -> None:
    bm = sub.add_parser("benchmark", help="many simulated trials: success rates per strategy")
    bm.add_argument("--objects", metavar="LIST",
                    help="named, random (100 random_urdfs), default (both), ycb:DIR (every object "
                         "folder of DIR in the pybullet-object-models layout, e.g. its "
                         "ycb_objects/; ycb:DIR/YcbBanana one of them), or NAME,NAME,... of those "
                         "(default: default; clutter rounds: draw from all 1000 random_urdfs, mug, "
                         "duck and teddy)")
    bm.add_argument("--trials", type=int, default=100, help="trials per strategy (default 100)")
    bm.add_argument("--strategies", default="hold,angle,centroid,combined,robust",
                    help="comma-separated (default hold,angle,centroid,combined,robust)")
    bm.add_argument("--seed", type=int, default=0)
    bm.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    bm.add_argument("--ray", nargs="?", const="", metavar="ADDRESS", help="run on Ray instead of local processes: no ADDRESS starts (or joins, with RAY_ADDRESS) a local Ray instance, 'auto' joins this machine's cluster, ray://HEAD:10001 connects through Ray Client (pip install \"pairgrasp[cluster]\"; every node needs pairgrasp)")
    bm.add_argument("--mode", choices=("hand", "arm"), default="hand")
    bm.add_argument("--top5", action="store_true",
                    help="execute each strategy's top-5 grasps (the paper's Table 2, measured)")
    bm.add_argument("--conditions", default="nominal", metavar="LIST",
                    help="the cells to run in (hand mode): nominal (40 N, friction 0.8, the hand as "
                         "described, shakes about the vertical, closing and width axes), all (the "
                         "sweep: force-30N, force-70N, friction-0.5, friction-1.0, tips+10mm, "
                         "tips-10mm), described (nominal, hand-2mm, hand+2mm), or NAME,NAME,... of "
                         "those, torsion-5mm and friction-0.5-torsion-5mm (pads that resist a turn "
                         "about their normal), two-cameras (a second camera "
                         "opposite the first, both depth images fused as plan --view fuses them) "
                         "eased (the hand's moves start and stop at rest), mu-0.5 (contacts "
                         "of friction 0.5), camera-high, camera-low and camera-far (the camera "
                         "70-88 degrees up, 20-35 degrees up, or 0.9-1.3 m away; camera-poses: "
                         "nominal and those three), pads-15 (the pads of sessions 6-34, 15 of "
                         "their 21 spheres); "
                         "NAME+two-cameras or NAME+eased (or all+two-cameras, all+eased) is that "
                         "cell with the second camera or eased (default nominal)")
    bm.add_argument("--out", default="benchmark-output", help="folder for the JSON and PNG")
    bm.add_argument("--gripper", metavar="NAME", choices=sorted(PRESETS), help="gripper preset")
    bm.add_argument("--config", metavar="TOML", help="planner parameters")
    bm.add_argument("--no-collision", action="store_true", help="plan without the collision check")
    bm.add_argument("--against", metavar="JSON",
                    help="a stored benchmark.json to re-run paired: every trial planned again with "
                         "this run's planner parameters (--config, --gripper, --no-collision), only "
                         "those whose grasp changed executed; its objects, seed, trials, strategies, "
                         "ranks, mode and conditions are used (their flags are ignored)")
    cl = bm.add_argument_group("clutter removal (the VGN protocol): with --scenario")
    cl.add_argument("--scenario", choices=("pile", "packed"), action="append",
                    help="pile (dropped onto each other) or packed (upright, 1-3 cm apart): rounds of "
                         "clutter removal, pairgrasp beside a naive baseline; repeat for both "
                         "(--conditions nominal, eased, camera-high, camera-low or camera-far "
                         "only)")
    cl.add_argument("--rounds", type=int, default=100, help="rounds per scenario (default 100)")
    cl.add_argument("--per-round", type=int, default=5, help="objects per round (default 5)")
    cl.add_argument("--no-baseline", action="store_true", help="run pairgrasp only")
    cl.add_argument("--cameras", type=int, choices=(1, 2), default=1,
                    help="2: a second camera opposite the first, its view fused as plan --view "
                         "(pairgrasp only; the baseline keeps to the first camera) (default 1)")


def _models_and_config_parsers(sub) -> None:
    md = sub.add_parser("models", help="the model database for recognition")
    msub = md.add_subparsers(dest="models_command", required=True, metavar="ACTION")
    mb = msub.add_parser("build", help="sample the models, compute FPFH, cache them")
    mb.add_argument("dir", metavar="DIR")
    mb.add_argument("--voxel-size", type=float, dest="recognition__voxel_size",
                    help="sampling density, metres (recognition.voxel_size; default "
                         f"{PlanParams().recognition.voxel_size:g})")
    mb.add_argument("--seed", type=int, dest="scene__seed", help="seeds the sampling (default 0)")
    mb.add_argument("--config", metavar="TOML", help="parameters from a TOML file ([recognition])")
    mb.add_argument("--rebuild", action="store_true", help="ignore the cache")
    ml = msub.add_parser("list", help="the models in a database")
    ml.add_argument("dir", metavar="DIR")
    mw = msub.add_parser("write-builtin", help="write the ten built-in models as OBJ files")
    mw.add_argument("dir", metavar="DIR")

    cf = sub.add_parser("config", help="the parameters: every key, its default, unit and meaning")
    cf.add_argument("--dump", action="store_true", help="print the full default TOML")
    cf.add_argument("--config", metavar="TOML", help="print this file's parameters (checked) instead")


def _batch_and_serve_parsers(sub) -> None:
    bt = sub.add_parser("batch", help="plan every frame of a dataset once, one JSON line each "
                                      "(resumable; local processes or Ray)",
                        description="Each input is a cloud, a depth image (with --intrinsics and "
                                    "--extrinsic) or a folder holding depth.png (or depth.npy) and "
                                    "its camera files (intrinsics.json|yaml, camera_info.yaml or "
                                    "camera.json; extrinsic.json|npy|txt, T_world_camera.npy or "
                                    "camera.json with T_world_camera). Every frame gets one line "
                                    "in --out: its plan document with 'source', or 'error'. Frames "
                                    "already in --out are skipped (--retry-errors: those with an "
                                    "error are planned again).")
    bt.add_argument("inputs", nargs="+", metavar="INPUT", help="frames: files, folders, quoted globs")
    bt.add_argument("--out", required=True, metavar="JSONL", help="the output, JSON Lines (appended)")
    bt.add_argument("--workers", type=int, default=1, metavar="N", help="local worker processes (default 1)")
    bt.add_argument("--ray", nargs="?", const="", metavar="ADDRESS", help="run on Ray instead of local processes: no ADDRESS starts (or joins, with RAY_ADDRESS) a local Ray instance, 'auto' joins this machine's cluster, ray://HEAD:10001 connects through Ray Client (pip install \"pairgrasp[cluster]\"; every node needs pairgrasp)")
    bt.add_argument("--all-objects", action="store_true", help="each object's own plan too")
    bt.add_argument("--include-boundary", action="store_true", help="the outline in each document")
    bt.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    bt.add_argument("--retry-errors", action="store_true",
                    help="plan again the frames whose line in --out is an error (their lines "
                         "are replaced); the others stay skipped")
    bt.add_argument("--force", action="store_true",
                    help="plan again the frames whose line in --out was planned with other "
                         "parameters or options (their lines are replaced)")
    _add_planning_options(bt)
    _add_bag_options(bt)

    sv = sub.add_parser("serve", help="a resident HTTP service: POST /plan answers with the plan "
                                      "document (needs pip install \"pairgrasp[serve]\")",
                        description="Load everything once and plan on each POST /plan (multipart: "
                                    "depth + intrinsics [+ extrinsic], or cloud; params as JSON in "
                                    "the TOML layout). GET /health, GET /config, OpenAPI at /docs. "
                                    "docs/serve.md has a client.")
    sv.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1; "
                                                        "0.0.0.0 for every interface)")
    sv.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    sv.add_argument("--workers", type=int, default=1, metavar="N",
                    help="worker processes, each planning one request at a time (default 1)")
    sv.add_argument("--config", metavar="TOML", help="the parameters every request starts from")
    sv.add_argument("--models", metavar="DIR", help="model database: recognise each object")
    sv.add_argument("--timeout", type=float, default=30.0, metavar="S",
                    help="planning time limit per request, seconds (default 30): 504 after it")
    sv.add_argument("--max-body-mb", type=float, default=64.0, metavar="MB",
                    help="request size limit, megabytes (default 64): 413 over it")
    sv.add_argument("--queue", type=int, default=4, metavar="N",
                    help="requests that may wait behind the one being planned, per worker "
                         "(default 4): 503 beyond")

    d = sub.add_parser("demo", help="plan on a built-in object and a built-in depth scene (no files needed)")
    d.add_argument("--out", default="demo-output", help="folder for the demo's files (default demo-output)")
    d.add_argument("--max-opening", type=float, default=0.085, metavar="U")



def params_from_args(args: argparse.Namespace) -> PlanParams:
    """PlanParams from --config (if any) with the flags laid over it."""
    params = load_params(args.config) if getattr(args, "config", None) else PlanParams()
    params = params_from_flags(args, params)
    if getattr(args, "no_plane", False):
        params = params.replace(scene={"plane": "none"})
    return params


def run_planner(args, params: PlanParams, *, all_objects: bool = False):
    """Load the input named on the command line and plan on it: (scene, ScenePlan, load ms)."""
    from ..kernels import prepare
    from .batch import Frame, plan_file

    prepare()
    models = None
    if args.models:
        from ..recognition import build_database

        models, _ = build_database(args.models, params=params.recognition, seed=params.scene.seed)
    name = str(args.cloud)
    views = tuple(tuple(v) for v in getattr(args, "view", None) or ())
    frame = Frame(name, name, args.intrinsics, args.extrinsic, views=views,
                  depth_unit=getattr(args, "depth_unit", None),
                  depth_scale=getattr(args, "depth_scale", None))
    scene, sp = plan_file(frame, params, segmented=args.segmented, all_objects=all_objects,
                          models=models, viewpoint=getattr(args, "__viewpoint", None),
                          strict=getattr(args, "strict", False))
    for warning in sp.warnings:
        print(f"pairgrasp: warning: {warning}", file=sys.stderr)
    return scene, sp, sp.timing_ms["load"]


def _inputs(names: list[str]) -> list[str]:
    """The inputs named, quoted globs expanded (sorted); a glob that matches nothing is an error."""
    import glob

    out = []
    for name in names:
        if any(ch in name for ch in "*?[") and not Path(name).exists():
            hits = sorted(glob.glob(name))
            if not hits:
                raise InvalidParameter(f"no input matches {name}")
            out.extend(hits)
        else:
            out.append(name)
    return out


def cmd_plan(args) -> int:
    inputs = _inputs(args.cloud)
    bag = _bag_input(args, inputs)
    if bag is not None:
        return _plan_bag(args, bag)
    if args.view and len(inputs) > 1:
        raise InvalidParameter(f"--view adds cameras to one INPUT; got {len(inputs)} inputs")
    if len(inputs) == 1:
        args.cloud = inputs[0]
        return _plan_one(args)
    return _plan_many(args, inputs)


def _plan_many(args, inputs: list[str]) -> int:
    """Several inputs, one after another: a line per input on stdout (or the JSON document per
    line with --json, JSON Lines); an input that fails is recorded and the others go on. Exit 2
    only when none has a grasp."""
    from ..output.report import SCHEMA, json_line, write_text_atomic

    for flag in ("plot", "html", "export"):
        if getattr(args, flag, None):
            raise InvalidParameter(f"--{flag} takes one input; got {len(inputs)}")
    params = params_from_args(args)
    _check_outputs(args)
    say = not args.quiet and args.json != "-"       # stdout may carry the JSON Lines
    lines, ok = [], 0
    for name in inputs:
        args.cloud = name
        try:
            scene, sp, _ = run_planner(args, params, all_objects=args.all_objects)
        except PairgraspError as exc:
            doc = {"schema": SCHEMA, "source": name, "error": str(exc), "grasps": []}
            if say:
                print(f"{name}: error: {exc}")
        else:
            doc = _document(args, scene, sp)
            ok += bool(doc["grasps"])
            if say:
                print(f"{name}: {len(doc['grasps'])} grasps, best score "
                      f"{doc['grasps'][0]['score']:.2f}" if doc["grasps"] else f"{name}: no grasp")
        lines.append(json_line(doc) + "\n")
    if args.json == "-":
        sys.stdout.write("".join(lines))
    elif args.json:
        write_text_atomic(args.json, "".join(lines))
        if not args.quiet:
            print(f"wrote {args.json} ({len(lines)} lines)")
    return 0 if ok else EXIT_ERROR


def _plan_bag(args, bag: str) -> int:
    """Every chosen depth frame of a ROS bag, one after another: a line per frame on stdout,
    JSON Lines with --json (each document with its ``bag``), a frame that fails recorded with
    its error; --bag-out writes the grasps back as a bag. Exit 2 only when no frame has one."""
    import json

    from ..output.report import write_text_atomic
    from .batch import plan_line
    from .parallel import map_jobs

    for flag in ("plot", "html", "export"):
        if getattr(args, flag, None):
            raise InvalidParameter(f"--{flag} takes one frame; a bag holds many (use --json, "
                                   "--bag-out)")
    params = params_from_args(args)
    args.cloud = bag
    _check_outputs(args)
    _check_bag_out(args)
    frames = _bag_frames(args, bag)
    job = _batch_job(args, params)
    say = not args.quiet and args.json != "-"
    lines, docs, ok = [], [], 0
    for line in map_jobs(plan_line, [(f, job) for f in frames]):
        doc = json.loads(line)
        ok += bool(doc["grasps"])
        if say:
            b = doc["bag"]
            what = (f"error: {doc['error']}" if "error" in doc else
                    f"{len(doc['grasps'])} grasps, best score {doc['grasps'][0]['score']:.2f}"
                    if doc["grasps"] else "no grasp")
            print(f"{b['topic']} #{b['index']} ({b['stamp']:.3f} s): {what}")
        lines.append(line + "\n")
        docs.append(doc)
    if args.json == "-":
        sys.stdout.write("".join(lines))
    elif args.json:
        write_text_atomic(args.json, "".join(lines))
    if args.bag_out:
        from ..output.ros_bag_out import write_grasp_bag

        write_grasp_bag(args.bag_out, list(zip(lines, docs)), params,
                        frame_id=args.frame_id or args.base_frame)
    if say:
        print(f"{len(lines)} frames of {bag}: {ok} with grasps"
              + "".join(f"; wrote {f}" for f in (args.json, args.bag_out) if f))
    return 0 if ok else EXIT_ERROR


def _check_bag_out(args) -> None:
    """--bag-out names a new folder in an existing one, not the input bag."""
    if not getattr(args, "bag_out", None):
        return
    out = Path(args.bag_out)
    if out.exists():
        raise InvalidParameter(f"--bag-out {out} exists already: a bag is written into a new "
                               "folder (remove it, or name another)")
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise InvalidParameter(f"cannot write --bag-out {out}: no folder {out.parent}")


def _document(args, scene, sp) -> dict:
    """The plan document of the input args.cloud, with what its camera files were."""
    from .batch import plan_document

    return plan_document(scene, sp, include_boundary=args.include_boundary, source=str(args.cloud),
                         all_objects=args.all_objects)


def _explain(sp, ranked: bool) -> None:
    """--explain: each planned object's candidate table, its top grasps and best rejects; for a
    scene also why its first grasps came first."""
    from ..output.report import explain, scene_reason

    if ranked:
        print("\nwhy the scene's first grasps:")
        for k in range(min(5, len(sp.grasps))):
            print(f"  {k + 1:>3}. object {int(sp.grasp_objects[k])}: "
                  f"{scene_reason(sp.ranking, k)}")
    for k, o in enumerate(sp.objects):
        if o.result is not None:
            print("\n" + explain(o.result, title=f"object {k}: why these grasps"))


def _plan_one(args) -> int:
    from ..output.report import grasp_table, json_text, scene_document, write_json

    params = params_from_args(args)
    if args.json == "-":
        args.quiet = True            # stdout carries the document alone
    if bool(args.format) != bool(args.export):
        raise InvalidParameter("--format and --export go together (e.g. --format graspnet --export g.npy)")
    _check_outputs(args)
    scene, sp, load_ms = run_planner(args, params, all_objects=args.all_objects)
    ranked = sp.how == "best" and len(sp.objects) > 1
    if not args.quiet:
        print(f"{args.cloud}: {scene.points.shape[0]} input points, mode {sp.mode}, "
              f"{sp.n_clusters} cluster(s), {len(sp.objects)} object(s), frame {sp.frame}, "
              f"{sp.timing_ms['total']:.1f} ms (+{load_ms:.1f} ms loading)")
        g = params.gripper
        print(f"hand {g.name}: opening {g.max_opening:g} m, fingers {g.finger_length:g} m long, "
              f"tips {g.tip_depth:g} m beyond the pads; poses are the grasp centre (TCP between "
              "the pads)" + (f", flange poses with tcp_from_flange {list(g.tcp_from_flange)}"
                             if g.tcp_from_flange else ""))
        for k, o in enumerate(sp.objects):
            tag = " (target)" if k == sp.target and len(sp.objects) > 1 else ""
            if o.result is None:
                if o.planned:
                    print(f"object {k}{tag}: {o.size} points: no grasp: {o.error}")
                continue
            d = o.result.diagnostics
            print(f"object {k}{tag}: {d['n_points']} points, {d['n_outline_vertices']} outline "
                  f"vertices, {d['n_candidates']} candidate pairs (<= {params.gripper.max_width:.4f} m), "
                  f"strategy {params.scoring.strategy}")
            if not ranked:
                print(grasp_table(o.result.grasps))
        if ranked:
            print(grasp_table(sp.grasps, objects=sp.grasp_objects,
                              scene_scores=sp.ranking.scene_scores,
                              title="the scene's grasps, best first (clutter ranking: "
                                    "docs/schema.md)"))
        if args.explain:
            _explain(sp, ranked)
    if args.json:
        doc = _document(args, scene, sp)
        if args.json == "-":
            sys.stdout.write(json_text(doc))
        else:
            write_json(args.json, doc)
            if not args.quiet:
                print(f"wrote {args.json}")
    if args.plot or args.html:
        from ..output.figures import plot_plane, plot_scene
        from ..output.page import plan_page

        if args.plot and len(sp.objects) > 1:
            plot_scene(args.plot, sp, title=f"{Path(args.cloud).name}: {len(sp.objects)} objects, "
                                            "their best grasps and the order of execution")
        elif args.plot:
            plot_plane(args.plot, sp.result, title=Path(args.cloud).name)
        if args.html:
            doc = scene_document(sp, include_boundary=True, source=str(args.cloud))
            clouds = [o.points for o in sp.objects] if len(sp.objects) > 1 else [sp.result.cloud]
            plan_page(args.html, doc, clouds=clouds, scene=scene.points, gripper=params.gripper,
                      k=params.top_k, camera=(scene.intrinsics, scene.T_camera))
        if not args.quiet:
            print("wrote " + " and ".join(x for x in (args.plot, args.html) if x))
    if args.export:
        from ..output.export import ExportFrame, write_export

        write_export(args.export, args.format, sp.grasps, params.gripper,
                     object_id=sp.grasp_objects, params=params,
                     frame=ExportFrame(sp.frame, sp.retreat_up, args.frame_id))
        if not args.quiet:
            print(f"wrote {args.export} ({args.format})")
    return 0


# what each output option writes: the file endings it takes
OUTPUT_SUFFIXES = {"json": (".json", ".jsonl"), "plot": (".png", ".pdf", ".svg"), "html": (".html", ".htm"),
                   **EXPORT_SUFFIXES}


def _check_outputs(args) -> None:
    """Every output path checked before anything is planned or written: its ending fits what is
    written there, and its folder exists."""
    wanted = [("json", getattr(args, "json", None)), ("plot", getattr(args, "plot", None)),
              ("html", getattr(args, "html", None))]
    if getattr(args, "export", None):
        wanted.append((args.format, args.export))
    for what, name in wanted:
        if not name or (what == "json" and name == "-"):
            continue
        path = Path(name)
        ok = OUTPUT_SUFFIXES[what]
        if path.suffix.lower() not in ok:
            flag = "--export" if what in EXPORT_SUFFIXES else f"--{what}"
            raise InvalidParameter(f"{flag} {name}: the file must end in {' or '.join(ok)}")
        folder = path.parent if str(path.parent) else Path(".")
        if not folder.is_dir():
            raise InvalidParameter(f"cannot write {name}: no folder {folder}")
        if path.is_dir():
            raise InvalidParameter(f"cannot write {name}: it is a folder")
    _check_no_overwrite(args, [name for _, name in wanted if name and name != "-"])


def _check_no_overwrite(args, outputs: list[str]) -> None:
    """No output may land on an input (the cloud or depth image, a camera or parameter file) or
    on another output: InvalidParameter naming the file."""
    cloud = getattr(args, "cloud", None)
    inputs = [cloud] if isinstance(cloud, str) else list(cloud or [])
    inputs += [getattr(args, k, None) for k in ("intrinsics", "extrinsic", "config")]
    inputs += [f for view in (getattr(args, "view", None) or []) for f in view]
    seen_in = {Path(f).resolve(): f for f in inputs if f}
    seen_out: dict = {}
    for name in outputs:
        key = Path(name).resolve()
        if key in seen_in:
            raise InvalidParameter(f"{name} is an input of this plan ({seen_in[key]}): writing "
                                   "there would overwrite it; name another file")
        if key in seen_out:
            raise InvalidParameter(f"{name} is named for two outputs ({seen_out[key]} and "
                                   f"{name}): give each its own file")
        seen_out[key] = name


def cmd_compare(args) -> int:
    from ..output.report import compare_table

    params = params_from_args(args)
    result = run_planner(args, params)[1].result      # the same input path as plan
    print(f"{args.cloud}: {len(result.candidates)} candidate pairs, "
          f"D = {result.candidates.d_max:.4f} m")
    print(compare_table(result, args.top_k))
    if args.plot:
        from ..output.figures import plot_compare

        plot_compare(args.plot, result, args.top_k)
        print(f"wrote {args.plot}")
    return 0


def cmd_models(args) -> int:
    from ..recognition import build_database
    from ..synthetic.models import write_builtin_models

    if args.models_command == "write-builtin":
        for p in write_builtin_models(args.dir):
            print(f"wrote {p}")
        return 0
    kwargs = {}
    if args.models_command == "build":
        params = params_from_args(args)
        kwargs = dict(params=params.recognition, seed=params.scene.seed, rebuild=args.rebuild)
    models, info = build_database(args.dir, **kwargs)
    how = "cache used" if info["cache"] == "used" else f"built ({info['reason']})"
    print(f"{args.dir}: {len(models)} models, {how}, cache {info['path']}")
    times = info.get("build_ms_per_model") or [None] * len(models)
    for m, t in zip(models, times):
        ext = m.points.max(axis=0) - m.points.min(axis=0)
        print(f"  {m.name:<20} {len(m.points):>6} points  extent {ext[0]:.3f} x {ext[1]:.3f} x "
              f"{ext[2]:.3f} m  centroid ({m.centroid_kind})"
              + (f"  built in {t:.0f} ms" if t is not None else ""))
    return 0


def cmd_view(args) -> int:
    import json

    from ..output.page import plan_page

    path = Path(args.plan_json)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise InvalidParameter(f"plan file not found: {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidParameter(f"{path} is not a readable plan JSON: {exc}") from None
    except RecursionError:
        raise InvalidParameter(f"{path} is nested too deeply to be a plan JSON") from None
    except ValueError:            # Python's limit on an integer's digits
        raise InvalidParameter(f"{path} holds a number of thousands of digits: not a plan "
                               "JSON") from None
    if not isinstance(doc, dict) or doc.get("schema") != "pairgrasp.plan/1":
        raise InvalidParameter(f"{path} is not a pairgrasp.plan/1 document")
    out = Path(args.html) if args.html else path.with_suffix(".html")
    if out.resolve() == path.resolve():
        raise InvalidParameter(f"view would overwrite its input {path}: give --html OUT.html")
    plan_page(out, doc)
    for key, what in (("boundary", "no boundary (plan with --include-boundary to draw the "
                                   "outline and its normals)"),
                      ("grasps", "no grasps to draw")):
        if not doc.get(key):
            print(f"pairgrasp: warning: {path} has {what}", file=sys.stderr)
    print(f"wrote {out}")
    return 0


def cmd_batch(args) -> int:
    from .batch import find_frame, run_batch

    if not str(args.out).endswith((".jsonl", ".json")):
        raise InvalidParameter(f"--out {args.out}: the file must end in .jsonl")
    params = params_from_args(args)
    inputs = _inputs(args.inputs)
    bag = _bag_input(args, inputs)
    if bag is not None:
        args.cloud = bag
        _check_bag_out(args)
        _check_no_overwrite(args, [args.out])
        frames = _bag_frames(args, bag)
    else:
        frames = [find_frame(name, args.intrinsics, args.extrinsic) for name in inputs]
    if len({f.source for f in frames}) != len(frames):
        raise InvalidParameter("an input is named twice: each frame once")
    job = _batch_job(args, params)
    if not args.quiet:
        from ..kernels import prepare

        prepare()
    counts = run_batch(frames, args.out, job, workers=args.workers, ray=args.ray,
                       progress=not args.quiet, retry_errors=args.retry_errors, force=args.force)
    if counts["stale"]:
        print(f"pairgrasp: warning: {counts['stale']} of the frames already in {args.out} were "
              "planned with other parameters or options than this run's (or by another "
              "version); they are kept and skipped (--force plans them again with these)",
              file=sys.stderr)
    if not args.quiet:
        print(f"{counts['frames']} frames: {counts['skipped']} already in {args.out}, "
              f"{counts['planned']} planned ({counts['with_grasps']} with grasps, "
              f"{counts['failed']} without: their lines say why), "
              f"{counts['frames_per_s']:.2f} frames/s")
    if bag is not None and args.bag_out:
        _batch_bag_out(args, frames, params)
    if counts["planned"] and not counts["with_grasps"]:
        raise NoGraspFound(f"no frame of the {counts['planned']} planned has a grasp; their lines "
                           f"in {args.out} say why")
    return 0


def _batch_job(args, params):
    """What ``plan`` of a bag and ``batch`` plan every frame with (batch.BatchJob)."""
    from .batch import BatchJob

    return BatchJob(params, segmented=args.segmented, all_objects=args.all_objects,
                    include_boundary=args.include_boundary,
                    models=str(Path(args.models).resolve()) if args.models else None,
                    depth_unit=args.depth_unit, depth_scale=args.depth_scale)


def _batch_bag_out(args, frames, params) -> None:
    """--bag-out for a batch of a bag: the lines of --out that are this run's frames, in the
    bag's order, written as a bag (those planned before, in an earlier run, too)."""
    from ..output.ros_bag_out import write_grasp_bag
    from .batch import read_out

    wanted = {f.source: k for k, f in enumerate(frames)}
    found = {wanted[doc["source"]]: (line, doc) for line, doc in read_out(Path(args.out))
             if doc["source"] in wanted}
    write_grasp_bag(args.bag_out, [found[k] for k in sorted(found)], params,
                    frame_id=args.base_frame)
    if not args.quiet:
        print(f"wrote {args.bag_out} ({len(found)} frames)")


def cmd_serve(args) -> int:
    from .service import serve

    if args.workers < 1 or not 0 < args.port < 65536 or not args.timeout > 0 or \
            not args.max_body_mb > 0 or args.queue < 0:
        raise InvalidParameter("serve: --workers >= 1, --port 1-65535, --timeout > 0, "
                               "--max-body-mb > 0 and --queue >= 0")
    serve(host=args.host, port=args.port, workers=args.workers, config=args.config,
          models=args.models, timeout=args.timeout, max_bytes=int(args.max_body_mb * 1024 * 1024),
          queue=args.queue)
    return 0


def cmd_demo(args) -> int:
    """Write a built-in object cloud and a built-in tabletop depth scene, and plan on both."""
    import json

    import numpy as np

    from ..perception.camera import KINECT_V1, save_depth_png
    from ..perception.cloud_io import save_cloud
    from ..synthetic.shapes import box, revolving_body, revolving_body_cloud
    from ..synthetic.scenes import camera_on_sphere, tabletop_scene

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    u = str(args.max_opening)
    cloud = out / "revolving_body.ply"
    save_cloud(cloud, revolving_body_cloud(seed=0, noise=0.0002))
    print(f"demo 1/2: the paper's kind of object: a revolving body (20000 surface points, 0.2 mm "
          f"noise, 0.183 m tall), written to {cloud}")
    _run_shown(["plan", str(cloud), "--max-opening", u, "--json", str(out / "plan_object.json"),
                "--include-boundary", "--plot", str(out / "plane.png")])
    print()
    _run_shown(["compare", str(cloud), "--max-opening", u])

    scene, _ = tabletop_scene([box((0.04, 0.05, 0.10)), revolving_body(0.55),
                               box((0.03, 0.07, 0.06))], seed=7)
    T = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), -0.3)
    depth_file, cam_file = out / "scene_depth.png", out / "camera.json"
    save_depth_png(depth_file, scene.render(T, KINECT_V1, seed=7), KINECT_V1)
    cam_file.write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": T.tolist()}, indent=2))
    print(f"\ndemo 2/2: a Kinect-like 640x480 depth image of three objects on a table, written to "
          f"{depth_file}, with the intrinsics and the camera pose (T_world_camera) in {cam_file}")
    code = _run_shown(["plan", str(depth_file), "--intrinsics", str(cam_file), "--extrinsic",
                       str(cam_file), "--max-opening", u, "--all-objects", "--json",
                       str(out / "plan_scene.json"), "--plot", str(out / "scene.png"),
                       "--html", str(out / "scene.html")])
    print(f"\nthe pictures: {out / 'plane.png'} (the object's outline plane, its best pairs), "
          f"{out / 'scene.png'} (the scene from above) and {out / 'scene.html'} (3D, in a "
          "browser)")
    return code


def _run_shown(argv: list[str]) -> int:
    """Print the exact command line, then run it (the demo's steps)."""
    import shlex

    print("$ pairgrasp " + " ".join(shlex.quote(a) for a in argv))
    args = build_parser().parse_args(argv)
    return COMMANDS[args.command](args)


def _sim_params(args) -> PlanParams:
    params = load_params(args.config) if args.config else PlanParams()
    if args.gripper:
        params = params.replace(gripper={"name": args.gripper})
    if getattr(args, "no_collision", False):
        params = params.replace(collision={"enabled": False})
    return params


def cmd_simulate(args) -> int:
    import json

    from ..perception.camera import KINECT_V1
    from ..sim.trial import run_trial
    from ..output.figures import draw_camera_view

    from ..sim.world import check_object

    check_object(args.object)
    params = _sim_params(args)
    if args.rank < 1:
        raise InvalidParameter(f"--rank must be >= 1, got {args.rank}")
    cell = _one_condition(args.condition)
    trial, extras = run_trial(args.object, args.seed, mode=args.mode,
                              params=params.replace(scoring={"strategy": args.strategy}),
                              grasp_rank=args.rank - 1, keep_images=True, cell=cell)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{_file_stem(args.object)}_seed{args.seed}_{args.strategy}"
    png = out / f"{stem}.png"
    plan = extras.get("plan")
    from ..method.grasps import GraspSet

    grasps = plan.result.grasps[args.rank - 1:] if plan is not None else GraspSet.empty()
    draw_camera_view(png, extras["depth"], extras["rgb"], (KINECT_V1, extras["T_world_camera"]),
                     grasps, params.gripper,
                     title=f"{args.object}, seed {args.seed}, {args.strategy}: {trial.outcome}")
    (out / f"{stem}.json").write_text(json.dumps(trial.to_dict(), indent=2) + "\n")
    print(f"{args.object} seed {args.seed} {args.strategy} ({args.mode} mode, {cell.name}): {trial.outcome}"
          + (f" ({trial.detail})" if trial.detail else "") + f"; planning {trial.planning_ms:.1f} ms")
    print(f"wrote {png} and {out / (stem + '.json')}")
    return 0


def _file_stem(object_name: str) -> str:
    """A file name's stem for an object: 'random:7' -> 'random_7', 'ycb:DIR/YcbPear' ->
    'ycb_YcbPear' (the folder's name, not its path)."""
    kind, sep, rest = object_name.partition(":")
    if sep and kind == "ycb":
        rest = rest.replace("\\", "/").rstrip("/").rsplit("/", 1)[-1]
    return re.sub(r"[^A-Za-z0-9._-]+", "_", f"{kind}_{rest}" if sep else object_name)


def _conditions(spec: str, flag: str) -> list:
    """The cells a flag names (sim/cell.py conditions), a bad name a one-line error."""
    from ..sim.cell import conditions

    try:
        return conditions(spec)
    except ValueError as exc:
        raise InvalidParameter(f"{flag}: {exc}") from None


def _one_condition(name: str):
    """The cell --condition names."""
    cells = _conditions(name, "--condition")
    if len(cells) != 1:
        raise InvalidParameter(f"--condition takes one cell, got {len(cells)}: {name}")
    return cells[0]


def cmd_benchmark(args) -> int:
    from ..sim.benchmark import Study, object_set, run_benchmark
    from .parallel import Spread

    if args.trials < 1 or args.workers < 1:
        raise InvalidParameter("--trials and --workers must be >= 1")
    if args.scenario:
        return _clutter_benchmark(args)
    if args.cameras != 1:
        raise InvalidParameter("--cameras is for clutter rounds (--scenario); single objects take "
                               "--conditions two-cameras (or NAME+two-cameras)")
    if args.against:
        return _paired_benchmark(args)
    strategies = [s.strip() for s in args.strategies.split(",") if s.strip()]
    bad = [s for s in strategies if s not in STRATEGIES]
    if bad or not strategies:
        raise InvalidParameter(f"--strategies must be from {', '.join(STRATEGIES)}, got {args.strategies!r}")
    from ..sim.world import check_object

    objects = [check_object(o) for o in object_set(args.objects or "default")]
    if not objects:
        raise InvalidParameter(f"--objects names no object: {args.objects!r}")
    cells = _conditions(args.conditions, "--conditions")
    study = Study(objects, args.trials, strategies, seed=args.seed, mode=args.mode,
                  ranks=tuple(range(5)) if args.top5 else (0,), cells=tuple(cells))
    report = run_benchmark(study, params=_sim_params(args),
                           spread=Spread(workers=args.workers, ray=args.ray))
    return _write_benchmark(report, Path(args.out))


def _write_benchmark(report: dict, out: Path, *notes: str) -> int:
    """Write a benchmark report's JSON and PNG into ``out`` and print its summary (then
    ``notes``, one per line)."""
    import json

    from ..sim.benchmark import bar_chart, object_table, summary_table

    out.mkdir(parents=True, exist_ok=True)
    (out / "benchmark.json").write_text(json.dumps(report, indent=1) + "\n")
    bar_chart(report, out / "benchmark.png")
    print(summary_table(report))
    if object_table(report):
        print(object_table(report))
    for line in notes:
        print(line)
    print(f"wrote {out / 'benchmark.json'} and {out / 'benchmark.png'} ({report['wall_time_s']:.0f} s)")
    return 0


def _paired_benchmark(args) -> int:
    import json

    from ..sim.benchmark import paired_table, run_against

    path = Path(args.against)
    try:
        base = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InvalidParameter(f"--against: cannot read {path} as JSON: {exc}") from None
    if not isinstance(base, dict) or base.get("schema") != "pairgrasp.benchmark/1" \
            or not base.get("trials"):
        raise InvalidParameter(f"--against: {path} is not a single-object benchmark report "
                               "(schema pairgrasp.benchmark/1 with trials)")
    from ..sim.benchmark import planned_hand
    from .parallel import Spread

    params = _sim_params(args)
    told = base.get("gripper")
    if told is not None and told != planned_hand(params):
        keys = [k for k in planned_hand(params) if told.get(k) != planned_hand(params)[k]]
        print(f"pairgrasp: warning: --against: {path} was planned with another hand "
              f"({', '.join(keys[:4])}{', ...' if len(keys) > 4 else ''} differ): give its "
              "--config / --gripper to measure only the change", file=sys.stderr)
    report = run_against(base, params=params, spread=Spread(workers=args.workers, ray=args.ray))
    report["against"]["path"] = str(path)
    return _write_benchmark(
        report, Path(args.out),
        f"paired against {path}: {report['against']['changed']} of {len(base['trials'])} trials "
        "changed their grasp and were executed again", paired_table(report))


def cmd_config(args) -> int:
    params = load_params(args.config) if args.config else PlanParams()
    sys.stdout.write(dump_toml(params))
    return 0


def _clutter_benchmark(args) -> int:
    import json

    from ..sim.clutter import Rounds, clutter_chart, clutter_table, run_clutter
    from .parallel import Spread

    if args.rounds < 1 or not 1 <= args.per_round <= 20:
        raise InvalidParameter("--rounds must be >= 1 and --per-round in 1..20")
    methods = ("pairgrasp",) if args.no_baseline else ("pairgrasp", "baseline")
    # the rounds keep their own protocol (70 N, turns about the vertical); eased or not, and
    # the camera where a camera pose puts it
    from ..sim.clutter import clutter_cell

    cell = clutter_cell(args.conditions)
    pool = None
    if args.objects:
        from ..sim.benchmark import object_set
        from ..sim.world import check_object

        from ..sim.world import urdf_path

        pool = [check_object(o) for o in object_set(args.objects)]
        generated = sorted({o for o in pool if urdf_path(o) is None})
        if generated:
            raise InvalidParameter("clutter rounds take objects that have a URDF (random:N, mug, "
                                   "duck, teddy, ycb:DIR), not the generated "
                                   + ", ".join(generated))
        if len(pool) < args.per_round:
            raise InvalidParameter(f"--objects names {len(pool)} objects, fewer than "
                                   f"--per-round {args.per_round}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    reports = []
    for scenario in dict.fromkeys(args.scenario):
        spec = Rounds(scenario, args.rounds, args.per_round, seed=args.seed, mode=args.mode,
                      methods=methods, cameras=args.cameras,
                      pool=None if pool is None else tuple(pool), cell=cell)
        report = run_clutter(spec, params=_sim_params(args),
                             spread=Spread(workers=args.workers, ray=args.ray))
        reports.append(report)
        print(clutter_table(report))
    (out / "clutter.json").write_text(json.dumps(reports, indent=1) + "\n")
    clutter_chart(reports, out / "clutter.png")
    print(f"wrote {out / 'clutter.json'} and {out / 'clutter.png'} "
          f"({sum(r['wall_time_s'] for r in reports):.0f} s)")
    return 0


COMMANDS = {"config": cmd_config, "plan": cmd_plan, "serve": cmd_serve, "batch": cmd_batch, "compare": cmd_compare, "demo": cmd_demo, "simulate": cmd_simulate,
            "benchmark": cmd_benchmark, "view": cmd_view, "models": cmd_models}


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"pairgrasp: warning: {message}", file=sys.stderr)


class _OneLine(logging.Handler):
    """The package logger's warnings as one line each on stderr."""

    def emit(self, record):
        print(f"pairgrasp: warning: {record.getMessage()}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        # on the command line, Ctrl-C ends the process at once, even inside a native loop (Python's
        # KeyboardInterrupt waits for Open3D or a compiled kernel to return: up to ~20 s); outputs
        # are written atomically, so an interrupt never leaves half a file
        import signal

        signal.signal(signal.SIGINT, signal.SIG_DFL)
    argv = list(sys.argv[1:] if argv is None else argv)
    HELP_ALL[0] = "--help-all" in argv
    argv = ["--help" if a == "--help-all" else a for a in argv]
    parser = build_parser()
    args = parser.parse_args(argv)
    warnings.showwarning = _one_line_warning
    logger = logging.getLogger("pairgrasp")
    if not any(isinstance(h, _OneLine) for h in logger.handlers):
        logger.addHandler(_OneLine(logging.WARNING))
    logger.propagate = False
    try:
        if getattr(args, "top_k", None) is not None and args.top_k < 1:
            raise InvalidParameter(f"--top-k must be >= 1, got {args.top_k}")   # compare's own
        return COMMANDS[args.command](args)
    except PairgraspError as exc:
        print(f"pairgrasp: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as exc:
        print(f"pairgrasp: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
              file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("pairgrasp: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
