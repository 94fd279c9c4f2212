"""How far a recognised pose is from the truth, modulo a model's symmetries (benchmarks, tests)."""
from __future__ import annotations

import numpy as np


def symmetry_rotations(kind: str) -> list[np.ndarray]:
    """Discrete rotation symmetries of a model (see shapes.BUILTIN_MODELS): a list of 3x3."""
    from scipy.spatial.transform import Rotation

    def rz(a):
        return Rotation.from_euler("z", a).as_matrix()

    flip = Rotation.from_euler("x", np.pi).as_matrix()
    if kind == "z2":
        return [np.eye(3), rz(np.pi)]
    if kind == "d2":
        return [np.eye(3), rz(np.pi), flip, rz(np.pi) @ flip]
    if kind == "z6d":
        return [rz(k * np.pi / 3) @ f for k in range(6) for f in (np.eye(3), flip)]
    return [np.eye(3)]


def rotation_error(R_est: np.ndarray, R_true: np.ndarray, symmetry: str = "none") -> float:
    """Angle (rad) between two model orientations, modulo the model's symmetries. "zinf": any
    turn about the model's z (only the z axes are compared); "zinf2": and flips of z."""
    if symmetry in ("zinf", "zinf2"):
        c = float(np.dot(R_est[:, 2], R_true[:, 2]))
        c = abs(c) if symmetry == "zinf2" else c
        return float(np.arccos(np.clip(c, -1.0, 1.0)))
    best = np.pi
    for S in symmetry_rotations(symmetry):
        D = R_est.T @ R_true @ S
        best = min(best, float(np.arccos(np.clip((np.trace(D) - 1) / 2, -1.0, 1.0))))
    return best
