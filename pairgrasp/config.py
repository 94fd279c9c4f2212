"""Tuning parameters: one declaration each.

Every parameter is one dataclass field declared with :func:`param`, which carries its help
text, unit, range or choices. From that one declaration come

- the check of its value (type, range, finiteness) when a group is built,
- its TOML key (the field's name, in the table of its group: ``[gripper]``, ``[scoring]`` ...),
- its command-line flag (``--`` + the name with ``-`` for ``_``, unless ``flag`` names another)
  and the flag's help text with the default (:func:`add_flags`, :func:`params_from_flags`),
- the full default TOML (``pairgrasp config --dump``, :func:`dump_toml`).

All lengths are metres, all angles radians. ``docs/example-config.toml`` is the dump.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .errors import InvalidParameter

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

STRATEGIES = ("combined", "angle", "centroid", "robust", "hold")
HULLS = ("concave", "convex")
NORMAL_SOURCES = ("auto", "cloud", "outline")
OUTLINE_PLANES = ("support", "principal")
DENOISE_METHODS = ("statistical", "radius", "both", "none")
PLANE_MODES = ("auto", "required", "none")
TARGETS = ("best", "axis", "largest", "point")
COMPLETIONS = ("none", "support")
SEED_MAX = 2 ** 32 - 1       # numpy's and Open3D's seeds are 32-bit
ANGLE_TOLERANCE = 3.0        # A points (5.4 degrees of theta_i + theta_j): the band within which
# estimated normals from one view cannot tell two pairs apart (collision.thin_penalty)

# name -> GripperParams fields. The presets approximate the real hands' outer dimensions, meant for
# collision checking with a margin, not CAD models (reach/gripper.py draws the frame).
# the fields that describe a hand's shape: a gripper that is not a preset gives every one
HAND_GEOMETRY = ("max_opening", "finger_length", "finger_width", "finger_thickness", "tip_depth",
                 "palm_depth", "palm_span", "palm_width")
PRESETS = {
    # Robotiq 2F-85: 85 mm stroke, 22 mm wide pads; fingers reach about 60 mm beyond the body,
    # their tips 25 mm beyond the pads' centres (measured on a 2F-85-class hand in simulation;
    # the first preset's 12 mm made the fingers touch the table: collision.tip_clearance covers
    # +-10 mm of such error).
    "robotiq-2f85": dict(max_opening=0.085, finger_length=0.060, finger_width=0.012,
                         finger_thickness=0.022, tip_depth=0.025, palm_depth=0.090,
                         palm_span=0.150, palm_width=0.075),
    # Franka Emika Panda hand, from pybullet_data's panda.urdf collision meshes (in the frame of
    # its grasp target, 0.105 m in front of the flange): fingertips 7.4 mm beyond the target,
    # fingers 20 mm thick and up to 26 mm wide, the hand body 0.208 x 0.064 m from 39 to 131 mm
    # behind it. Modelled: fingers 47 mm in front of the body (their bases are inside it).
    "franka": dict(max_opening=0.080, finger_length=0.047, finger_width=0.020,
                   finger_thickness=0.020, tip_depth=0.008, palm_depth=0.092,
                   palm_span=0.208, palm_width=0.065),
}


# ---------------------------------------------------------------------------- declaration
@dataclass(frozen=True)
class ParamSpec:
    """What a parameter declares beside its default and help: unit, range ([low, high], ends
    open where asked), choices, kind ("bool", "int", "float", "str", "floats": a list of numbers,
    "box": six numbers, "point": three numbers; by default from the default's type), the CLI flag
    (default ``--name-with-dashes``; None for the default, "" for none), whether None is allowed
    (``optional``) and whether a list may be empty (not when ``nonempty``)."""

    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple | None = None
    kind: str | None = None
    flag: str | None = None
    optional: bool = False
    nonempty: bool = False


def param(default=dataclasses.MISSING, help: str = "", *, default_factory=dataclasses.MISSING,
          **spec):
    """A parameter field: its default (or ``default_factory``), one-line help and ``spec``, the
    fields of :class:`ParamSpec` (an unknown one is a TypeError)."""
    spec = ParamSpec(**spec)
    kind = spec.kind
    if kind is None:
        sample = default if default_factory is dataclasses.MISSING else default_factory()
        kind = ("bool" if isinstance(sample, bool) else "int" if isinstance(sample, int) else
                "float" if isinstance(sample, float) else "str" if isinstance(sample, str) else
                "floats")
    md = dict(help=help, **{**dataclasses.asdict(spec), "kind": kind})
    if default_factory is not dataclasses.MISSING:
        return field(default_factory=default_factory, metadata={"param": md})
    return field(default=default, metadata={"param": md})


MAX_TRANSFORM_OFFSET = 1.0      # m: a "transform" parameter's largest translation
TRANSFORM_SIZES = (0, 6, 7, 16)   # a "transform" parameter: unset, xyz + rpy, xyz + quaternion, 4x4


def transform_from_values(values, name: str = "transform"):
    """The 4x4 rigid transform (numpy float64) of a "transform" parameter's numbers: x y z roll
    pitch yaw (rad; R = Rz(yaw) Ry(pitch) Rx(roll), fixed axes, as ROS's RPY), x y z qx qy qz qw
    (a unit quaternion, scalar last), or 16 numbers (a 4x4 row by row, rotation orthonormal with
    det +1, last row 0 0 0 1). None when ``values`` is empty. Raises InvalidParameter."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return None
    if not np.isfinite(v).all():
        raise InvalidParameter(f"{name} must be finite numbers, got {list(values)}")
    # a TCP within a metre of its flange; angles in radians (degrees or millimetres typed are
    # the usual mistakes, and a hand a kilometre off is one of them)
    offset = v[[3, 7, 11]] if v.size == 16 else v[:3]
    if np.abs(offset).max() > MAX_TRANSFORM_OFFSET:
        raise InvalidParameter(f"{name}: the translation {offset.tolist()} is over "
                               f"{MAX_TRANSFORM_OFFSET:g} m from the origin: give it in metres")
    if v.size == 6 and np.abs(v[3:]).max() > 2 * math.pi:
        raise InvalidParameter(f"{name}: the angles {v[3:].tolist()} exceed 2 pi: roll, pitch "
                               "and yaw are radians")
    T = np.eye(4)
    if v.size == 6:
        T[:3, :3] = Rotation.from_euler("xyz", v[3:]).as_matrix()
        T[:3, 3] = v[:3]
    elif v.size == 7:
        q = v[3:]
        if abs(np.linalg.norm(q) - 1.0) > 1e-3:
            raise InvalidParameter(f"{name}: the quaternion qx qy qz qw must have length 1, got "
                                   f"{np.linalg.norm(q):.6g}")
        T[:3, :3] = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
        T[:3, 3] = v[:3]
    elif v.size == 16:
        T = v.reshape(4, 4)
        R = T[:3, :3]
        if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-9) or \
                np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise InvalidParameter(f"{name}: the 4x4 must be a rigid transform (rotation "
                                   f"orthonormal with det +1, last row 0 0 0 1)")
    else:
        raise InvalidParameter(f"{name} must have 6, 7 or 16 numbers, got {v.size}")
    return T


def _fail(name, what, value):
    raise InvalidParameter(f"{name} must be {what}, got {value!r}")


def _number(name: str, value, md) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(name, "a number", value)
    try:
        shown, value = value, float(value)
    except OverflowError:           # an integer of hundreds of digits
        raise InvalidParameter(f"{name} must be a finite number, got a "
                               f"{len(str(abs(value)))}-digit integer") from None
    low, high = md["low"], md["high"]
    bad_low = low is not None and (value <= low if md["low_open"] else value < low)
    bad_high = high is not None and (value >= high if md["high_open"] else value > high)
    if not math.isfinite(value) and low is None and high is None:
        raise InvalidParameter(f"{name} must be finite numbers, got {shown}")
    if not math.isfinite(value) or bad_low or bad_high:
        lo = "(" if md["low_open"] else "["
        hi = ")" if md["high_open"] else "]"
        raise InvalidParameter(f"{name} must be in {lo}{low if low is not None else '-inf'}, "
                               f"{high if high is not None else 'inf'}{hi}, got {shown}")
    return value


def check_value(name: str, value, md: dict):
    """The value of parameter ``name`` checked against its declaration ``md`` (param's
    metadata), normalised (ints to floats for float parameters, lists to tuples)."""
    kind = md["kind"]
    if value is None:
        if md["optional"]:
            return None
        _fail(name, "given (it has no 'none' value)", value)
    if kind == "bool":
        if not isinstance(value, bool):
            _fail(name, "true or false", value)
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(name, "an integer", value)
        return int(_number(name, value, md))
    if kind == "float":
        return _number(name, value, md)
    if kind == "str":
        if not isinstance(value, str):
            _fail(name, "a string", value)
        if md["choices"] and value not in md["choices"]:
            raise InvalidParameter(f"{name} must be one of {', '.join(md['choices'])}; got {value!r}")
        return value
    # lists of numbers
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        _fail(name, "a list of numbers", value)
    if kind == "transform":
        rows = list(value)
        if len(rows) == 4 and all(hasattr(r, "__iter__") and not isinstance(r, (str, bytes))
                                  for r in rows):
            value = [v for r in rows for v in r]          # a 4x4 given as four rows
    values = tuple(_number(name, v, md) for v in value)
    size = {"box": 6, "point": 3}.get(kind)
    if size is not None and len(values) != size:
        _fail(name, f"{size} numbers", value)
    if kind == "transform" and len(values) not in TRANSFORM_SIZES:
        _fail(name, "empty (not set), x y z roll pitch yaw (6 numbers), x y z qx qy qz qw (7) "
                    "or a 4x4 matrix (16, row by row)", value)
    if not values and md["nonempty"]:
        _fail(name, "a list of at least one number", value)
    return values


class _Group:
    """Base of the parameter groups: checks every declared field once, when built."""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            md = f.metadata.get("param")
            if md is not None:
                object.__setattr__(self, f.name, check_value(f.name, getattr(self, f.name), md))
        self._check()

    def _check(self) -> None:
        """Checks across fields (subclasses)."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


# ---------------------------------------------------------------------------- the groups
@dataclass(frozen=True)
class GripperParams(_Group):
    """The parallel gripper: what pair selection, collision checking and export need.

    ``name`` is a preset (PRESETS: "robotiq-2f85", the default, or "franka") or any label for a
    gripper described field by field (TOML ``[gripper]``). The frame and the boxes the fields
    describe: reach/gripper.py and docs/conventions.md. ``width_margin``: a pair is admissible
    when its width |PiPj| <= (1 - width_margin) * max_opening; the paper's 0.9u is 0.1.
    """

    name: str = param("robotiq-2f85", "gripper preset, or a label for your own (then give every field)",
                      flag="--gripper")
    max_opening: float = param(0.085, "the gripper's maximum opening u", unit="m", low=0.0,
                               low_open=True, high=10.0)
    width_margin: float = param(0.1, "pairs must be <= (1 - width_margin) u wide (eq. 2)", low=0.0,
                                high=1.0, high_open=True)
    min_width: float = param(0.0, "drop pairs narrower than this", unit="m", low=0.0, high=10.0)
    finger_length: float = param(0.060, "a finger's length along the approach, palm to tip", unit="m",
                                 low=0.0, low_open=True, high=10.0)
    finger_width: float = param(0.012, "a finger's extent along the closing axis", unit="m", low=0.0,
                                low_open=True, high=10.0)
    finger_thickness: float = param(0.022, "the pad's width, across the closing axis", unit="m",
                                    low=0.0, low_open=True, high=10.0)
    tip_depth: float = param(0.025, "how far the fingertips reach beyond the pads' centres",
                             unit="m", low=0.0, high=10.0)
    palm_depth: float = param(0.090, "the hand body behind the fingers, along the approach",
                              unit="m", low=0.0, low_open=True, high=10.0)
    palm_span: float = param(0.150, "the hand body along the closing axis", unit="m", low=0.0,
                             low_open=True, high=10.0)
    palm_width: float = param(0.075, "the hand body across the closing axis", unit="m", low=0.0,
                              low_open=True, high=10.0)
    tcp_from_flange: tuple = param((), "the grasp centre in the robot's flange frame, "
                                   "T_flange_tcp: x,y,z,roll,pitch,yaw or x,y,z,qx,qy,qz,qw or "
                                   "16 numbers (4x4, row by row); set: every pose also in the "
                                   "flange frame", unit="m, rad", kind="transform")

    finger_joint: str = param("", "the hand's finger joint as its URDF names it (set: the MoveIt "
                                  "export's postures move it)", flag="--finger-joint")
    joint_open: float = param(0.0, "the finger joint's value at max_opening (the URDF's units)",
                              low=-1e3, high=1e3)
    joint_closed: float = param(0.8, "the finger joint's value with the fingers closed (0 m)",
                                low=-1e3, high=1e3)

    def _check(self):
        if self.tcp_from_flange:
            transform_from_values(self.tcp_from_flange, "tcp_from_flange")
        if self.tip_depth > self.finger_length:
            raise InvalidParameter(f"tip_depth must be in [0, finger_length = {self.finger_length}], "
                                   f"got {self.tip_depth}")
        if self.min_width >= self.max_width:
            raise InvalidParameter(
                f"min_width must be below the largest admissible width {self.max_width:.4g} m, "
                f"got {self.min_width}")

    @property
    def max_width(self) -> float:
        """The widest admissible pair, (1 - width_margin) * max_opening, metres."""
        return (1.0 - self.width_margin) * self.max_opening

    @classmethod
    def preset(cls, name: str, **overrides) -> "GripperParams":
        """A preset gripper (PRESETS), with any field overridden."""
        if name not in PRESETS:
            raise InvalidParameter(f"unknown gripper {name!r}; presets: {', '.join(PRESETS)}")
        return cls(name=name, **{**PRESETS[name], **overrides})


_TILTS_DEG = (0, 15, -15, 30, -30, 45, -45, 60, -60, 75, -75, 90, -90, 180, 165, -165, 150, -150,
              135, -135, 120, -120, 105, -105)


@dataclass(frozen=True)
class CollisionParams(_Group):
    """Reachability (reach/collision.py): the open gripper at the grasp pose and along its
    straight approach must not hit the scene (the support plane, other objects, the object
    itself away from the contacts).

    tilts : approach directions tried, as rotations about the closing axis of the outline
        plane's normal (camera side), in this order; the first collision-free one is taken.
    depth_offsets : once an approach is free at the mid-depth contacts, the grasp is pushed as
        deep as these allow (deepest first) while it stays free; the contacts move with it.
        Deeper grasps put more of the pads on the object; the table plane keeps them off the
        table. Negative values (shallower) are tried, nearest first, only when no approach is
        free at mid-depth, and only while both contacts stay within contact_radius of the cloud.
        Measured in the simulation benchmark (docs/results.md): shallower grasps (up to -0.04)
        dropped more (60.6% against 80.7%); up to 4.5 cm deeper in 5 mm steps: arm mode 89.0%
        against 87.2% with (0.03, 0.02, 0.01, 0).
    tip_clearance : the fingers are checked this much longer at the tip (box clearance included)
        against the table and the points seen beside the object, so that a real hand whose
        fingertips reach up to this much farther than described still clears them. 10 mm, with
        pad_overlap 15 mm, covers a hand +-10 mm off its description (2F-85 preset, seed 21,
        218 simulated trials per cell: hand as described / fingers 10 mm longer / 10 mm shorter):
        5 mm and 10 mm overlap 90.8% / 61.0% / 63.8%; 10 mm and 10 mm 88.5% / 89.9% / 53.2%;
        10 mm and 15 mm 86.2% / 88.5% / 68.3%; the same with the last pass below (the default)
        87.6% / 82.6% / 69.3%. For an object without any grasp the pass is repeated with 5 mm.
    unseen_landing : pairs whose chosen pose lands a pad on more ground the camera did not see
        free (perception/visibility.py) than this fraction are ranked after all the others (1,
        the default: no such tier; the share is still measured and reported, and a fingertip
        that would go down where a neighbour hides the space is rejected either way). In a
        single view the far side below the silhouette is unseen; when an object widens there,
        the fingertip lands on the slope instead of the pad on the contact. At 0.5 (the default
        until session 23) the tier paid on the generated objects of session 4 but, with the
        later ranking, cost on both sets: it takes each pair's shallower poses, whose pads reach
        less far down the object. Paired, 200 trials per cell, won / lost with it off: dev seed
        69000 YCB nominal 5 / 1, friction-0.5 5 / 3, tips-10mm 11 / 2, the usual set nominal
        6 / 2, tips-10mm 10 / 2; held out 70000 YCB 3 / 2, 3 / 1, 5 / 1, the usual set 5 / 4,
        4 / 3; pile grasp success 83.2 -> 84.7% (docs/results.md, session 23).
    landing_room : the same tier for a blind landing close to the open finger: more than half of
        a pad's landing zone (policy.BLIND_SHARE) not seen free, and less than this between the
        pair's contacts and the open fingers, (max_opening - width) / 2 on each side. A fingertip
        goes down beside the last surface the camera saw; where it goes down blind, the object
        may reach on beyond the silhouette (a round side bulging below its limb), and with
        little room the fingertip lands on it (the mustard bottle lying down, 73 mm where the
        outline saw it and 86 mm in truth: 4 of its 25 dev trials "missed, touching" the far
        finger). Dev seed 69000, the hand as docs/example-hand.toml, 200 trials per cell, 8 mm:
        YCB blind with less than 8 mm held 6 of 10, with more 96%; paired, won / lost with the
        tier: results.md, session 37. 0: off.
    shallow_fallback : tried only when no pair has a free grasp with ``depth_offsets``: the
        selection is repeated with these added, so that a grasp with less of the pads on the
        object is returned rather than none (arm mode 89.0% -> 89.9%).
    flat_pass : an object that the shallow fallback finds no grasp on either (flatter than the
        fingertips' 5 mm there: a plate, a plank, scissors lying 8-12 mm high as the camera
        sees them) is searched once more with the fingertips 2 mm above the table (clearance
        included, tip_clearance), so that a hand as described takes it; such grasps come after
        every other grasp of a scene (on the fingertips, clutter.py) and say so (diagnostics
        flat_pass). A hand longer than described meets the table there; one shorter closes
        above the object. Measured (hold, seeds 21, 6000, 9000, 218 trials each): the 6 trials
        with no grasp (random:350, a 12 mm plank; the l-bracket lying on its plate) held 5 of 6
        with the hand as described, and (as before) none with the fingers 10 mm longer or
        shorter.
    prefer_top_down : with a known support plane, try the approaches in order of how straight
        down they point (gravity pulls the object along the fingers, not out between them):
        top-down approaches (within 25 degrees of vertical) succeeded in 98% of simulated
        trials, approaches more than 66 degrees from vertical in 43%.
    top_down_first : the same preference across an object's pairs (method/policy.py): within a
        tier, grasps approached from more than TOP_DOWN_CONE (20 degrees) off straight down come
        after the top-down ones, whatever their score. A pair whose top-down poses all collide
        gets a side approach and keeps its score; on round objects such grasps held 35 of 49
        times, the top-down ones 175 of 176 (pear, can, tennis ball; three seeds, nominal).
        Measured paired (hold, 200 trials per cell, nominal / friction-0.5 / tips-10mm; won-lost):
        YCB dev seed 66000 5-0 / 2-0 / 1-4, held out 67000 4-1 / 3-0 / 2-1 (of the fitting trials
        92.4 -> 94.3% nominal); the usual set (nominal / tips-10mm) 0-2 / 2-1 and 0-1 / 0-3; the
        pile (67000, 50 rounds) 81.4 -> 81.9%, 187 -> 186 cleared. With 10 degrees instead of 20
        (15-degree tilts counted as the side too) the usual set lost 4-11 with shorter fingers.
    closing_sweep : the region each pad sweeps from the open jaw to its contact must hold no
        scene point more than sweep_tolerance outside the object's tangent plane at the contact,
        or the finger meets the object there first (arm mode 80.3% -> 81.7%). Across the pad's
        width the region is the pad grown by ``clearance`` on each side, as the boxes are: a hand
        up to that much larger than described meets with its pads' edges what the sweep of the
        description would miss (a fingertip's corner on a slope beside the pad, which presses
        the object into the table and slides off it on the lift). Measured paired (hold, the
        hand as docs/example-hand.toml, 200 trials per cell, nominal / hand-2mm / hand+2mm,
        won-lost): the usual set, dev seed 69000 3-3 / 1-2 / 2-2, seed 87000 (where its
        failures were found) 2-0 / 6-2 / 3-0, fresh 88000 1-2 / 1-3 / 1-2; YCB 69000 2-1 / 4-1 /
        1-2, fresh 88000 2-1 / 5-0 / 2-3; the flips of a hand described 2 mm off, 33 -> 24 of
        the 1200 usual-set pairs and 21 -> 19 of the 800 YCB pairs of 69000 and 88000; pile
        (50 rounds) 85.4 -> 87.2% of grasps held on 87000, 87.7 -> 89.2% on 88000
        (docs/results.md, session 36).
    pad_overlap : a shallower pose (a negative offset) keeps the contacts at least this far
        inside the fingertips, also on fingers up to 10 mm shorter than described (15 mm). With
        the hand as described, contacts 5 mm from the tips held 77% of 53 simulated grasps, 10 mm
        and more 96% of 160 (seed 11); 10 mm instead of 4: 87.4% -> 92.0% (436 trials, seed 21).
        When an object has no grasp at all, the pass is repeated with 4 mm and the tip clearance
        5 mm (flat objects: the fingertips just above the table); in a scene such grasps come
        after every other grasp (clutter.py).
    pad_check : every strategy's poses must pass the pads' 3D contact test of the robust
        strategy (reach/hold.py, pad_contact): where each finger first touches the object's
        points over its whole inner face (also beyond the outline contact, at the fingertips),
        the touched patch's normals must lie within the contact angle limit and the true width
        within the pair's limits. The paper's ranking is kept; poses failing the test are skipped.
        Off by default: measured (hand mode, combined, nominal cell) 85.8% against 89.4% without
        it on 218 trials of seed 11, 85.1% against 87.4% on 436 trials of seed 21 (no grasp 24
        against 9: it rejects poses on sides the camera saw at a slant).
    min_pad_patch : (m^2) the pads' contact patch (reach/hold.py pad_patch_area: the seen surface
        within 3 mm of where each pad first touches, with the fingers tip_clearance shorter than
        described); poses whose smaller patch is below this lose thin_penalty points among the
        others of their object and tier, and come after the scene's others (clutter.py); the
        search stops looking for larger ones after 2 x top_k such poses. The smaller patch of the chosen grasp predicted the
        outcome with fingers 10 mm shorter (hold, seed 7000: fewer than 3 points 2 of 18 held,
        10-20 points 53 of 56), but ranking by it did not pay: 100 mm^2 (6 points at 4 mm) on
        seed 21 nominal / tips-10mm / tips+10mm 94.5 / 73.4 / 87.2% against 94.0 / 72.5 / 86.7%
        off (11 of 218 grasps changed; most low objects have no pose with a larger patch), and
        with boundary.reachable_only on seed 8000 (unseen) 93.1 / 81.7 / 89.0% against 93.6 /
        83.0 / 87.2% off; planning +9 ms median. Off (0) by default.
    min_touch_inset : (m) where the pads first touch the object (reach/hold.py pad_touch, the
        fingers tip_clearance shorter than described): the middle of the nearer-to-the-tip pad's
        patch should lie at least this far inside the fingertips; a pose below it loses
        thin_penalty points of its ranking score among the others of its object and tier (not of
        the scene: clutter.py). An object that widens towards the table is first touched at the
        pads' lower edge; on fingers shorter than described that edge meets the slope above and
        the squeeze pushes the object out. The executed grasps of seeds 21 and 8000 (408 held
        with the hand as described): with fingers 10 mm shorter, an inset below 4 mm held 66% of
        122, below 6 mm 79% of 248, 6 mm and more 94% of 160. As a hard tier (thin_penalty 0:
        after all the others), seed 21 nominal / tips-10mm / tips+10mm: off 93.6 / 76.6 / 84.4%,
        4 mm 94.0 / 79.4 / 83.9%, 6 mm 93.1 / 82.6 / 84.9%; three seeds (21, 9000, 6000; 654
        trials each) 93.6 / 77.7 / 84.4% -> 92.7 / 81.2 / 83.8%, clutter (hand, seed 3000, 100
        rounds x 5) pile 94.8 -> 94.2%, packed 97.0 -> 96.0%: inside a friction tier the inset
        outranked the friction a grasp needs (the nominal trials lost went to grasps needing
        more). Demoted across the scene's objects as well: 93.2% and 94.3%. 6 mm by default
        (session 13), with the soft thin_penalty.
    thin_penalty : the points of the ranking score (the strategy's, e.g. hold's C) that a pose
        below min_pad_patch or min_touch_inset loses: it comes after the object's others of its
        tier that score less than this below it, and before those lower still. 0: after all of
        them (a hard tier). The default, ANGLE_TOLERANCE (3 points, 5.4 degrees of theta_i +
        theta_j), is the band within which normals estimated from one view cannot tell two pairs
        apart: a first touch near the fingertips decides between grasps the normals cannot tell
        apart, and does not buy a grasp whose contacts need much more friction. Measured with
        min_touch_inset 6 mm (hold, 218 trials per row, nominal / tips-10mm / tips+10mm): seed 21
        93.6 / 76.6 / 84.4% (off) -> 93.6 / 78.9 / 84.4% (won 1, lost 1 / won 5, lost 0 / won 1,
        lost 1), seed 6000 93.6 / 77.1 / 84.4% -> 93.1 / 78.4 / 84.9% (0, 1 / 3, 0 / 1, 0), seed
        9000 93.6 / 79.4 / 84.4% -> 94.0 / 80.7 / 83.9% (three seeds, 654 trials each: 93.6 /
        77.7 / 84.4% -> 93.6 / 79.4 / 84.4%); clutter (hand, seed 3000, 100 rounds x 5) pile
        94.8 -> 94.4% (474/502), declutter 95.8 -> 95.6%, packed 97.0 -> 97.0% (488/503),
        declutter 98.2 -> 98.2%. Grasps carry their measured patch and inset (JSON pad_patch,
        pad_inset) whenever min_touch_inset or min_pad_patch is on.
    """

    enabled: bool = param(True, "check the open gripper and its approach against the scene "
                                "(--no-collision: the paper's plain ranking)", flag="--collision")
    prefer_top_down: bool = param(True, "with a support plane, try the most downward approach first")
    shallow_top_down: bool = param(True, "try shallower near-vertical poses (contacts still on the "
                                   "pads) before steeper tilts")
    closing_sweep: bool = param(True, "check the region each pad sweeps while closing")
    pad_check: bool = param(False, "the pads' first touch in 3D (reach/hold.py) must lie within "
                                  "the contact angle limit and the pair's widths")
    sweep_tolerance: float = param(0.004, "closing sweep: how far outside the contact's tangent "
                                          "plane a point may be", unit="m", low=0.0, high=1.0)
    clearance: float = param(0.003, "margin around the gripper's boxes", unit="m", low=0.0, high=1.0)
    pad_overlap: float = param(0.015, "a shallower pose keeps its contacts at least this far "
                               "inside the fingertips (for an object without any other "
                               "grasp: 4 mm)", unit="m", low=0.0, high=1.0)
    tip_clearance: float = param(0.010, "fingertips kept this far from the table and the seen "
                                 "surfaces (clearance included): covers fingers up to this much "
                                 "longer than described", unit="m", low=0.0, high=1.0)
    flat_pass: bool = param(True, "an object the shallow fallback finds nothing on either is "
                                  "searched once more with the fingertips flat_tip_clearance "
                                  "above the table")
    fallback_pad_overlap: float = param(0.004, "the shallow fallback's pad_overlap (its poses "
                                        "keep the contacts this far inside the fingertips)",
                                        unit="m", low=0.0, high=1.0)
    fallback_tip_clearance: float = param(0.005, "the shallow fallback's tip_clearance", unit="m",
                                          low=0.0, high=1.0)
    flat_tip_clearance: float = param(0.002, "the flat pass's tip_clearance (an object flatter "
                                      "than the fallback's)", unit="m", low=0.0, high=1.0)
    demoted_pool: int = param(2, "demoted poses (min_touch_inset, min_pad_patch) per grasp asked "
                              "for, after which an object's search stops looking for better "
                              "touches", low=1, high=1000)
    min_pad_patch: float = param(0.0, "poses whose smaller pad patch (seen surface the pads "
                                 "press on, fingers tip_clearance shorter) is smaller are demoted "
                                 "by thin_penalty, and come after the scene's others (0 = off)",
                                 unit="m^2", low=0.0, high=1.0)
    min_touch_inset: float = param(0.006, "poses whose pads, tip_clearance shorter, first touch "
                                   "the object less than this inside their tips are demoted by "
                                   "thin_penalty (0 = off)", unit="m", low=0.0, high=1.0)
    thin_penalty: float = param(ANGLE_TOLERANCE, "points of the ranking score a pose below "
                                "min_pad_patch or min_touch_inset loses (0: it comes after all "
                                "the object's others)", low=0.0, high=1000.0)
    top_down_first: bool = param(True, "an object's grasps approached from within 20 degrees of "
                                 "straight down come before its others of the same tier")
    approach_distance: float = param(0.10, "straight approach from the pre-grasp pose", unit="m",
                                     low=0.0, high=10.0)
    retreat_distance: float = param(0.10, "the retreat pose: this far back along the approach "
                                    "from the grasp", unit="m", low=0.0, high=10.0)
    contact_radius: float = param(0.008, "object points this close to a contact are no obstacle",
                                  unit="m", low=0.0, high=1.0)
    tilts: tuple = param(help="approach tilts about the closing axis, tried in order", unit="rad",
                         low=-2 * math.pi, high=2 * math.pi, kind="floats", nonempty=True,
                         default_factory=lambda: tuple(math.radians(a) for a in _TILTS_DEG))
    depth_offsets: tuple = param((0.045, 0.04, 0.035, 0.03, 0.025, 0.02, 0.015, 0.01, 0.005, 0.0),
                                 "grasp depths tried along the approach, deepest first", unit="m",
                                 low=-0.2, high=0.2, kind="floats", nonempty=True)
    shallow_fallback: tuple = param((-0.005, -0.01, -0.015, -0.02, -0.025, -0.03),
                                    "shallower depths tried only when nothing is free (negative)",
                                    unit="m", low=-0.2, high=0.0, high_open=True, kind="floats")
    fill_unseen: bool = param(False, "with a support plane: the space under each object's seen "
                                    "surface that no camera saw free is an obstacle down to the "
                                    "table (perception/visibility.py fill_below)")
    widening: bool = param(False, "with a support plane: reject a pose when the object (its seen "
                                 "points and the space under them) reaches out farther below the "
                                 "fingertips than between the pads (a taper)")
    unseen_landing: float = param(1.0, "largest unseen fraction of a pad's landing zone before a "
                                       "pair is ranked last (1 = off, the default)", low=0.0,
                                  high=1.0)
    landing_room: float = param(0.008, "a pad landing blind (more than half its zone not seen "
                                       "free) with less room than this between its contact and "
                                       "the open finger ranks last (0 = off)", unit="m", low=0.0,
                                high=1.0)
    max_pairs: int = param(400, "pairs, best first, whose approaches are checked before an object "
                                "has no grasp (the shallow fallback checks a quarter of it)",
                           low=1, high=10**6)
    scene_max_pairs: int = param(60, "the same, for each object when a scene's objects are all "
                                     "planned (target best)", low=1, high=10**6)


@dataclass(frozen=True)
class BoundaryParams(_Group):
    """The object's outline (boundary.py).

    concave_ratio : shapely's ``concave_hull`` ratio, relative to the spread of Delaunay edge
        lengths, so it does not depend on the object's size or the cloud's density.
    sections : beyond the paper's one outline, the outlines of this many cross-sections (the
        points within section_thickness / 2 of heights spread evenly from the lowest the
        fingertips go to the object's top; support plane known, outline_plane "support"; on a
        single view's cloud completed down to the table, a section is the footprint of what lies
        above it), their pairs scored and ranked with the outline's (a pair's two contacts on one
        ring), each vertex snapped to the point nearest its section's plane: a bottle's neck, a
        handle or a rim that the footprint hides (a bottle 10 cm wide has no grasp without them,
        its neck with them); each ring is paired on its own. On low objects the sections'
        contacts lie higher than the footprint's, so that a grasp at full depth (fingertips
        tip_clearance above the table) exists where the footprint had only the shallow fallback;
        on tall ones they close above a base that widens. Session 14 (hold, 218 trials per row,
        nominal / tips-10mm / tips+10mm, against sections 0 with the same code): every object
        with 4, seeds 21, 6000 and 12000 (the last not used while developing) 93.6 / 78.9 /
        84.4% -> 94.5 / 80.3 / 91.3%, 93.1 / 78.4 / 84.9% -> 92.2 / 82.1 / 87.6%, 95.0 / 78.0
        / 85.8% -> 94.5 / 81.2 / 87.2% (three seeds: 93.9 / 78.4 / 85.0% -> 93.7 / 81.2 /
        88.7%); as shipped (scene_sections 0, so only frames seen as one object change: 63 of
        218 grasps) seed 12000 95.0 / 78.0 / 85.8% -> 95.4 / 79.4 / 88.5% (won 2, lost 1 /
        10, 7 / 11, 5). With earlier defaults (seeds 21 and 8000) they had measured no gain.
        Median planning per trial 50.9 -> 49.2 ms nominal (seed 12000's runs, the simulations
        on both cores). 4 by default.
    scene_sections : the same when a frame's objects are all planned (target best, several
        objects; also an object the segmentation cut into parts): sections cost about 5 ms per
        object (a 5-object pile frame 132 -> 177 ms median, benchmarks/bench_clutter.py), beyond
        issue 12's 150 ms, so 0 by default (each object's footprint only, as its search is
        shortened to collision.scene_max_pairs).
    reachable_only : with a support plane, the outline is that of the points no lower than the
        fingertips may go (collision.tip_clearance + clearance above the plane): what lies lower
        the pads never touch. Measured with collision.min_pad_patch 100 mm^2 (hold, 218 trials):
        seed 21 nominal / tips-10mm 95.4 / 73.9% against 94.5 / 73.4% without; with seed 8000
        (unseen) see min_pad_patch: no gain. Off by default.
    outline_plane : "support" (default): with a known support plane (scene input), the outline's
        plane is parallel to it through the centroid, so that the outline is the footprint seen
        from above, pairs close horizontally and the approach can come straight down; with no
        known support plane (an object cloud), the principal plane is used. "principal": the
        paper's PCA principal plane. Measured (combined, 218 trials, seed 0): hand mode 76.1% with
        "principal", 85.8% with "support"; arm mode 83.5% and 88.1%. (TOML also accepts the old
        key ``plane`` in ``[boundary]``.)
    mirror : (beyond the paper) before the frame and the outline, the object's points are
        completed by their mirror image about a plane standing on the support plane, when one
        explains the view (perception/completion.py, after Bohg et al. 2011): the far side a
        single camera does not see, on objects symmetric about a vertical plane (a can lying
        down, a pear, a ball). Needs the support plane and the camera's free space (scene
        input); not applied to a recognised object (its model is complete); in a scene, no
        image point is kept next to another object. Without it a lying can's outline ends where
        its seen top ends, and its best pair closes near the top, where the squeeze pushes the
        can up out of the pads. On 35 views of seven YCB objects (dev seed 69000) it completed
        the pear, the can and the ball in 11 of 15 (their added points 0.7-2.0 mm from the true
        surface, median) and the mustard bottle in 3 of 5, and none of the banana, the hammer
        and the drill. Measured paired (hold, 200 trials per cell, won-lost, nominal /
        friction-0.5 / tips-10mm): dev seed 69000 YCB 5-3 / 13-4 / 10-3 (the can 10-0), the
        usual set 3-1 / 1-3 / 6-3; held out 80000 YCB 4-2 / 7-2 / 7-0 (of the trials that fit
        92.3 -> 94.2%, 68.8 -> 72.6%, 67.3 -> 71.2%), the usual set 2-0 / 1-2 / 3-3; held out
        81000 YCB 6-1 / 12-2 / 10-0, the usual set nominal 1-0 (docs/results.md, session 30). It costs 3-4 ms per object (8 ms on 1200 points). On by
        default.
    scene_mirror : the same for each object of a frame of several objects (Euclidean clusters)
        planned whole; the parts that one object was cut into at its creases keep ``mirror``.
        Measured with the mirror on every object (50 rounds of 5, one camera): the pile on seed
        78000 89.7% of grasps held (208/232) against 90.8% (207/228) without, 89.4% of the
        fitting objects cleared against 89.0%; on dev seed 69000 86.4% (190/220) against 86.5%,
        83.0% against 83.0%. No gain, for 3-10 ms per object: off by default.
    """

    hull: str = param("concave", "outline: concave hull (the paper's) or convex hull", choices=HULLS)
    concave_ratio: float = param(0.1, "shapely concave_hull ratio: 0 most concave, 1 convex",
                                 low=0.0, high=1.0)
    outline_plane: str = param("support", "the outline's plane: support (parallel to the table "
                                          "when known) or principal (the paper's)",
                               choices=OUTLINE_PLANES)
    sections: int = param(4, "cross-sections at this many heights above the support plane, "
                             "their pairs ranked with the outline's (0: the one outline)",
                          low=0, high=50)
    scene_sections: int = param(0, "the same, for each object when a scene's objects are all "
                                   "planned (target best, several objects)", low=0, high=50)
    section_thickness: float = param(0.008, "the slab of points each cross-section is the "
                                            "outline of", unit="m", low=0.0, low_open=True,
                                     high=1.0)
    reachable_only: bool = param(False, "with a support plane, the outline leaves out the points "
                                        "below the lowest the fingertips go (the pads never "
                                        "touch them)")
    mirror: bool = param(True, "with a support plane and a single view's free space, complete "
                                "the hidden side by the object's mirror image about a vertical "
                                "plane, when one explains the view (perception/completion.py)")
    scene_mirror: bool = param(False, "the same, for each object when a frame of several "
                                      "objects (Euclidean clusters) is planned whole")


@dataclass(frozen=True)
class NormalParams(_Group):
    """How the boundary normals are estimated (eq. 3, normals.py).

    source : "cloud": PCA of the k nearest neighbours in the object cloud, read at the boundary
        points; "outline": PCA of the outline_k nearest outline vertices, within the outline
        plane; "auto": "cloud" for an object cloud (a whole model, whose surface normals at the
        silhouette lie in the plane), "outline" for an object cut out of a single camera view,
        whose silhouette runs along unseen sides, where the visible surface's normals point
        toward the camera instead.
    """

    source: str = param("auto", "normals from the cloud, the outline, or auto (by input)",
                        choices=NORMAL_SOURCES, flag="--normals")
    k: int = param(30, "neighbours for cloud normals", low=3, high=10_000, flag="--normal-k")
    outline_k: int = param(5, "neighbours along the outline for outline normals", low=3, high=10_000)


@dataclass(frozen=True)
class ScoreParams(_Group):
    """Which score ranks the pairs (eqs. 8, 12, 14).

    strategy : the default "hold" is beyond the paper: C = w_A A + w_B B with B measured from
        the grasp's lever arm, the distance from the grasp centre (the pair's midpoint) to the
        object's estimated centre of mass (reach/hold.py centre_of_mass; for a piece cut from a
        cluster, the farther of its own and the cluster's), on the fixed scale arm_scale: B = 100
        at the centre of mass, 0 from arm_scale on (method/scoring.py lever_arms). The paper's B
        measures the closing line's distance from the centroid, normalised by the largest over
        the candidates: a grasp at one end of a long object whose line passes the centroid
        scores well, and a heavy object held there turns out of the pads. Measured (hand mode,
        40 N, lift 0.25 m, shakes, 200 trials each): on the eight YCB objects the former hold
        (A, and B only among pairs within 3 points of the best A) 77.8% of the trials that fit,
        this one 88.0% (dev seed 62000), with the far grasps' tier (policy.py) 93.0%; held-out
        seed 63000, both together: 82.5% -> 90.3% (16 won, 5 lost); the usual set 93.5% ->
        94.0% (3 won, 2 lost).
        ``--strategy combined|angle|centroid`` give the paper's rankings.
        The far reject (hold, with the collision check): a pair held arm_scale or more from the
        centre of mass on contacts that need more than the safe friction (safe_contact_angle)
        is rejected before its pose search, which it uses up all the same (method/policy.py
        Policy.hopeless): gravity's turn about the grasp and the squeeze on slanted faces draw
        on the same friction. No such
        grasp held in the single-object runs of seeds 69000-71000 (YCB and the usual set,
        nominal and the hand 2 mm off: 0 of 26; far but not slippery 0 of 6, left to the depth
        tier; in piles, whose arms run to a cluster's centre of mass too, far grasps held 4 of
        9, the slippery ones 0 of 2). Paired, seeds 69000 and 72000: YCB 0 won, 0 lost in
        every cell, the usual set unchanged, the pile on 72000 88.9 -> 89.7% (two hopeless
        attempts became "no grasp"); a cracker box lying flat answers "no grasp" with the
        reason instead of a grasp on its edge that dropped (7 of its 25 nominal trials).

    vertical_arm : (strategy hold, with a support plane; 0, off, by default) once a pair's pose
        is found, the height between its grasp centre and the estimated centre of mass
        (method/candidates.py height_arm, reported as the grasp's height_arm) joins its lever
        arm, ``vertical_arm`` times over: the arm becomes hypot(lever_arm, vertical_arm x
        height), and the score loses what B loses by it (policy.py Policy.height_penalty; the
        walk's order of pairs stays). Why it might pay: in a shake the closing line tilts and
        gravity turns the object about it with sin(30 deg) of that height, which only the pads'
        friction over their patch resists; and a pose that the table and the palm stop high on
        an object has less of its pads on it. Within the top five grasps of a frame (YCB, dev
        seed 69000, one held and one not, both from above, 2 mm or more apart in height) the
        lower one held in 52 of 65 such pairs nominal, 66 of 96 at friction 0.5 and 110 of 119
        with fingers 10 mm shorter. Paired on dev seed 69000 (hold, 200 trials per cell;
        won-lost, YCB nominal / friction-0.5 / tips-10mm, then the usual set nominal /
        tips-10mm): 0.5: 0-0 / 5-0 / 2-0, 1-2 / 1-0; 1: 1-0 / 7-1 / 4-1, 3-3 / 3-1; 2: 2-1 /
        8-2 / 8-0, 3-4 / 6-3; 4: 2-3 / 9-4 / 6-2, 3-4 / 9-2. It did not hold up on held-out
        seeds: 2 on seed 73000, every cell of both sets with the preset and the TOML hand
        (nominal, the hand 2 mm off, friction 0.5, fingers 10 mm shorter), won 28, lost 28;
        1 on seed 74000 (YCB and the usual set, preset and TOML hand) won 5, lost 10. Off: a
        rule that does not pay on unseen frames is not added (docs/results.md, session 26).
    max_contact_angle : beyond the paper, a pair is only *returned* when both contact normals
        are within this angle of the closing line: it rejects two points on the same side and
        cuts across a corner, which a parallel gripper holds only with friction mu >= 1. The
        default 0.7 rad (40 deg, mu = 0.84) leaves the paper's pairs untouched; pi/2 disables it.
        Scores (and D in eq. 12) are still computed over every candidate of eq. 2.
    friction : drops grasps that need more, mu_required = tan(max(theta_i, theta_j)) > mu.
    safe_contact_angle : a stated filter beyond the paper, with a safety factor of 2 on friction:
        pairs that need mu_required <= tan(0.38) = 0.4 (half of rubber pads' 0.8 on household
        objects) are taken first, in the strategy's order; the others, in the same order, after
        them (and alone when none of those is reachable). Applies to the collision-checked
        selection: with --no-collision the paper's plain ranking stays. Contact normals come
        from a noisy single view, and the cell's friction varies: in the simulated benchmark
        grasps needing mu > 0.4 held 79% of the time, those needing less 94% (seed 21, 642
        grasps).
    wedge_angle : beyond the paper, with the collision check: a pair whose two contacts slope the
        same way along the pads' width (seen along the approach; a bottle's shoulder, a ball well
        off its middle) by a mean angle above this is rejected before its pose search
        (method/policy.py wedge_friction): the squeeze pushes the object along the pads, toward
        where it narrows, and only friction of tan(mean) holds it. A contact's slope is the
        outline's over the pads' half width on either side of it (method/normals.py
        side_normals), the smaller of the two: beside a box's corner the pad rests on the
        straight side, whatever the point normal at the corner says. Two parallel faces seen askew
        slope opposite ways (mean about 0) and are not wedges. The default is the safe friction
        (0.38 rad, mu 0.4, half of rubber pads' 0.8). On the scanned mustard bottle lying down,
        such grasps across its shoulder held 0 of 31 (dev seed 69000 and three piles;
        docs/results.md, session 28).
    """

    strategy: str = param("hold", "ranking: combined C = w_A A + w_B B, angle A, centroid B "
                          "(the paper's three); hold (default): C with B from the lever arm to "
                          "the estimated centre of mass (method/scoring.py); robust: C weighed "
                          "by the pads' 3D contact, robustness to pose error and gravity "
                          "(reach/hold.py)",
                          choices=STRATEGIES)
    weight_angle: float = param(0.75, "w_A in C = w_A A + w_B B", low=0.0, high=1e6)
    weight_centroid: float = param(0.25, "w_B in C = w_A A + w_B B", low=0.0, high=1e6)
    max_contact_angle: float = param(0.7, "drop pairs with a contact normal farther than this from "
                                          "the closing line", unit="rad", low=0.0, low_open=True,
                                     high=math.pi / 2)
    friction: float | None = param(None, "contact friction coefficient mu: drop grasps needing more",
                                   low=0.0, low_open=True, high=1e6, kind="float", optional=True)
    safe_contact_angle: float = param(0.38, "pairs with both contact normals within this angle of "
                                            "the closing line are returned first, the others after "
                                            "them (pi/2 = off)",
                                      unit="rad", low=0.0, low_open=True, high=math.pi / 2)
    wedge_angle: float = param(0.38, "with the collision check, reject a pair whose two contacts "
                                     "slope the same way along the pads by a mean angle above "
                                     "this: a wedge the squeeze pushes out (pi/2 = off)",
                               unit="rad", low=0.0, low_open=True, high=math.pi / 2)
    robust_pool: int = param(12, "strategy robust: reachable grasps weighed (at least) before the "
                             "best are taken", low=1, high=10**4)
    arm_scale: float = param(0.1, "strategy hold: the lever arm (grasp centre to the estimated "
                             "centre of mass) at which its B falls to 0", unit="m", low=0.0,
                             low_open=True, high=10.0)
    vertical_arm: float = param(0.0, "strategy hold, with a support plane: the share of the "
                                "height between a pose's grasp centre and the centre of mass "
                                "that its lever arm counts, once the pose is known", low=0.0,
                                high=10.0)

    def _check(self):
        if self.weight_angle + self.weight_centroid <= 0:
            raise InvalidParameter("weight_angle and weight_centroid must not both be 0")

    @property
    def contact_angle_limit(self) -> float:
        """The largest admissible contact angle: max_contact_angle, tightened to atan(friction)
        (the friction cone) when a friction coefficient is given."""
        if self.friction is None:
            return self.max_contact_angle
        return min(self.max_contact_angle, math.atan(self.friction))


@dataclass(frozen=True)
class SceneParams(_Group):
    """From a scene to its objects (perception/segmentation.py).

    plane : "auto" removes a support plane if there is one (the default for cloud files),
        "required" fails without one (the default for depth images), "none" skips it.
    target : "best" (default) plans every object and ranks all their grasps in one list
        (clutter.py: objects on top and free of neighbours first); "axis", "largest", "point"
        plan one object.
    split_touching : objects in contact are one Euclidean cluster; a cluster wider than the
        gripper's largest pair is cut at its concave creases (perception/convexity.py, after
        LCCP) and the parts whose boundary says they are one object, or that together still fit
        the gripper, are merged back; in every object a grasp's two contacts lie on one part.
        When that leaves no grasp in the whole scene, every cluster is planned once more as one
        object without parts, with a warning (method/scene.py plan_scene): one object cut in
        two at a crease had each part's grasps blocked by the other part (every "no grasp" on
        a single object that fit the gripper in 600 simulated trials of seed 90000).
    min_part_size : off by default. A 5-object pile's 640x480 frame gives 7 objects for 5 bodies
        (bench_clutter frames, the simulation's body masks: 85 objects for 60 seen bodies, 28 of
        them extra pieces of a body, 17 under 100 points); with 100 it gave 80 (23 pieces), but
        clutter removal did no better (seed 7, 40 rounds: pile 97.5% / 97.0% against 98.0% /
        97.5%, packed 95.6% / 98.0% against 95.6% / 98.5%) nor faster. Most extra pieces are
        their own Euclidean clusters (an occluder cuts the object's view) or large.
    complete : "support" extrudes each object's visible points down to the support plane
        before planning; measured worse (67.0% against 80.7%, 109 trials): overhangs extruded
        to the table make false width and false obstacles.
    """

    max_points: int = param(50_000_000, "a cloud file with more points is refused before it is "
                            "read", unit="points", low=1, high=10**10)
    workspace: tuple | None = param(None, "crop box xmin,ymin,zmin,xmax,ymax,zmax in the scene "
                                          "frame", unit="m", kind="box", optional=True,
                                    low=-1e4, high=1e4)
    voxel_size: float = param(0.004, "voxel grid edge (0 = off)", unit="m", low=0.0, high=1.0)
    plane: str = param("auto", "support plane: auto, required, none", choices=PLANE_MODES)
    plane_distance: float = param(0.006, "RANSAC plane inlier threshold", unit="m", low=0.0,
                                  low_open=True, high=1.0)
    plane_iterations: int = param(200, "RANSAC iterations", low=1, high=1_000_000)
    denoise: str = param("statistical", "outlier removal", choices=DENOISE_METHODS)
    sor_neighbors: int = param(20, "statistical outlier removal: neighbours", low=1, high=10_000)
    sor_std_ratio: float = param(2.0, "statistical outlier removal: std ratio", low=0.0,
                                 low_open=True, high=1e6)
    radius: float = param(0.01, "radius outlier removal: radius", unit="m", low=0.0, low_open=True,
                          high=10.0)
    radius_min_neighbors: int = param(5, "radius outlier removal: min neighbours", low=1, high=10_000)
    cluster_tolerance: float = param(0.012, "Euclidean clustering distance", unit="m", low=0.0,
                                     low_open=True, high=10.0)
    min_cluster_size: int = param(40, "smallest cluster kept", unit="points", low=1, high=10**9)
    max_cluster_size: int = param(1_000_000, "largest cluster kept", unit="points", low=1, high=10**9)
    target: str = param("best", "which object's grasps: best (every object's, one ranked list "
                                "across the scene), or one object: axis (nearest the optical "
                                "axis), largest, point (nearest target_point)", choices=TARGETS)
    target_point: tuple | None = param(None, "with target = point: X,Y,Z", unit="m", kind="point",
                                       optional=True, low=-1e4, high=1e4)
    complete: str = param("none", "extrude objects to the support plane first (none, support)",
                          choices=COMPLETIONS)
    split_touching: bool = param(True, "tell touching objects apart: cut clusters wider than the "
                                       "gripper at concave creases; a grasp's contacts on one part")
    min_part_size: int = param(0, "touching objects: a part cut from a cluster with fewer "
                                  "points joins its most linked neighbouring part (its own "
                                  "contacts kept apart; 0 = off)", unit="points", low=0,
                               high=10**9)
    patch_size: float = param(0.012, "touching objects: the convexity test's patch size", unit="m",
                              low=0.001, high=1.0)
    concavity_tolerance: float = param(0.26, "touching objects: the largest concave bend inside "
                                             "one object", unit="rad", low=0.0, high=math.pi / 2)
    seed: int = param(0, "seeds RANSAC (plane fit, recognition) and the model sampling", low=0,
                      high=SEED_MAX)

    def _check(self):
        if self.workspace is not None and any(self.workspace[k] >= self.workspace[k + 3]
                                              for k in range(3)):
            raise InvalidParameter(f"workspace must be xmin,ymin,zmin,xmax,ymax,zmax with min < max, "
                                   f"got {self.workspace!r}")
        if self.min_cluster_size > self.max_cluster_size:
            raise InvalidParameter("min_cluster_size must not exceed max_cluster_size")
        if self.target == "point" and self.target_point is None:
            raise InvalidParameter("target = point needs target_point = (x, y, z)")


@dataclass(frozen=True)
class RecognitionParams(_Group):
    """Recognition against a model database (recognition/). The database is built at
    ``voxel_size`` (the cache is keyed by it and the seed), and the view is matched at the same
    resolution.

    recheck : how many of the best-fitting models (within 0.15 of the best fitness) get more
        tries while no model yet explains the view (fitness >= 0.98, coverage >= 0.95).
    mutual_filter : keep only mutual FPFH nearest neighbours (measured worse: flat faces share
        features, so mutual matches are rare).
    prefilter : before any registration a model smaller than the view is dropped (the view's
        extent can never exceed the object's diameter); then only the ``prefilter`` models nearest
        by view descriptor (the D2 shape distribution of what a camera sees of each model from 24
        directions) are registered; 0 registers all (registration/_prefilter).
    max_unexplained, max_residual : when a match is the object ("unknown" otherwise, and the
        object planned on its own points). The model must explain the view and the view must
        show the model: (1 - fitness) + (1 - coverage) <= max_unexplained, fitness the share of
        the view within 1.25 voxels of the model, coverage the share of the model's surface that
        would face the camera in the found pose (not hidden behind its own parts) within 2
        voxels of the view; a model that is not the object fits only part of the view (another
        shape) or leaves part of what it would show unseen (a larger one: size is evidence).
        And the view must lie on the model's surface to within the sensor's noise: the RMS of
        the view's inlier distances along the model's normals (the grids' offset along the
        surface taken out) at most max_residual; a wrong shape that fits within the voxel
        distances lies off it systematically. Measured (docs/recognition.md, 5 mm voxels,
        Kinect-like noise at 0.5-0.8 m): right matches unexplained <= 0.13 and residual <=
        2.1 mm; matches of objects outside the catalogue residual >= 2.6 mm. A sensor much
        noisier than that (or views much farther) needs a larger max_residual, or objects are
        reported unknown.
    ransac_iterations : Open3D's RANSAC runs them all (its 0.999 confidence rarely stops it on
        FPFH matches): its time is proportional, 12 ms a run at 5000 against 7 at 2000. On the
        50-model catalogue (bench_recognition.py --catalogue 50, three view seeds, 150 views):
        3000 right in 145 / 150 with 5000 in 145 / 150 and 2000 in 143 / 150; time per object
        median 267-276 ms against 299-320 ms with 5000.
    """

    voxel_size: float = param(0.005, "model and view sampling density", unit="m", low=0.0,
                              low_open=True, high=1.0, flag="--model-voxel-size")
    min_fitness: float = param(0.7, "a match explains at least this fraction of the view",
                               low=0.0, high=1.0)
    max_unexplained: float = param(0.15, "a match leaves at most this much unexplained: the "
                                          "view's share it does not fit plus its own visible "
                                          "surface's share the view does not show", low=0.0,
                                   high=2.0)
    max_residual: float | None = param(None, "a match's RMS distance of the view to the model's "
                                             "surface along its normals (default 0.45 voxel_size)",
                                       unit="m", low=0.0, low_open=True, high=1.0, kind="float",
                                       optional=True)
    max_rmse: float | None = param(None, "a match's largest inlier RMSE (default: voxel_size)",
                                   unit="m", low=0.0, low_open=True, high=1.0, kind="float",
                                   optional=True)
    ransac_iterations: int = param(3000, "RANSAC iterations per run", low=1, high=10**7)
    restarts: int = param(1, "RANSAC runs per model in the first pass", low=1, high=1000)
    recheck: int = param(10, "best-fitting models re-tried while none explains the view", low=0,
                         high=1000)
    axis_hypotheses: bool = param(True, "add the principal-axes pose hypotheses")
    mutual_filter: bool = param(False, "keep only mutual FPFH nearest neighbours")
    prefilter: int = param(8, "register only this many models, the nearest by view descriptor "
                              "(0: every model the size test keeps)", low=0, high=10**6)


@dataclass(frozen=True)
class PlanParams(_Group):
    """Everything :func:`pairgrasp.plan` can be tuned with: the groups, plus

    viewpoint : the sensor position in the cloud's frame; approach axes point from it toward the
        object. Default: the cloud frame's origin (a camera frame's origin is the camera).
    """

    gripper: GripperParams = field(default_factory=GripperParams)
    boundary: BoundaryParams = field(default_factory=BoundaryParams)
    normals: NormalParams = field(default_factory=NormalParams)
    scoring: ScoreParams = field(default_factory=ScoreParams)
    scene: SceneParams = field(default_factory=SceneParams)
    collision: CollisionParams = field(default_factory=CollisionParams)
    recognition: RecognitionParams = field(default_factory=RecognitionParams)
    top_k: int = param(5, "how many grasps to return, best first (a scene's: across its objects)",
                       low=1, high=10**6)
    top_k_per_object: int | None = param(None, "how many grasps each object of a scene gets in "
                                               "its own list (default top_k)", low=1, high=10**6,
                                         kind="int", optional=True)
    viewpoint: tuple = param((0.0, 0.0, 0.0), "sensor position in the cloud's frame X,Y,Z",
                             unit="m", kind="point", low=-1e4, high=1e4)

    def replace(self, **changes: Any) -> "PlanParams":
        """A copy with changes; nested groups take dicts, e.g. ``replace(gripper={"max_opening": 0.1})``.
        The same changes to the same parameters give the same (immutable) object again: a plan
        asks for a few such variants per object, and checking every field each time costs more
        than the rest of a small object's ranking."""
        try:
            key = (self, _frozen(changes))
            out = _REPLACED.get(key)
        except TypeError:                   # an unhashable value (an array): not remembered
            return _replace_nested(self, changes)
        if out is None:
            out = _replace_nested(self, changes)
            if len(_REPLACED) >= 512:
                _REPLACED.clear()
            _REPLACED[key] = out
        return out


