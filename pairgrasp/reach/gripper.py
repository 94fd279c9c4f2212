"""The parallel gripper's geometry, one description used everywhere (candidates, collision,
export, simulation).

In the gripper frame (docs/conventions.md): x = closing axis, y = z x x, z = approach; the origin
is the grasp centre, where the finger pads' centres close. With the jaws open to ``opening``:

- finger k (s = -1, +1): x in s * [opening/2, opening/2 + finger_width], y in +-finger_thickness/2,
  z in [tip_depth - finger_length, tip_depth] (the fingertips are ``tip_depth`` beyond the centre);
- palm: x in +-palm_span/2, y in +-palm_width/2, z in [tip_depth - finger_length - palm_depth,
  tip_depth - finger_length].

All lengths in metres. The fields are config.GripperParams; its presets (config.PRESETS) are
approximations of the real hands' outer dimensions, meant for collision checking with a margin.
"""
from __future__ import annotations

import numpy as np

# the 12 edges of a box, as pairs of indices into box_corners' 8 corners
BOX_EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]

def gripper_boxes(g, opening=None, *, approach_distance: float = 0.0,
                  clearance: float = 0.0, tip_clearance: float = 0.0) -> np.ndarray:
    """Axis-aligned boxes (in the gripper frame) of the two fingers and the palm, open to
    ``opening`` (default g.max_opening), swept back along -z by ``approach_distance`` (the
    straight approach from the pre-grasp pose), grown by ``clearance`` on every side, and the
    fingers ``tip_clearance`` longer at the tip (when more than ``clearance``): what a real
    finger up to that much longer than described would reach.

    Returns (3, 2, 3) float64: [finger -x, finger +x, palm] x [min, max] x [x, y, z]; for an
    array of openings (G,), (G, 3, 2, 3).
    """
    o = np.asarray(g.max_opening if opening is None else opening, dtype=np.float64)
    z_tip = g.tip_depth
    z_base = g.tip_depth - g.finger_length
    fy = g.finger_thickness / 2
    boxes = np.empty(o.shape + (3, 2, 3))
    boxes[..., 0, 0, 0], boxes[..., 0, 1, 0] = -(o / 2 + g.finger_width), -o / 2
    boxes[..., 1, 0, 0], boxes[..., 1, 1, 0] = o / 2, o / 2 + g.finger_width
    boxes[..., :2, 0, 1:], boxes[..., :2, 1, 1:] = (-fy, z_base), (fy, z_tip)
    boxes[..., 2, 0, :] = -g.palm_span / 2, -g.palm_width / 2, z_base - g.palm_depth
    boxes[..., 2, 1, :] = g.palm_span / 2, g.palm_width / 2, z_base
    boxes[..., 0, 2] -= approach_distance
    boxes[..., 0, :] -= clearance
    boxes[..., 1, :] += clearance
    boxes[..., :2, 1, 2] += max(0.0, tip_clearance - clearance)
    return boxes


def box_corners(boxes: np.ndarray) -> np.ndarray:
    """(b, 2, 3) boxes -> (b, 8, 3) corners."""
    idx = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    return np.stack([boxes[:, idx[:, 0], 0], boxes[:, idx[:, 1], 1], boxes[:, idx[:, 2], 2]], axis=-1)
