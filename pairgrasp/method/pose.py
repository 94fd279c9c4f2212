"""From a contact pair to a gripper pose the robot can execute.

The gripper frame (see docs/conventions.md):

- origin: the grasp centre, the midpoint of the two contacts;
- x: the closing axis, unit Pi -> Pj;
- z: the approach axis, the direction the gripper moves in to reach the object: the principal
  plane's normal, pointed from the viewpoint (the sensor) toward the object, then
  orthogonalised against x;
- y = z cross x (right-handed).

The pose is the 4x4 transform T_frame_gripper whose columns are x, y, z and the origin.
"""
from __future__ import annotations

import numpy as np

from .._common import UNIT_TOL, dot3, frame_from_axes, norm3


def approach_direction(plane_normal: np.ndarray, target: np.ndarray, viewpoint: np.ndarray) -> np.ndarray:
    """The plane normal (3,) signed to point from ``viewpoint`` toward ``target`` (both (3,), metres).

    When the viewpoint lies in the principal plane (no preference), the normal is kept as it is.
    """
    n = plane_normal / np.linalg.norm(plane_normal)
    if np.dot(n, np.asarray(target) - np.asarray(viewpoint)) < 0:
        n = -n
    return n


def grasp_poses(contacts_i: np.ndarray, contacts_j: np.ndarray, approach: np.ndarray,
                fallback_axes: np.ndarray) -> dict[str, np.ndarray]:
    """Gripper poses for k contact pairs.

    contacts_i, contacts_j : (k, 3) float64, metres. approach : (3,) unit, the wanted approach.
    fallback_axes : (2, 3), the principal plane's in-plane axes, used where the closing axis is
        (nearly) parallel to the approach so that orthogonalising it would be ill-conditioned.

    Returns centers (k, 3), closing_axes (k, 3), approach_axes (k, 3), widths (k,), poses (k, 4, 4).
    """
    v = contacts_j - contacts_i
    widths = norm3(v)
    x = v / widths[:, None]
    z = np.broadcast_to(approach, x.shape) - dot3(x, approach)[:, None] * x
    zn = norm3(z)
    bad = zn < UNIT_TOL
    if np.any(bad):
        # pick the in-plane axis most orthogonal to x, signed like the wanted approach
        for k in np.flatnonzero(bad):
            cand = fallback_axes[np.argmin(np.abs(fallback_axes @ x[k]))]
            zk = cand - np.dot(cand, x[k]) * x[k]
            z[k] = zk
            zn[k] = np.linalg.norm(zk)
    z = z / zn[:, None]
    centers = 0.5 * (contacts_i + contacts_j)
    poses = frame_from_axes(centers, x, z)
    return {"centers": centers, "closing_axes": x, "approach_axes": z, "widths": widths, "poses": poses}