_REPLACED: dict = {}


@functools.cache
def default_params() -> "PlanParams":
    """The defaults, built (and every field checked) once: PlanParams is immutable, so the
    calls that are given none share one."""
    return PlanParams()


def _frozen(value):
    """A hashable stand-in for replace()'s changes (a TypeError for what has none)."""
    if isinstance(value, Mapping):
        return ("{}", tuple(sorted((k, _frozen(v)) for k, v in value.items())))
    if isinstance(value, list):
        return ("[]", tuple(_frozen(v) for v in value))
    hash(value)
    return (type(value), value)


GROUPS = {f.name: f.default_factory for f in dataclasses.fields(PlanParams)
          if f.default_factory is not dataclasses.MISSING and "param" not in f.metadata}
ALIASES = {("boundary", "plane"): "outline_plane"}   # old TOML keys still read


def _replace_nested(obj, changes: Mapping[str, Any], where: str = ""):
    if not isinstance(changes, Mapping):
        raise InvalidParameter(f"[{where}] must be a table of parameters, got {changes!r}")
    kwargs = {}
    names = {f.name for f in dataclasses.fields(obj)}
    for key, value in changes.items():
        key = ALIASES.get((where, key), key)
        if key not in names:
            raise InvalidParameter(
                f"unknown parameter {key!r} in {type(obj).__name__}; known: {', '.join(sorted(names))}")
        current = getattr(obj, key)
        if isinstance(current, _Group):
            if not isinstance(value, Mapping):
                raise InvalidParameter(f"{key} must be a table of parameters ([{key}] in TOML), "
                                       f"got {value!r}")
            if isinstance(current, GripperParams) and value.get("name", current.name) != current.name:
                # another gripper by name: start from its preset (if it is one), then the other keys
                name = value["name"]
                missing = [f for f in HAND_GEOMETRY if f not in value]
                if name not in PRESETS and missing:
                    # a hand of the user's own: none of its sizes may silently be a preset's
                    raise InvalidParameter(
                        f"gripper {name!r} is not a preset ({', '.join(PRESETS)}): describe its "
                        f"whole geometry; missing: {', '.join(missing)} (metres, "
                        "docs/conventions.md)")
                base = GripperParams.preset(name) if name in PRESETS else \
                    dataclasses.replace(current, name=check_value("name", name, _md(GripperParams, "name")))
                value = _replace_nested(base, {k: v for k, v in value.items() if k != "name"}, key)
            else:
                value = _replace_nested(current, value, key)
        kwargs[key] = value
    return dataclasses.replace(obj, **kwargs)


