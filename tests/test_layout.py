"""The package layout is the pipeline: lower layers never import higher ones."""
import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "pairgrasp"
# lowest first; a module may import its own layer and the ones before it
LAYERS = [
    {"_common", "errors", "config", "parallel", "kernels"},
    {"perception"},
    {"method.frame", "method.boundary", "method.normals", "method.pairs", "method.scoring",
     "method.pose", "method.grasps"},
    {"reach"},
    {"method.planner", "method"},
    {"recognition"},
    {"clutter"},
    {"scene", "camera", "__init__"},
    {"output", "synthetic"},
    {"sim"},
    {"batch"},
    {"service"},
    {"cli", "__main__"},
]


def _layer(module: str) -> int:
    for k, layer in enumerate(LAYERS):
        if module in layer or module.split(".")[0] in layer:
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
