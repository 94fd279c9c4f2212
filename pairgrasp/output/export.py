"""Exports of a GraspSet to the formats other tools read (conversions in docs/conventions.md).

- GraspNet-1Billion's ``GraspGroup`` array (graspnetAPI): (k, 17) float64 rows
  [score, width, height, depth, R (9, row-major), translation (3), object_id]. GraspNet's gripper
  frame has x = approach, y = closing (width) direction, z = x cross y; ours has x = closing,
  z = approach, y = z cross x, so R_graspnet = [z | x | y] of ours (columns). translation = our
  grasp centre (between the pads), depth = how far the fingertips reach beyond it (our
  tip_depth), height = the pad width (finger_thickness), width = the contact width, score = our
  0-100 score / 100.
- Poses: the (k, 4, 4) matrices T_frame_gripper, as a .npy array or a JSON list.
"""
from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from .._common import write_atomic
from ..errors import InvalidParameter

GRASPNET_COLUMNS = 17
FORMATS = ("graspnet", "poses")


def to_graspnet(grasps, gripper, *, object_id=-1) -> np.ndarray:
    """(k, 17) GraspNet GraspGroup array of ``grasps`` (a GraspSet); object_id: one for all, or
    (k,) one per grasp."""
    k = len(grasps)
    R_ours = grasps.poses[:, :3, :3]
    R_gn = np.stack([R_ours[:, :, 2], R_ours[:, :, 0], R_ours[:, :, 1]], axis=2)
    out = np.zeros((k, GRASPNET_COLUMNS))
    out[:, 0] = grasps.scores / 100.0
    out[:, 1] = grasps.widths
    out[:, 2] = gripper.finger_thickness
    out[:, 3] = gripper.tip_depth
    out[:, 4:13] = R_gn.reshape(k, 9)
    out[:, 13:16] = grasps.poses[:, :3, 3]
    out[:, 16] = object_id
    return out


def poses_from_graspnet(array: np.ndarray) -> np.ndarray:
    """(k, 4, 4) poses in pairgrasp's gripper convention from a (k, 17) GraspNet array."""
    a = np.asarray(array, dtype=np.float64).reshape(-1, GRASPNET_COLUMNS)
    R_gn = a[:, 4:13].reshape(-1, 3, 3)
    T = np.zeros((len(a), 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = R_gn[:, :, 1], R_gn[:, :, 2], R_gn[:, :, 0]
    T[:, :3, 3] = a[:, 13:16]
    T[:, 3, 3] = 1.0
    return T


def _save_npy(path: Path, array: np.ndarray) -> None:
    """``array`` as .npy bytes, written atomically to exactly ``path`` (np.save given a name
    would add ".npy" to g.NPY)."""
    buf = io.BytesIO()
    np.save(buf, array)
    write_atomic(path, buf.getvalue())


def write_export(path: str | Path, fmt: str, grasps, gripper, *, object_id=-1) -> None:
    """Write ``grasps`` as ``fmt`` ("graspnet": .npy; "poses": .npy or .json) to ``path``."""
    path = Path(path)
    if fmt == "graspnet":
        if path.suffix.lower() != ".npy":
            raise InvalidParameter(f"--format graspnet writes a .npy file, got {path.name}")
        _save_npy(path, to_graspnet(grasps, gripper, object_id=object_id))
    elif fmt == "poses":
        if path.suffix.lower() == ".npy":
            _save_npy(path, grasps.poses)
        else:
            write_atomic(path, (json.dumps(grasps.poses.tolist(), indent=1) + "\n").encode())
    else:
        raise InvalidParameter(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