def _md(cls, name: str) -> dict:
    return next(f.metadata["param"] for f in dataclasses.fields(cls) if f.name == name)


def params_from_dict(data: Mapping[str, Any], base: PlanParams | None = None) -> PlanParams:
    """PlanParams from a nested mapping (as read from TOML), on top of ``base`` (the defaults)."""
    return _replace_nested(base or PlanParams(), data)


def load_params(path: str | Path, base: PlanParams | None = None) -> PlanParams:
    """Read PlanParams from a TOML file (layout: ``pairgrasp config --dump``)."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise InvalidParameter(f"config file not found: {path}") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InvalidParameter(f"config file {path} cannot be read: {exc}") from None
    return params_from_dict(data, base)


# ---------------------------------------------------------------------------- flags and TOML
def declared() -> list[tuple[str | None, str, dict]]:
    """(group or None, field name, metadata) of every declared parameter: PlanParams' own first
    (TOML wants top-level keys before the tables), then each group's."""
    top = [(None, f.name, f.metadata["param"]) for f in dataclasses.fields(PlanParams)
           if "param" in f.metadata]
    return top + [(group, f.name, f.metadata["param"]) for group, cls in GROUPS.items()
                  for f in dataclasses.fields(cls) if "param" in f.metadata]


def flag_name(name: str, md: dict) -> str:
    return md["flag"] if md["flag"] else "--" + name.replace("_", "-")


