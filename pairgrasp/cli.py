"""The ``pairgrasp`` command-line program: parse, load the config, call one library function,
write the result. Every PairgraspError becomes one line on stderr and exit code 2."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import __version__
from .config import HULLS, NORMAL_SOURCES, STRATEGIES, PlanParams, load_params
from .errors import InvalidParameter, PairgraspError

EXIT_ERROR = 2


def _triple(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z in metres, got {text!r}") from None
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, got {text!r}")
    return vals  # type: ignore[return-value]


def _add_planning_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--max-opening", type=float, metavar="U",
                   help="gripper's maximum opening u, metres (default 0.085)")
    p.add_argument("--config", metavar="TOML", help="parameters from a TOML file (flags override it)")
    g = p.add_argument_group("pair selection and scoring")
    g.add_argument("--width-margin", type=float, help="pairs must be <= (1 - margin) u wide (default 0.1)")
    g.add_argument("--min-width", type=float, help="drop pairs narrower than this, metres (default 0)")
    g.add_argument("--weight-angle", type=float, help="w_A in C = w_A A + w_B B (default 0.75)")
    g.add_argument("--weight-centroid", type=float, help="w_B (default 0.25)")
    g.add_argument("--hull", choices=HULLS, help="outline: concave (default) or convex hull")
    g.add_argument("--concave-ratio", type=float, help="shapely concave_hull ratio in [0, 1] (default 0.1)")
    g.add_argument("--normals", dest="normal_source", choices=NORMAL_SOURCES,
                   help="normals from the full cloud (default) or along the outline")
    g.add_argument("--normal-k", type=int, help="neighbours for cloud normals (default 30)")
    g.add_argument("--outline-k", type=int, help="neighbours for outline normals (default 5)")
    g.add_argument("--viewpoint", type=_triple, metavar="X,Y,Z",
                   help="sensor position in the cloud's frame, metres (default 0,0,0)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pairgrasp",
        description="Parallel-gripper grasp planning by normal angle and centroid distance.")
    parser.add_argument("--version", action="version", version=f"pairgrasp {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("plan", help="rank grasps on an object cloud")
    p.add_argument("cloud", metavar="CLOUD", help="point cloud file: .ply .pcd .xyz .npy (metres)")
    p.add_argument("--strategy", choices=STRATEGIES, help="ranking score (default combined)")
    p.add_argument("--top-k", type=int, help="how many grasps (default 5)")
    p.add_argument("--include-boundary", action="store_true",
                   help="write the boundary points and normals into the JSON")
    p.add_argument("--json", metavar="OUT.json", help="write the plan as JSON (schema pairgrasp.plan/1)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    _add_planning_options(p)

    c = sub.add_parser("compare", help="the paper's Table 2: top 5 pairs of each strategy")
    c.add_argument("cloud", metavar="CLOUD")
    c.add_argument("--top-k", type=int, default=5, help="pairs per strategy (default 5)")
    _add_planning_options(c)

    d = sub.add_parser("demo", help="plan on the built-in revolving body (no files needed)")
    d.add_argument("--out", default="demo-output", help="folder for the demo's files (default demo-output)")
    d.add_argument("--max-opening", type=float, default=0.085, metavar="U")
    return parser


def params_from_args(args: argparse.Namespace) -> PlanParams:
    """PlanParams from --config (if any) with the flags laid over it."""
    params = load_params(args.config) if getattr(args, "config", None) else PlanParams()
    changes: dict = {}

    def put(group, key, value):
        if value is not None:
            (changes.setdefault(group, {}) if group else changes)[key] = value

    put("gripper", "max_opening", args.max_opening)
    put("gripper", "width_margin", getattr(args, "width_margin", None))
    put("gripper", "min_width", getattr(args, "min_width", None))
    put("scoring", "strategy", getattr(args, "strategy", None))
    put("scoring", "weight_angle", getattr(args, "weight_angle", None))
    put("scoring", "weight_centroid", getattr(args, "weight_centroid", None))
    put("boundary", "hull", getattr(args, "hull", None))
    put("boundary", "concave_ratio", getattr(args, "concave_ratio", None))
    put("normals", "source", getattr(args, "normal_source", None))
    put("normals", "k", getattr(args, "normal_k", None))
    put("normals", "outline_k", getattr(args, "outline_k", None))
    put(None, "top_k", getattr(args, "top_k", None))
    put(None, "viewpoint", getattr(args, "viewpoint", None))
    return params.replace(**changes)


def cmd_plan(args) -> int:
    from .io import load_cloud
    from .planner import plan
    from .report import grasp_table, plan_document, write_json

    params = params_from_args(args)
    t0 = time.perf_counter()
    points = load_cloud(args.cloud)
    load_ms = 1000.0 * (time.perf_counter() - t0)
    result = plan(points, params=params)
    result.timing_ms["load"] = load_ms
    if not args.quiet:
        d = result.diagnostics
        print(f"{args.cloud}: {d['n_points']} points, {d['n_outline_vertices']} outline vertices, "
              f"{d['n_candidates']} candidate pairs (<= {params.gripper.max_width:.4f} m), "
              f"strategy {params.scoring.strategy}, {result.timing_ms['total']:.1f} ms")
        print(grasp_table(result.grasps))
    if args.json:
        write_json(args.json, plan_document(result, include_boundary=args.include_boundary,
                                            source=str(args.cloud)))
        if not args.quiet:
            print(f"wrote {args.json}")
    return 0


def cmd_compare(args) -> int:
    from .io import load_cloud
    from .planner import plan
    from .report import compare_table

    params = params_from_args(args)
    result = plan(load_cloud(args.cloud), params=params)
    print(f"{args.cloud}: {len(result.candidates)} candidate pairs, "
          f"D = {result.candidates.d_max:.4f} m")
    print(compare_table(result, args.top_k))
    return 0


def cmd_demo(args) -> int:
    from .io import save_cloud
    from .shapes import revolving_body_cloud

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cloud = out / "revolving_body.ply"
    save_cloud(cloud, revolving_body_cloud(seed=0, noise=0.0002))
    print(f"demo: wrote the built-in revolving body (20000 surface points with 0.2 mm noise, 0.183 m tall) to {cloud}")
    print(f"$ pairgrasp plan {cloud} --max-opening {args.max_opening} --json {out / 'plan.json'}")
    ns = build_parser().parse_args(["plan", str(cloud), "--max-opening", str(args.max_opening),
                                    "--json", str(out / "plan.json"), "--include-boundary"])
    cmd_plan(ns)
    print(f"\n$ pairgrasp compare {cloud} --max-opening {args.max_opening}")
    return cmd_compare(build_parser().parse_args(["compare", str(cloud), "--max-opening",
                                                  str(args.max_opening)]))


COMMANDS = {"plan": cmd_plan, "compare": cmd_compare, "demo": cmd_demo}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if getattr(args, "top_k", None) is not None and args.top_k < 1:
            raise InvalidParameter(f"--top-k must be >= 1, got {args.top_k}")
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
