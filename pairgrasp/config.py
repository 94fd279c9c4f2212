"""Tuning parameters, grouped in frozen dataclasses with documented defaults.

The same names are used in the Python API, in the TOML configuration file and (with ``-`` for
``_``) in the command-line flags. A TOML file mirrors :class:`PlanParams`::

    top_k = 5
    viewpoint = [0.0, 0.0, 0.0]

    [gripper]                # a preset's values (robotiq-2f85 here), or any gripper's
    name = "robotiq-2f85"
    max_opening = 0.085      # m
    width_margin = 0.1       # pairs must be <= (1 - width_margin) * max_opening wide (eq. 2)
    finger_length = 0.060
    finger_width = 0.012     # along the closing axis
    finger_thickness = 0.022 # pad width
    tip_depth = 0.012        # fingertips beyond the grasp centre
    palm_depth = 0.090
    palm_span = 0.150
    palm_width = 0.075

    [collision]
    enabled = true
    clearance = 0.003
    approach_distance = 0.10

    [boundary]
    hull = "concave"         # or "convex"
    concave_ratio = 0.1

    [normals]
    source = "auto"          # "cloud" (object clouds) or "outline" (single views) by input; or set one
    k = 30
    outline_k = 5

    [scoring]
    strategy = "combined"    # or "angle", "centroid"
    weight_angle = 0.75
    weight_centroid = 0.25

All lengths are metres.
"""
from __future__ import annotations

import dataclasses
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

STRATEGIES = ("combined", "angle", "centroid")
HULLS = ("concave", "convex")
NORMAL_SOURCES = ("auto", "cloud", "outline")