def _show(value, md) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, tuple):
        return ",".join(f"{v:.4g}" for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def flag_help(name: str, md: dict, default) -> str:
    if isinstance(default, tuple) and not default:
        return f"{md['help']} (default: not set; {md['unit'] or 'no unit'})".replace("%", "%%")
    unit = f" {md['unit']}" if md["unit"] and default is not None else ""
    return f"{md['help']} (default {_show(default, md)}{unit})".replace("%", "%%")


def _list_type(name: str, md: dict):
    size = {"box": 6, "point": 3}.get(md["kind"])
    sizes = TRANSFORM_SIZES[1:] if md["kind"] == "transform" else None

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(v) for v in text.split(","))
        except ValueError:
            values = ()
        bad = not values or (size is not None and len(values) != size) or \
            (sizes is not None and len(values) not in sizes)
        if bad:
            want = (f"{size} comma-separated numbers" if size else
                    "6, 7 or 16 comma-separated numbers" if sizes else "comma-separated numbers")
            import argparse

            raise argparse.ArgumentTypeError(f"expected {want} ({md['unit'] or 'no unit'}), got {text!r}")
        return values

    return parse


# the flags a command's --help shows (the others: --help-all): the planning basics, the hand
COMMON_FLAGS = {("", "top_k"), ("", "top_k_per_object"), ("", "viewpoint"),
                ("scoring", "strategy"), ("scoring", "friction"), ("collision", "enabled"),
                ("scene", "target"), ("scene", "workspace")}


