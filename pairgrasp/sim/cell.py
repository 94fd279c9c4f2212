"""What a real cell varies around the planner: the grip force, the friction of the pads and the
objects, how far the real hand differs from the planner's description of it, and how hard the
held object is shaken.

A ``Cell`` is one such condition; ``CONDITIONS`` the named sweep of ``pairgrasp benchmark
--conditions``. The nominal cell: 40 N per finger, friction 0.8, the hand exactly as described,
and after the lift a shake about the vertical (SHAKE, sim/path.py) then +-30 degrees about the
closing axis and about the pads' width axis. ``tip_error`` > 0: the simulated fingers are that
much longer than described (their tips reach farther beyond the pads' centres; the pads stay where
the planner put them), < 0 shorter. ``cameras`` 2: a second camera looks from the opposite side
(world.opposite_camera), and the planner gets both depth images fused in the world frame, each
camera's rays kept (perception.scene_input.fuse_views), as ``pairgrasp plan --view`` gets a cell's
two calibrated cameras (not part of the sweep ``all``, which varies the cell around one camera;
'NAME+two-cameras' is a cell of the sweep with it). ``torsion`` > 0: the pads resist a turn about
their normal (Bullet's spinningFriction, m: the torque per newton of squeeze), as a rubber pad
does over its patch, about (2/3) mu a for a patch of radius a. Bullet's default, 0 (every cell of
the sweep), lets a pad touching at one or two contact points turn freely about the closing line:
not part of the sweep, so that its numbers stay comparable. ``eased``: the floating hand moves
from station to station starting and stopping at rest (sim/path.py ``eased``: a cosine profile,
peak speed pi/2 times the mean; the lift's peak acceleration 0.55 m/s^2), as a robot's
trajectories are timed with bounded accelerations. By default (every cell of the sweep) each
move starts at full speed, which the hand, pulled by its constraint, reaches within about 25 ms:
the lift starts at about 8 m/s^2 and each shake reversal turns the held object by twice its
speed (2.4 rad/s each way) as fast. Not part of the sweep either: 'eased' is the nominal cell
eased, 'NAME+eased' a cell of the sweep eased ('friction-0.5+eased', 'all+eased').
``camera_distance`` and ``camera_elevation``: the range the camera's pose is drawn from, when
not the usual one; 'camera-high' (70-88 degrees above the table), 'camera-low' (20-35) and
'camera-far' (0.9-1.3 m) are outside the sweep, and 'camera-poses' runs them beside nominal.

``friction`` is each body's lateral friction (pads, object, table). Bullet combines the two
bodies of a contact by multiplying their coefficients (btManifoldResult's combined friction), so
a pad holds the object with ``contact_friction`` = friction^2: 0.64 in the nominal cell, 0.25 in
'friction-0.5' and 1.0 in 'friction-1.0' (tests/test_sim.py measures it on an incline). The
cell 'mu-0.5' (not part of the sweep) sets each body to sqrt(0.5), so that the pads' contact has
0.5, as a rubber pad on a slippery household surface does.

Each pad is a grid of 3 x 7 small spheres (sim/hand.py). pybullet keeps only 16 shapes of a
compound, so from session 6 to 34 every cell's fingers had 15 of them (a row across the pad's
width all but missing, where an object's edge met the finger's box 2 mm behind the pad's
plane); since session 35 the rest sit on a fixed child link of each finger. 'pads-15' is the
old hand, for comparing with the numbers measured with it ('full-pads', session 34's name for
the whole grid, is the nominal cell now).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Cell:
    """One condition of the simulated cell (SI units)."""

    name: str = "nominal"
    grip_force: float = 40.0          # N per finger motor
    friction: float = 0.8             # lateral friction of pads, objects and table
    tip_error: float = 0.0            # m the real fingertips reach beyond the described ones
    tilt_shake: float = math.radians(30)   # rad about the closing axis and the width axis (0: none)
    coupled: bool = True              # the fingers move as one (a linkage), or each on its own
    cameras: int = 1                  # 2: a second camera opposite the first, both views fused
    describe_error: float = 0.0       # m the planner's description is smaller than the real hand
    torsion: float = 0.0              # m, the pads' spinning friction (0: Bullet's default)
    eased: bool = False               # the hand's moves start and stop at rest (sim/path.py)
    # the camera's (min, max) distance from the object (m) and elevation above the table (rad),
    # drawn uniformly; None: the benchmark's usual 0.5-0.8 m and 35-70 degrees (world.random_camera)
    camera_distance: tuple | None = None
    camera_elevation: tuple | None = None
    # every sphere of the pads' grid (sim/hand.py: pybullet keeps 16 shapes of a compound, so a
    # finger of one compound has 15 of its 21 pad spheres; the rest go on a child link). False:
    # the pads as sessions 6-34 simulated them, 15 spheres each (the cell 'pads-15')
    full_pads: bool = True

    @property
    def contact_friction(self) -> float:
        """The friction coefficient between a pad and the object (and the object and the
        table): Bullet's product of the two bodies' ``friction`` (module doc)."""
        return self.friction * self.friction

    def real_gripper(self, described):
        """The hand that executes: ``described`` (config.GripperParams) with its fingers
        ``tip_error`` longer at the tip."""
        if self.tip_error == 0.0:
            return described
        return dataclasses.replace(described, tip_depth=described.tip_depth + self.tip_error,
                                   finger_length=described.finger_length + self.tip_error)

    def described(self, gripper):
        """What the planner is told of the hand ``gripper`` (config.GripperParams) in this cell:
        its fingers ``describe_error`` narrower and thinner, its palm that much smaller."""
        e = self.describe_error
        if e == 0.0:
            return gripper
        return dataclasses.replace(
            gripper, finger_width=gripper.finger_width - e,
            finger_thickness=gripper.finger_thickness - e, palm_depth=gripper.palm_depth - e,
            palm_span=gripper.palm_span - e, palm_width=gripper.palm_width - e)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


NOMINAL = Cell()
SECOND_VIEW_SEED = 7919         # added to a frame's render seed for the second camera's noise
SWEEP = (                               # --conditions all
    NOMINAL,
    Cell("force-30N", grip_force=30.0),
    Cell("force-70N", grip_force=70.0),
    Cell("friction-0.5", friction=0.5),
    Cell("friction-1.0", friction=1.0),
    Cell("tips+10mm", tip_error=0.010),
    Cell("tips-10mm", tip_error=-0.010),
)
DESCRIBED = (Cell("hand-2mm", describe_error=0.002), Cell("hand+2mm", describe_error=-0.002))
TORSION = (Cell("torsion-5mm", torsion=0.005),
           Cell("friction-0.5-torsion-5mm", friction=0.5, torsion=0.005))
CONTACT = Cell("mu-0.5", friction=math.sqrt(0.5))     # the pads' contact 0.5 (module doc)
# the camera where the benchmark's usual range (0.5-0.8 m, 35-70 degrees) never puts it: nearly
# overhead as over a bin, low as on a shelf, and far, where the depth noise is about twice the
# usual (synthetic.scenes.kinect_sigma) and an object has about a third of the pixels
CAMERA_POSES = (Cell("camera-high", camera_elevation=(math.radians(70), math.radians(88))),
                Cell("camera-low", camera_elevation=(math.radians(20), math.radians(35))),
                Cell("camera-far", camera_distance=(0.9, 1.3)))
CONDITIONS = {c.name: c for c in (*SWEEP, *DESCRIBED, *TORSION, Cell("two-cameras", cameras=2),
                                  Cell("eased", eased=True), CONTACT, *CAMERA_POSES,
                                  Cell("full-pads", full_pads=True),
                                  Cell("pads-15", full_pads=False))}
# the clutter protocol (VGN's): lift and a shake about the vertical, at the force its numbers
# were measured with (docs/simulation.md)
CLUTTER = Cell("clutter", grip_force=70.0, tilt_shake=0.0)


# a condition name's suffix: the same cell of the sweep with a second camera, or its hand eased
TWO_CAMERAS = "+two-cameras"
EASED = "+eased"
VARIANTS = {TWO_CAMERAS: ("two-cameras", {"cameras": 2}), EASED: ("eased", {"eased": True})}


def conditions(spec: str) -> list[Cell]:
    """'nominal', 'all' (the sweep: SWEEP), 'described' (nominal, hand-2mm and hand+2mm: the
    flip rate's cells), 'camera-poses' (nominal and CAMERA_POSES), or a comma-separated list of
    CONDITIONS' names; a name of the sweep or of CAMERA_POSES with a suffix of VARIANTS
    appended ('tips-10mm+two-cameras', 'friction-0.5+eased', 'camera-low+two-cameras', or
    'all+two-cameras' / 'all+eased' for the whole sweep) is that cell with the second camera
    or the eased hand (``variant``). A spec with a bad name raises ValueError naming the
    choices."""
    whole = {"all": [c.name for c in SWEEP],
             "described": [NOMINAL.name] + [c.name for c in DESCRIBED],
             "camera-poses": [NOMINAL.name] + [c.name for c in CAMERA_POSES]}
    whole.update({"all" + v: [c.name + v for c in SWEEP] for v in VARIANTS})
    names = [n for s in spec.split(",") if s.strip() for n in whole.get(s.strip(), [s.strip()])]
    with_variants = {c.name: c for c in (*SWEEP, *CAMERA_POSES)}
    cells = []
    for name in names:
        suffix = next((v for v in VARIANTS if name.endswith(v)), None)
        if name in CONDITIONS:
            cells.append(CONDITIONS[name])
        elif suffix is not None and name[:-len(suffix)] in with_variants:
            cells.append(variant(with_variants[name[:-len(suffix)]], suffix))
        else:
            raise ValueError(f"unknown condition {name!r}: choose 'all' or from "
                             + ", ".join(repr(n) for n in CONDITIONS)
                             + ", or a name of the sweep or a camera pose with "
                             + " or ".join(repr(v) for v in VARIANTS) + " appended")
    if not cells:
        raise ValueError(f"unknown condition {spec!r}: choose 'all' or from "
                         + ", ".join(repr(n) for n in CONDITIONS))
    return cells


def variant(cell: Cell, suffix: str) -> Cell:
    """``cell`` with the VARIANTS change of ``suffix`` (the nominal one is its named condition,
    'two-cameras' or 'eased')."""
    name, change = VARIANTS[suffix]
    if cell.name == NOMINAL.name:
        return CONDITIONS[name]
    return dataclasses.replace(cell, name=cell.name + suffix, **change)
