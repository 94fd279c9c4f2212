"""What a real cell varies around the planner: the grip force, the friction of the pads and the
objects, how far the real hand differs from the planner's description of it, and how hard the
held object is shaken.

A ``Cell`` is one such condition; ``CONDITIONS`` the named sweep of ``pairgrasp benchmark
--conditions``. The nominal cell: 50 N per finger, friction 0.8, the hand exactly as described,
and after the lift a shake about the vertical (SHAKE, sim/path.py) then +-30 degrees about the
closing axis and about the pads' width axis. ``tip_error`` > 0: the simulated fingers are that
much longer than described (their tips reach farther beyond the pads' centres; the pads stay where
the planner put them), < 0 shorter. ``cameras`` 2: a second camera looks from the opposite side
(world.opposite_camera), and the planner gets both depth images fused into one scene cloud in
the world frame, as a cell with two calibrated cameras would hand it (not part of the sweep
``all``, which varies the cell around one camera).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Cell:
    """One condition of the simulated cell (SI units)."""

    name: str = "nominal"
    grip_force: float = 50.0          # N per finger motor
    friction: float = 0.8             # lateral friction of pads, objects and table
    tip_error: float = 0.0            # m the real fingertips reach beyond the described ones
    tilt_shake: float = math.radians(30)   # rad about the closing axis and the width axis (0: none)
    coupled: bool = True              # the fingers move as one (a linkage), or each on its own
    cameras: int = 1                  # 2: a second camera opposite the first, both views fused

    def real_gripper(self, described):
        """The hand that executes: ``described`` (config.GripperParams) with its fingers
        ``tip_error`` longer at the tip."""
        if self.tip_error == 0.0:
            return described
        return dataclasses.replace(described, tip_depth=described.tip_depth + self.tip_error,
                                   finger_length=described.finger_length + self.tip_error)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


NOMINAL = Cell()
SWEEP = (                               # --conditions all
    NOMINAL,
    Cell("force-30N", grip_force=30.0),
    Cell("force-70N", grip_force=70.0),
    Cell("friction-0.5", friction=0.5),
    Cell("friction-1.0", friction=1.0),
    Cell("tips+10mm", tip_error=0.010),
    Cell("tips-10mm", tip_error=-0.010),
)
CONDITIONS = {c.name: c for c in (*SWEEP, Cell("two-cameras", cameras=2))}
# the clutter protocol (VGN's): lift and a shake about the vertical, at the force its numbers
# were measured with (docs/simulation.md)
CLUTTER = Cell("clutter", grip_force=70.0, tilt_shake=0.0)


def conditions(spec: str) -> list[Cell]:
    """'nominal', 'all' (the sweep: SWEEP), or a comma-separated list of CONDITIONS' names (a
    spec with a bad name raises ValueError naming the choices)."""
    if spec == "all":
        return list(SWEEP)
    names = [s.strip() for s in spec.split(",") if s.strip()]
    bad = [n for n in names if n not in CONDITIONS]
    if bad or not names:
        raise ValueError(f"unknown condition {bad[0] if bad else spec!r}: choose 'all' or from "
                         + ", ".join(repr(n) for n in CONDITIONS))
    return [CONDITIONS[n] for n in names]