def add_flags(parser, *, skip: tuple = (), brief: bool = False) -> None:
    """Add every declared parameter's flag to an argparse parser, one argument group per
    parameter group; ``skip``: field names the command declares itself; ``brief``: only
    COMMON_FLAGS and the gripper's are shown in the help (the others still work)."""
    import argparse

    defaults = PlanParams()
    groups = {}
    for group, name, md in declared():
        if name in skip or md["flag"] == "":
            continue
        shown = not brief or group == "gripper" or (group or "", name) in COMMON_FLAGS
        title = f"[{group}] parameters" if group else "planning"
        if title not in groups:
            groups[title] = parser.add_argument_group(title)
        g = groups[title]
        default = getattr(getattr(defaults, group) if group else defaults, name)
        kw = dict(dest=f"{group or ''}__{name}", default=None, help=flag_help(name, md, default))
        kind = md["kind"]
        if kind == "bool":
            kw["action"] = argparse.BooleanOptionalAction
        elif kind == "int":
            kw.update(type=int, metavar="N")
        elif kind == "float":
            kw.update(type=float, metavar={"m": "M", "rad": "RAD"}.get(md["unit"], "X"))
        elif kind == "str":
            if md["choices"]:
                kw["choices"] = md["choices"]
            if group == "gripper" and name == "name":
                kw.update(metavar="NAME", help=f"gripper preset ({', '.join(sorted(PRESETS))}), "
                                              "or a label for your own: then give every field of "
                                              "its geometry (" + ", ".join(HAND_GEOMETRY) + ")")
        else:
            kw["type"] = _list_type(name, md)
            kw["metavar"] = {"box": "XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX", "point": "X,Y,Z"}.get(kind, "V,V,...")
        if not shown:
            kw["help"] = argparse.SUPPRESS
        g.add_argument(flag_name(name, md), **kw)