def _check_range(name: str, value: float, low: float, high: float, *, low_open=False, high_open=False):
    """Raise InvalidParameter unless low <= value <= high (bounds open where asked)."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InvalidParameter(f"{name} must be a number, got {value!r}") from None
    bad_low = value <= low if low_open else value < low
    bad_high = value >= high if high_open else value > high
    if not math.isfinite(value) or bad_low or bad_high:
        lo = "(" if low_open else "["
        hi = ")" if high_open else "]"
        raise InvalidParameter(f"{name} must be in {lo}{low}, {high}{hi}, got {value}")


def _check_choice(name: str, value: str, choices: tuple[str, ...]):
    if value not in choices:
        raise InvalidParameter(f"{name} must be one of {', '.join(choices)}; got {value!r}")


@dataclass(frozen=True)
class GripperParams:
    """The parallel gripper: what pair selection, collision checking and export need.

    name : a preset ("robotiq-2f85", the default, or "franka"; see gripper.py) or any label for a
        gripper described field by field (TOML ``[gripper]``).
    max_opening : float, metres. The largest distance between the fingers (u in eq. 2).
    width_margin : float in [0, 1). Safety margin: a pair is admissible when its width
        |PiPj| <= (1 - width_margin) * max_opening; the paper's 0.9u is width_margin = 0.1.
    min_width : float, metres. Pairs narrower than this are dropped (0 keeps every pair of
        distinct points; zero-length pairs are always dropped).
    finger_length : metres, along the approach, from the palm to the fingertip.
    finger_width : metres, a finger's extent along the closing axis.
    finger_thickness : metres, the pad's width (across the closing axis, gripper y).
    tip_depth : metres, how far the fingertips reach beyond the pads' centres (the grasp centre).
    palm_depth, palm_span, palm_width : metres, the hand body behind the fingers along z, x, y.
    """

    name: str = "robotiq-2f85"
    max_opening: float = 0.085
    width_margin: float = 0.1
    min_width: float = 0.0
    finger_length: float = 0.060
    finger_width: float = 0.012
    finger_thickness: float = 0.022
    tip_depth: float = 0.012
    palm_depth: float = 0.090
    palm_span: float = 0.150
    palm_width: float = 0.075

    def __post_init__(self):
        _check_range("max_opening", self.max_opening, 0.0, math.inf, low_open=True, high_open=True)
        _check_range("width_margin", self.width_margin, 0.0, 1.0, high_open=True)
        _check_range("min_width", self.min_width, 0.0, math.inf, high_open=True)
        for name in ("finger_length", "finger_width", "finger_thickness", "palm_depth",
                     "palm_span", "palm_width"):
            _check_range(name, getattr(self, name), 0.0, 10.0, low_open=True)
        _check_range("tip_depth", self.tip_depth, 0.0, self.finger_length)
        if self.min_width >= self.max_width:
            raise InvalidParameter(
                f"min_width must be below the largest admissible width {self.max_width:.4g} m, "
                f"got {self.min_width}"
            )

    @property
    def max_width(self) -> float:
        """The widest admissible pair, (1 - width_margin) * max_opening, metres."""
        return (1.0 - self.width_margin) * self.max_opening

    @classmethod
    def preset(cls, name: str, **overrides) -> "GripperParams":
        """A preset gripper (gripper.PRESETS), with any field overridden."""
        from .gripper import PRESETS

        if name not in PRESETS:
            raise InvalidParameter(f"unknown gripper {name!r}; presets: {', '.join(PRESETS)}")
        return cls(name=name, **{**PRESETS[name], **overrides})


@dataclass(frozen=True)
class CollisionParams:
    """Reachability (collision.py): the open gripper at the grasp pose and along its straight
    approach must not hit the scene (the support plane, other objects, the object itself away from
    the contacts).

    enabled : check at all (False gives the paper's plain ranking).
    clearance : metres added around the gripper's boxes.
    approach_distance : metres, the straight approach from the pre-grasp pose.
    contact_radius : metres; object points this close to a contact are not obstacles.
    tilts : radians, approach directions tried, as rotations about the closing axis of the
        principal plane's normal (camera side): tried in this order, the first collision-free one
        is taken. The default tries 0, then +-15 ... +-90 degrees, then the opposite side.
    depth_offsets : metres along the approach: once an approach is free at the mid-depth
        contacts, the grasp is pushed as deep as these allow (deepest first) while it stays free;
        the contacts move with it. Deeper grasps put more of the pads on the object, and the
        collision test (the table plane included) keeps them off the table. Negative values
        (shallower) are tried, nearest first, only when no approach is free at mid-depth, and
        only while both contacts stay within contact_radius of the cloud. Measured in the
        simulation benchmark (hand mode, 218 trials, seed 0; see the README): shallower grasps
        (up to -0.04) dropped more: 60.6% against 80.7% (109 trials, seed 100). The default
        goes up to 4.5 cm deeper in 5 mm steps: arm mode 89.0% against 87.2% with (0.03, 0.02,
        0.01, 0); hand mode 85.8% with either (combined, 218 trials, seed 0).
    unseen_landing : the largest fraction, in [0, 1], of either pad's landing zone (just outside
        its contact, across the pad, from the contact's height to the fingertip) that the camera
        may not have seen free (single views: a depth image, or a cloud with its camera pose;
        see visibility.py); 1 turns the test off.
        In a single view the far side below the silhouette is unseen, and when an object widens
        there, the fingertip lands on the slope instead of the pad on the contact and the object
        squeezes out on lift. Pairs whose chosen pose lands on more unseen ground than this are
        ranked after all the others (in their own score order), not dropped. Measured in the
        arm-mode simulation (combined, 218 trials): see the README.
    shallow_fallback : metres (negative: shallower), tried only when no pair has a free grasp
        with ``depth_offsets``: the selection is repeated with these added, so that a grasp
        with less of the pads on the object (e.g. high on an upright part whose lower half
        stands among other parts) is returned rather than none. Measured in the arm-mode
        simulation (combined, 218 trials, seed 0): 4 "no grasp" became 2 successes and 2 drops
        (89.0% -> 89.9%).
    prefer_top_down : when the support plane is known (scene input), try the approaches in order
        of how straight down they point (gravity then pulls the object along the fingers, not
        out between them) rather than in the order of ``tilts``. Measured in the arm-mode
        simulation: top-down approaches (within 25 degrees of vertical) succeeded in 98% of
        trials, approaches more than 66 degrees from vertical in 43%.
    closing_sweep : also check the fingers' closing: the region each pad sweeps from the open
        jaw to its contact (the pad's thickness and length) must hold no scene point more than
        sweep_tolerance metres outside the object's tangent plane at the contact (the plane
        through the contact, normal to its outward normal), or the finger meets the object there
        first and the grasp closes wider, elsewhere, than planned. Measured (combined, 218
        trials, seed 0): arm mode 80.3% without any sweep check, 81.7% with it (before the
        support-plane outline).
    """

    enabled: bool = True
    prefer_top_down: bool = True
    closing_sweep: bool = True
    sweep_tolerance: float = 0.004
    clearance: float = 0.003
    approach_distance: float = 0.10
    contact_radius: float = 0.008
    tilts: tuple = tuple(math.radians(a) for a in (
        0, 15, -15, 30, -30, 45, -45, 60, -60, 75, -75, 90, -90, 180, 165, -165, 150, -150,
        135, -135, 120, -120, 105, -105))
    depth_offsets: tuple = (0.045, 0.04, 0.035, 0.03, 0.025, 0.02, 0.015, 0.01, 0.005, 0.0)
    shallow_fallback: tuple = (-0.005, -0.01, -0.015, -0.02, -0.025, -0.03)
    unseen_landing: float = 0.5

    def __post_init__(self):
        _check_range("clearance", self.clearance, 0.0, 1.0)
        _check_range("approach_distance", self.approach_distance, 0.0, 10.0)
        _check_range("contact_radius", self.contact_radius, 0.0, 1.0)
        _check_range("sweep_tolerance", self.sweep_tolerance, 0.0, 1.0)
        _check_range("unseen_landing", self.unseen_landing, 0.0, 1.0)
        try:
            tilts = tuple(float(t) for t in self.tilts)
        except (TypeError, ValueError):
            raise InvalidParameter(f"tilts must be a list of angles in radians, got {self.tilts!r}") from None
        if not tilts:
            raise InvalidParameter("tilts must hold at least one angle")
        object.__setattr__(self, "tilts", tilts)
        try:
            offsets = tuple(float(r) for r in self.depth_offsets)
        except (TypeError, ValueError):
            raise InvalidParameter(f"depth_offsets must be a list of distances, got {self.depth_offsets!r}") from None
        if not offsets or any(not math.isfinite(r) or abs(r) > 0.2 for r in offsets):
            raise InvalidParameter(f"depth_offsets must be distances within +-0.2 m, got {self.depth_offsets!r}")
        object.__setattr__(self, "depth_offsets", offsets)
        try:
            fallback = tuple(float(r) for r in self.shallow_fallback)
        except (TypeError, ValueError):
            raise InvalidParameter(f"shallow_fallback must be a list of distances, got {self.shallow_fallback!r}") from None
        if any(not (-0.2 <= r < 0.0) for r in fallback):
            raise InvalidParameter(f"shallow_fallback must be negative distances within -0.2 m, got {self.shallow_fallback!r}")
        object.__setattr__(self, "shallow_fallback", fallback)


@dataclass(frozen=True)
class BoundaryParams:
    """The object's outline in its principal plane.

    hull : "concave" (default, the paper's choice) or "convex".
    concave_ratio : float in [0, 1]. shapely's ``concave_hull`` ratio: 0 is the most concave
        outline, 1 the convex hull. Relative to the spread of Delaunay edge lengths, so it does not
        depend on the object's size or the cloud's density.
    plane : "support" (default) or "principal" (the paper's: the PCA principal plane). With
        "support", when the support plane is known (scene input), the outline's plane is parallel
        to it through the centroid, so that the outline is the footprint seen from above, pairs
        close horizontally and the approach can come straight down (frame.support_frame); with
        no known support plane (an object cloud), the principal plane is used. Measured in the
        simulation benchmark (combined, 218 trials, seed 0): hand mode 76.1% with "principal",
        85.8% with "support"; arm mode 83.5% and 88.1%. An oblique single view tilts the
        principal plane, and its tilted closing lines left many lying objects with no
        collision-free grasp.
    """

    hull: str = "concave"
    concave_ratio: float = 0.1
    plane: str = "support"

    def __post_init__(self):
        _check_choice("hull", self.hull, HULLS)
        _check_choice("plane", self.plane, ("principal", "support"))
        _check_range("concave_ratio", self.concave_ratio, 0.0, 1.0)


@dataclass(frozen=True)
class NormalParams:
    """How the boundary normals are estimated (eq. 3).

    source : "cloud": PCA of the k nearest neighbours in the full object cloud, read at the
        boundary points; "outline": PCA of the outline_k nearest outline vertices, within the
        principal plane; "auto" (default): "cloud" for an object cloud (a whole model, whose
        surface normals at the silhouette lie in the plane), "outline" for an object cut out of
        a single camera view (scene input), whose silhouette runs along the unseen sides, where
        the visible surface's normals point toward the camera instead.
    k : int >= 3. Neighbourhood size in the cloud (source "cloud").
    outline_k : int >= 3. Neighbourhood size along the outline (source "outline"); small,
        because outline vertices are sparse and a wide window rounds off corners.
    """

    source: str = "auto"
    k: int = 30
    outline_k: int = 5

    def __post_init__(self):
        _check_choice("normals source", self.source, NORMAL_SOURCES)
        for name in ("k", "outline_k"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 3:
                raise InvalidParameter(f"normals {name} must be an integer >= 3, got {value!r}")


@dataclass(frozen=True)
class ScoreParams:
    """Which score ranks the pairs (eqs. 8, 12, 14).

    strategy : "combined" (C = weight_angle * A + weight_centroid * B), "angle" (A) or
        "centroid" (B).
    weight_angle, weight_centroid : float >= 0, not both 0. The paper's 0.75 and 0.25.
    max_contact_angle : float, radians, in (0, pi/2]. A pair is only *returned* when both contact
        normals are within this angle of the closing line (theta_i, theta_j <= it). Beyond the
        paper: it rejects pairs that are no grasp at all - two points on the same side
        (theta ~ pi/2) and cuts across a corner (theta_i + theta_j ~ pi/2, so one is >= pi/4),
        which a parallel gripper holds only with friction mu >= tan(theta) >= 1. The default
        0.7 rad (40 deg, mu = 0.84) leaves the paper's pairs (theta < 0.05 rad) untouched; pi/2
        disables it. Scores (and D in eq. 12) are still computed over every candidate of eq. 2.
    friction : float or None. The friction coefficient mu at the contacts: drops grasps that need
        more, mu_required = tan(max(theta_i, theta_j)) > mu.
    """

    strategy: str = "combined"
    weight_angle: float = 0.75
    weight_centroid: float = 0.25
    max_contact_angle: float = 0.7
    friction: float | None = None

    def __post_init__(self):
        _check_choice("strategy", self.strategy, STRATEGIES)
        _check_range("weight_angle", self.weight_angle, 0.0, math.inf, high_open=True)
        _check_range("weight_centroid", self.weight_centroid, 0.0, math.inf, high_open=True)
        _check_range("max_contact_angle", self.max_contact_angle, 0.0, math.pi / 2, low_open=True)
        if self.friction is not None:
            _check_range("friction", self.friction, 0.0, math.inf, low_open=True, high_open=True)

    @property
    def contact_angle_limit(self) -> float:
        """The largest admissible contact angle: max_contact_angle, tightened to atan(friction)
        (the friction cone) when a friction coefficient is given."""
        if self.friction is None:
            return self.max_contact_angle
        return min(self.max_contact_angle, math.atan(self.friction))
        if self.weight_angle + self.weight_centroid <= 0:
            raise InvalidParameter("weight_angle and weight_centroid must not both be 0")


DENOISE_METHODS = ("statistical", "radius", "both", "none")
PLANE_MODES = ("auto", "required", "none")
TARGETS = ("axis", "largest", "point")


@dataclass(frozen=True)
class SceneParams:
    """From a scene to the target object (segmentation.py). Lengths in metres.

    workspace : (xmin, ymin, zmin, xmax, ymax, zmax) or None: crop box in the scene frame.
    voxel_size : voxel edge for downsampling (0 = off).
    plane : "auto" (remove a support plane if there is one: the default for cloud files),
        "required" (fail if there is none: the default for depth images), "none".
    plane_distance : RANSAC inlier threshold; points up to this far above the plane go with it.
    plane_iterations : RANSAC iterations.
    denoise : "statistical", "radius", "both" or "none".
    sor_neighbors, sor_std_ratio : statistical outlier removal.
    radius, radius_min_neighbors : radius outlier removal.
    cluster_tolerance : Euclidean clustering distance.
    min_cluster_size, max_cluster_size : points per kept cluster.
    target : "axis" (nearest the camera's optical axis), "largest", "point" (nearest target_point).
    target_point : (3,) for target = "point".
    complete : "none" (default): plan on the visible points; "support": extrude each object's
        visible points down to the support plane first (segmentation.complete_to_support), so
        its centroid and mid-depth are the volume's, not the visible skin's. Measured in the
        simulation benchmark (109 trials, seed 100): 67.0% success with "support", 80.7% without
        (overhangs extruded to the table make false width and false obstacles).
    seed : seeds RANSAC.
    """

    workspace: tuple | None = None
    voxel_size: float = 0.004
    plane: str = "auto"
    plane_distance: float = 0.006
    plane_iterations: int = 200
    denoise: str = "statistical"
    sor_neighbors: int = 20
    sor_std_ratio: float = 2.0
    radius: float = 0.01
    radius_min_neighbors: int = 5
    cluster_tolerance: float = 0.012
    min_cluster_size: int = 40
    max_cluster_size: int = 1_000_000
    target: str = "axis"
    target_point: tuple | None = None
    complete: str = "none"
    seed: int = 0

    def __post_init__(self):
        if self.workspace is not None:
            try:
                ws = tuple(float(v) for v in self.workspace)
            except (TypeError, ValueError):
                raise InvalidParameter(f"workspace must be six numbers, got {self.workspace!r}") from None
            if len(ws) != 6 or not all(math.isfinite(v) for v in ws) or any(
                    ws[k] >= ws[k + 3] for k in range(3)):
                raise InvalidParameter(
                    f"workspace must be xmin,ymin,zmin,xmax,ymax,zmax with min < max, got {self.workspace!r}")
            object.__setattr__(self, "workspace", ws)
        _check_range("voxel_size", self.voxel_size, 0.0, 1.0)
        _check_choice("plane", self.plane, PLANE_MODES)
        _check_range("plane_distance", self.plane_distance, 0.0, 1.0, low_open=True)
        _check_choice("denoise", self.denoise, DENOISE_METHODS)
        _check_range("sor_std_ratio", self.sor_std_ratio, 0.0, math.inf, low_open=True, high_open=True)
        _check_range("radius", self.radius, 0.0, 10.0, low_open=True)
        _check_range("cluster_tolerance", self.cluster_tolerance, 0.0, 10.0, low_open=True)
        for name in ("plane_iterations", "sor_neighbors", "radius_min_neighbors", "min_cluster_size",
                     "max_cluster_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InvalidParameter(f"{name} must be an integer >= 1, got {v!r}")
        if self.min_cluster_size > self.max_cluster_size:
            raise InvalidParameter("min_cluster_size must not exceed max_cluster_size")
        _check_choice("target", self.target, TARGETS)
        _check_choice("complete", self.complete, ("support", "none"))
        if self.target == "point":
            if self.target_point is None or len(tuple(self.target_point)) != 3:
                raise InvalidParameter("target = point needs target_point = (x, y, z)")
            object.__setattr__(self, "target_point", tuple(float(v) for v in self.target_point))


@dataclass(frozen=True)
class PlanParams:
    """Everything :func:`pairgrasp.plan` can be tuned with.

    top_k : int >= 1. How many grasps to return, best first.
    viewpoint : (3,) float, metres, in the cloud's frame. The sensor position; approach axes point
        from it toward the object. Default: the cloud frame's origin (a camera frame's origin is
        the camera).
    """

    gripper: GripperParams = field(default_factory=GripperParams)
    boundary: BoundaryParams = field(default_factory=BoundaryParams)
    normals: NormalParams = field(default_factory=NormalParams)
    scoring: ScoreParams = field(default_factory=ScoreParams)
    scene: SceneParams = field(default_factory=SceneParams)
    collision: CollisionParams = field(default_factory=CollisionParams)
    top_k: int = 5
    viewpoint: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if isinstance(self.top_k, bool) or not isinstance(self.top_k, int) or self.top_k < 1:
            raise InvalidParameter(f"top_k must be an integer >= 1, got {self.top_k!r}")
        try:
            vp = tuple(float(v) for v in self.viewpoint)
        except (TypeError, ValueError):
            raise InvalidParameter(f"viewpoint must be three numbers, got {self.viewpoint!r}") from None
        if len(vp) != 3 or not all(math.isfinite(v) for v in vp):
            raise InvalidParameter(f"viewpoint must be three finite numbers, got {self.viewpoint!r}")
        object.__setattr__(self, "viewpoint", vp)

    def replace(self, **changes: Any) -> "PlanParams":
        """A copy with changes; nested groups take dicts, e.g. ``replace(gripper={"max_opening": 0.1})``."""
        return _replace_nested(self, changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _replace_nested(obj, changes: Mapping[str, Any]):
    kwargs = {}
    names = {f.name for f in dataclasses.fields(obj)}
    for key, value in changes.items():
        if key not in names:
            raise InvalidParameter(
                f"unknown parameter {key!r} in {type(obj).__name__}; known: {', '.join(sorted(names))}"
            )
        current = getattr(obj, key)
        if isinstance(current, GripperParams) and isinstance(value, Mapping) and \
                value.get("name", current.name) != current.name:
            # another gripper by name: start from its preset (if it is one), then the other keys
            from .gripper import PRESETS

            name = value["name"]
            base = GripperParams.preset(name) if name in PRESETS else dataclasses.replace(current, name=name)
            value = _replace_nested(base, {k: v for k, v in value.items() if k != "name"})
        elif dataclasses.is_dataclass(current) and isinstance(value, Mapping):
            value = _replace_nested(current, value)
        kwargs[key] = value
    return dataclasses.replace(obj, **kwargs)


def params_from_dict(data: Mapping[str, Any], base: PlanParams | None = None) -> PlanParams:
    """PlanParams from a nested mapping (as read from TOML), on top of ``base`` (the defaults)."""
    return _replace_nested(base or PlanParams(), data)


def load_params(path: str | Path, base: PlanParams | None = None) -> PlanParams:
    """Read PlanParams from a TOML file (see the module docstring for its layout)."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise InvalidParameter(f"config file not found: {path}") from None
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise InvalidParameter(f"config file {path} cannot be read: {exc}") from None
    return params_from_dict(data, base)
