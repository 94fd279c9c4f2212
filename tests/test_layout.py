"""The package layout is the pipeline: lower layers never import higher ones."""
import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "pairgrasp"
# lowest first; a module may import its own layer and the ones before it
LAYERS = [
    {"_common", "errors", "config", "kernels", "app.parallel"},
    {"perception"},
    {"method.frame", "method.boundary", "method.normals", "method.pairs", "method.scoring",
     "method.pose", "method.grasps"},
    {"reach"},
    {"method.policy"},
    {"method.candidates"},
    {"method.planner", "method"},
    {"recognition"},
    {"method.clutter"},
    {"method.scene", "camera", "__init__"},
    {"output", "synthetic"},
    {"sim"},
    {"app.batch"},
    {"app.service"},
    {"app.cli", "app", "__main__"},
]


def _layer(module: str) -> int:
    for k, layer in enumerate(LAYERS):       # the module itself first, then its package
        if module in layer:
            return k
    for k, layer in enumerate(LAYERS):
        if module.split(".")[0] in layer:
            return k
    raise AssertionError(f"{module} is in no layer: add it to LAYERS")


def _imports(path: Path):
    rel = path.relative_to(PKG).with_suffix("")
    parts = list(rel.parts)
    package = parts[:-1] if parts[-1] != "__init__" else parts[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[:len(package) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
            for a in node.names:      # "from . import x": x is a module, or a name of the package
                sub = ".".join(base + [a.name]) if not node.module else None
                if sub and (PKG.joinpath(*sub.split(".")).with_suffix(".py").exists()
                            or PKG.joinpath(*sub.split(".")).is_dir()):
                    yield sub, []
                else:
                    yield target or "__init__", [a.name]


def test_lower_layers_never_import_higher_ones():
    bad = []
    for path in PKG.rglob("*.py"):
        rel = ".".join(path.relative_to(PKG).with_suffix("").parts)
        me = _layer(rel if not rel.endswith("__init__") or rel == "__init__" else rel[:-9])
        for target, _ in _imports(path):
            if _layer(target) > me:
                bad.append(f"{rel} (layer {me}) imports {target} (layer {_layer(target)})")
    assert not bad, "\n".join(bad)


def test_each_step_of_the_method_has_its_module():
    method = {p.stem for p in (PKG / "method").glob("*.py")}
    assert {"frame", "boundary", "normals", "pairs", "scoring", "pose", "planner"} <= method
    assert {"segmentation", "camera", "cloud_io"} <= {p.stem for p in (PKG / "perception").glob("*.py")}
    assert {"database", "registration"} <= {p.stem for p in (PKG / "recognition").glob("*.py")}


def test_the_top_level_keeps_at_most_six_modules():
    top = sorted(p.stem for p in PKG.glob("*.py") if p.stem != "__init__")
    assert len(top) <= 6, top
    assert {"cli", "service", "batch", "parallel", "scene", "clutter"}.isdisjoint(top)


def test_the_moved_modules_still_import_at_their_old_paths():
    import importlib

    import pairgrasp

    for old, new in pairgrasp.MOVED.items():
        assert importlib.import_module(f"pairgrasp.{old}") is importlib.import_module(f"pairgrasp.{new}")


def _compiled(node) -> bool:
    """A numba kernel (kernels.py's ``@kernel``): its arguments are arrays passed one by one."""
    return any(isinstance(d, ast.Call) and getattr(d.func, "id", "") == "kernel"
               or getattr(d, "id", "") == "kernel" for d in node.decorator_list)


# keyword-heavy entry points of the simulation, the figures and the segmentation not bundled yet
# (issue 32): the list may only shrink
NOT_YET: set = set()


def test_no_function_over_80_lines_or_8_parameters():
    """The compiled kernels aside: a dataclass bundles what travels together."""
    bad, seen = [], set()
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) or _compiled(node):
                continue
            a = node.args
            names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
            n = len([x for x in names if x not in ("self", "cls")]) + bool(a.vararg) + bool(a.kwarg)
            lines = node.end_lineno - node.lineno + 1
            where = f"{path.relative_to(PKG)} {node.name}"
            if where in NOT_YET and lines <= 80:
                seen.add(where)
                continue
            if lines > 80 or n > 8:
                bad.append(f"{path.relative_to(PKG)}:{node.lineno} {node.name}: {lines} lines, "
                           f"{n} parameters")
    assert not bad, "\n".join(bad)
    assert seen == NOT_YET, f"bundled since: take {sorted(NOT_YET - seen)} off NOT_YET"


def test_python_dash_m_runs_the_command_line_at_the_old_and_the_new_path():
    import subprocess
    import sys

    for mod in ("pairgrasp", "pairgrasp.cli", "pairgrasp.app.cli"):
        r = subprocess.run([sys.executable, "-m", mod, "--version"], capture_output=True, text=True)
        assert r.returncode == 0 and r.stdout.startswith("pairgrasp "), (mod, r.stderr)