def params_from_flags(args, base: PlanParams | None = None) -> PlanParams:
    """``base`` with every parameter flag given on the command line laid over it (the gripper
    preset first, so that the other gripper flags refine it)."""
    params = base or PlanParams()
    changes: dict = {}
    for group, field_name, _ in declared():
        value = getattr(args, f"{group or ''}__{field_name}", None)
        if value is None or (group, field_name) == ("gripper", "name"):
            continue
        (changes.setdefault(group, {}) if group else changes)[field_name] = value
    name = getattr(args, "gripper__name", None)
    if name is not None:
        # a preset first, refined by the other gripper flags; a hand of one's own with them all
        hand = changes.pop("gripper", {})
        params = params.replace(gripper={"name": name, **({} if name in PRESETS else hand)})
        if name in PRESETS and hand:
            changes["gripper"] = hand
    return params.replace(**changes) if changes else params


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def dump_toml(params: PlanParams | None = None) -> str:
    """Every parameter as TOML, with its help, unit and range as comments (loadable by
    :func:`load_params`; None values are written commented out)."""
    params = params or PlanParams()
    lines = ["# pairgrasp parameters (pairgrasp config --dump). Lengths in metres, angles in radians.",
             "# Every key is also a command-line flag: see pairgrasp plan --help.", ""]
    current = object()
    for group, name, md in declared():
        if group != current:
            if group is not None:
                lines += ["", f"[{group}]"]
            current = group
        value = getattr(getattr(params, group) if group else params, name)
        note = md["help"] + (f" [{md['unit']}]" if md["unit"] else "")
        if md["choices"]:
            note += f"; one of: {', '.join(md['choices'])}"
        lines.append(f"# {note}")
        lines.append(f"# {name} =  (none: not set)" if value is None else f"{name} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"
