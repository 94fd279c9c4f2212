"""The motion every simulated grasp goes through, hand or arm: from the pre-grasp (back along
the approach) straight to the grasp, close, lift straight up, then the shake: turns of the hand
about the vertical through its grasp centre, SHAKE each way, and back; with the floating hand
then (sim/cell.py's tilt_shake) tilts about the closing axis and the pads' width axis.
"""
from __future__ import annotations

import math

import numpy as np

SHAKE = 0.6    # rad: the shake turns the hand this far each way about the vertical


def turned(T: np.ndarray, angle: float, axis=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T turned by ``angle`` about ``axis`` (unit, world frame; default the vertical) through its
    origin (a shake's pose)."""
    from scipy.spatial.transform import Rotation

    out = T.copy()
    out[:3, :3] = Rotation.from_rotvec(angle * np.asarray(axis, dtype=float)).as_matrix() @ T[:3, :3]
    return out


def tilts(up: np.ndarray, angle: float) -> list[np.ndarray]:
    """The tilting shake at the lift pose ``up``: +-angle about its closing axis, then +-angle
    about its pads' width axis, each through the grasp centre."""
    return [turned(up, s * angle, up[:3, k]) for k in (0, 1) for s in (1, -1)]


def stations(T: np.ndarray, approach_distance: float, lift: float) -> list[np.ndarray]:
    """The poses a grasp at T passes through: pre-grasp (back along the approach), grasp, lift,
    and the shake's two turns at the lift."""
    pre, up = T.copy(), T.copy()
    pre[:3, 3] -= approach_distance * T[:3, 2]
    up[2, 3] += lift
    return [pre, T, up, turned(up, SHAKE), turned(up, -SHAKE)]


def eased(a: float) -> float:
    """The share of a move done at the share ``a`` of its time when it starts and stops at rest
    (a cosine profile: zero speed at both ends, peak speed pi/2 times the mean, peak
    acceleration pi^2/2 times the distance over the duration squared)."""
    return 0.5 - 0.5 * math.cos(math.pi * a)


def between(A: np.ndarray, B: np.ndarray, a: float) -> np.ndarray:
    """The pose a of the way from A to B: straight line, and slerp of the rotation."""
    from scipy.spatial.transform import Rotation, Slerp

    T = np.eye(4)
    T[:3, :3] = Slerp([0, 1], Rotation.from_matrix([A[:3, :3], B[:3, :3]]))([a]).as_matrix()[0]
    T[:3, 3] = (1 - a) * A[:3, 3] + a * B[:3, 3]
    return T
