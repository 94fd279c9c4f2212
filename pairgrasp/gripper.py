"""The parallel gripper's geometry, one description used everywhere (candidates, collision,
export, simulation), and its presets.

In the gripper frame (docs/conventions.md): x = closing axis, y = z x x, z = approach; the origin
is the grasp centre, where the finger pads' centres close. With the jaws open to ``opening``:

- finger k (s = -1, +1): x in s * [opening/2, opening/2 + finger_width], y in +-finger_thickness/2,
  z in [tip_depth - finger_length, tip_depth] (the fingertips are ``tip_depth`` beyond the centre);
- palm: x in +-palm_span/2, y in +-palm_width/2, z in [tip_depth - finger_length - palm_depth,
  tip_depth - finger_length].

All lengths in metres. The presets are approximations of the real hands' outer dimensions, meant
for collision checking with a margin, not CAD models.
"""
from __future__ import annotations

import numpy as np

# name -> GripperParams fields (see config.GripperParams)
PRESETS = {
    # Robotiq 2F-85: 85 mm stroke, 22 mm wide pads; fingers reach about 60 mm beyond the body.
    "robotiq-2f85": dict(max_opening=0.085, finger_length=0.060, finger_width=0.012,
                         finger_thickness=0.022, tip_depth=0.012, palm_depth=0.090,
                         palm_span=0.150, palm_width=0.075),
    # Franka Emika Panda hand, from pybullet_data's panda.urdf collision meshes (in the frame of
    # its grasp target, 0.105 m in front of the flange): fingertips 7.4 mm beyond the target,
    # fingers 20 mm thick and up to 26 mm wide, the hand body 0.208 x 0.064 m from 39 to 131 mm
    # behind it. Modelled: fingers 47 mm in front of the body (their bases are inside it).
    "franka": dict(max_opening=0.080, finger_length=0.047, finger_width=0.020,
                   finger_thickness=0.020, tip_depth=0.008, palm_depth=0.092,
                   palm_span=0.208, palm_width=0.065),
}


def gripper_boxes(g, opening: float | None = None, *, approach_distance: float = 0.0,
                  clearance: float = 0.0) -> np.ndarray:
    """Axis-aligned boxes (in the gripper frame) of the two fingers and the palm, open to
    ``opening`` (default g.max_opening), swept back along -z by ``approach_distance`` (the
    straight approach from the pre-grasp pose) and grown by ``clearance`` on every side.

    Returns (3, 2, 3) float64: [finger -x, finger +x, palm] x [min, max] x [x, y, z].
    """
    o = g.max_opening if opening is None else opening
    z_tip = g.tip_depth
    z_base = g.tip_depth - g.finger_length
    fy = g.finger_thickness / 2
    boxes = np.array([
        [[-(o / 2 + g.finger_width), -fy, z_base], [-o / 2, fy, z_tip]],
        [[o / 2, -fy, z_base], [o / 2 + g.finger_width, fy, z_tip]],
        [[-g.palm_span / 2, -g.palm_width / 2, z_base - g.palm_depth],
         [g.palm_span / 2, g.palm_width / 2, z_base]],
    ])
    boxes[:, 0, 2] -= approach_distance
    boxes[:, 0, :] -= clearance
    boxes[:, 1, :] += clearance
    return boxes


def box_corners(boxes: np.ndarray) -> np.ndarray:
    """(b, 2, 3) boxes -> (b, 8, 3) corners."""
    idx = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    return np.stack([boxes[:, idx[:, 0], 0], boxes[:, idx[:, 1], 1], boxes[:, idx[:, 2], 2]], axis=-1)
