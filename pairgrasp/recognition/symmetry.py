"""Symmetric models: a can or a ball matches its view in a whole family of poses (turned about
its axis, or any turn for a ball), and which one ICP settles in is chance. So that the template,
and the grasp planned on it, does not depend on that chance, the pose is moved to one member of
the family fixed by the camera (``canonical_pose``).

A model's symmetry (``symmetry_of``) is tested on its own points: its principal axes with two
equal variances (within SPREAD_TOL) give the candidate axis, three the candidate ball; the points
turned about it (by the TURNS) must land on the points again (mean nearest distance, over the
turns, at most MATCH_TOL voxels). Discrete symmetries (a box's half turn) are left alone: a box's poses differ
by where its faces are, which the grasp does see.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

SPREAD_TOL = 0.1                         # relative difference of two principal variances taken as equal
TURNS = np.radians([23.0, 67.0, 131.0])  # the turns tried about a candidate axis
MATCH_TOL = 0.38   # voxels: mean distance of the turned points to the points, over the turns
# (measured at 5 mm voxels: cans, cylinders, balls, revolving bodies 0.28-0.36; a hex prism
# 0.40 and a pear 0.39, whose turned poses a grasp would see, are not symmetric)


@dataclass(frozen=True)
class Symmetry:
    """``kind``: "none", "axis" (turns about ``axis`` through ``centre``, model frame) or
    "ball" (any turn about ``centre``)."""

    kind: str
    axis: np.ndarray | None = None
    centre: np.ndarray | None = None


def symmetry_of(model, voxel: float) -> Symmetry:
    """The model's continuous symmetry (see the module docstring), computed once per model and
    voxel size (kept on the model, as its cached properties are)."""
    key = f"symmetry_{voxel!r}"
    if key not in model.__dict__:
        model.__dict__[key] = _test(np.asarray(model.points, dtype=float), voxel)
    return model.__dict__[key]


def _test(points: np.ndarray, voxel: float) -> Symmetry:
    centre = points.mean(axis=0)
    p = points - centre
    evals, evecs = np.linalg.eigh(p.T @ p / len(p))           # ascending
    evals = np.clip(evals, 1e-18, None)
    tree = cKDTree(p)

    def lands(rotations) -> bool:
        return float(np.mean([tree.query(p @ R.T, k=1)[0].mean() for R in rotations])) \
            <= MATCH_TOL * voxel

    equal = [abs(evals[i + 1] - evals[i]) <= SPREAD_TOL * evals[i + 1] for i in (0, 1)]
    if all(equal) and lands([R for u in np.eye(3)
                             for R in Rotation.from_rotvec(np.outer(TURNS, u)).as_matrix()]):
        return Symmetry("ball", None, centre)
    for flat, axis in ((equal[1], evecs[:, 0]), (equal[0], evecs[:, 2])):
        if flat and lands(Rotation.from_rotvec(np.outer(TURNS, axis)).as_matrix()):
            return Symmetry("axis", axis, centre)
    return Symmetry("none")


def _basis(x: np.ndarray, up: np.ndarray) -> np.ndarray:
    """A right-handed frame (3, 3), columns x, y, z, with x along ``x`` and z as near ``up``."""
    x = x / np.linalg.norm(x)
    z = up - (up @ x) * x
    if np.linalg.norm(z) < 1e-9:
        z = np.cross(x, [1.0, 0.0, 0.0] if abs(x[0]) < 0.9 else [0.0, 1.0, 0.0])
    z /= np.linalg.norm(z)
    return np.stack([x, np.cross(z, x), z], axis=1)


def canonical_pose(sym: Symmetry, T: np.ndarray, viewpoint: np.ndarray) -> np.ndarray:
    """T_cloud_model moved within its symmetry family to the member fixed by the camera at
    ``viewpoint``: turned about the axis so that a fixed direction across the axis faces the
    camera (a ball: its frame set by the direction to the camera and the cloud frame's z)."""
    if sym.kind == "none":
        return T
    R, t = T[:3, :3], T[:3, 3]
    c_world = R @ sym.centre + t
    to_cam = np.asarray(viewpoint, dtype=float) - c_world
    if np.linalg.norm(to_cam) < 1e-9:
        return T
    if sym.kind == "ball":
        R_new = _basis(to_cam, np.array([0.0, 0.0, 1.0]))
    else:
        a = sym.axis
        across = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        across /= np.linalg.norm(across)                       # fixed in the model frame
        a_w, u_w = R @ a, R @ across
        d = to_cam - (to_cam @ a_w) * a_w
        if np.linalg.norm(d) < 1e-9:                           # looking down the axis
            return T
        d /= np.linalg.norm(d)
        angle = np.arctan2(np.cross(u_w, d) @ a_w, u_w @ d)
        R_new = Rotation.from_rotvec(angle * a_w).as_matrix() @ R
    out = np.eye(4)
    out[:3, :3] = R_new
    out[:3, 3] = c_world - R_new @ sym.centre
    return out
