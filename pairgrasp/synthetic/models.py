"""The built-in model set for recognition (``pairgrasp models write-builtin DIR``): ten objects,
each with the rotation symmetries used when measuring pose errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .shapes import box, cylinder, hex_prism, parts_mesh, revolving_body, workpiece

# The built-in model set (pairgrasp models write-builtin DIR): ten objects, each with the
# rotation symmetries used when measuring pose errors: "none", "z2" (a half turn about z),
# "d2" (half turns about x, y and z), "z6d" (a hexagonal prism: sixth turns about z, flips),
# "zinf" (any turn about z), "zinf2" (any turn about z, and flips).
BUILTIN_MODELS = {
    "revolving-body": (lambda: revolving_body(0.45), "zinf"),
    "box": (lambda: box((0.05, 0.035, 0.08)), "d2"),
    "l-bracket": (lambda: workpiece("l-bracket"), "none"),
    "t-profile": (lambda: workpiece("t-profile"), "z2"),
    "stepped-shaft": (lambda: workpiece("stepped-shaft"), "zinf"),
    "hex-prism": (lambda: hex_prism(), "z6d"),
    "cylinder": (lambda: cylinder(0.02, 0.09), "zinf2"),
    "plate": (lambda: box((0.08, 0.06, 0.012)), "d2"),
    "u-channel": (lambda: parts_mesh([("box", (0.0, 0.0, 0.004), (0.07, 0.04, 0.008)),
                                      ("box", (-0.031, 0.0, 0.03), (0.008, 0.04, 0.044)),
                                      ("box", (0.031, 0.0, 0.03), (0.008, 0.04, 0.044))]), "z2"),
    "cross": (lambda: parts_mesh([("box", (0.0, 0.0, 0.01), (0.09, 0.02, 0.02)),
                                  ("box", (0.0, -0.02, 0.01), (0.02, 0.02, 0.02)),
                                  ("box", (0.0, 0.02, 0.01), (0.02, 0.02, 0.02))]), "d2"),
}


def write_obj(path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """A mesh as a Wavefront OBJ (metres)."""
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    Path(path).write_text("\n".join(lines) + "\n")


def write_builtin_models(folder) -> list:
    """Write the built-in model set as OBJ meshes into ``folder``; returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, (make, _) in BUILTIN_MODELS.items():
        v, f = make()
        write_obj(folder / f"{name}.obj", v, f)
        paths.append(folder / f"{name}.obj")
    return paths
