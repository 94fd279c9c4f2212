"""Tuning parameters, grouped in frozen dataclasses with documented defaults.

The same names are used in the Python API, in the TOML configuration file and (with ``-`` for
``_``) in the command-line flags. A TOML file mirrors :class:`PlanParams`::

    top_k = 5
    viewpoint = [0.0, 0.0, 0.0]

    [gripper]
    max_opening = 0.085      # m
    width_margin = 0.1       # pairs must be <= (1 - width_margin) * max_opening wide (eq. 2)

    [boundary]
    hull = "concave"         # or "convex"
    concave_ratio = 0.1

    [normals]
    source = "cloud"         # or "outline"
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
NORMAL_SOURCES = ("cloud", "outline")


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
    """The parallel gripper, as far as pair selection needs it.

    max_opening : float, metres. The largest distance between the fingers (u in eq. 2).
    width_margin : float in [0, 1). Safety margin: a pair is admissible when its width
        |PiPj| <= (1 - width_margin) * max_opening; the paper's 0.9u is width_margin = 0.1.
    min_width : float, metres. Pairs narrower than this are dropped (0 keeps every pair of
        distinct points; zero-length pairs are always dropped).
    """

    max_opening: float = 0.085
    width_margin: float = 0.1
    min_width: float = 0.0

    def __post_init__(self):
        _check_range("max_opening", self.max_opening, 0.0, math.inf, low_open=True, high_open=True)
        _check_range("width_margin", self.width_margin, 0.0, 1.0, high_open=True)
        _check_range("min_width", self.min_width, 0.0, math.inf, high_open=True)
        if self.min_width >= self.max_width:
            raise InvalidParameter(
                f"min_width must be below the largest admissible width {self.max_width:.4g} m, "
                f"got {self.min_width}"
            )

    @property
    def max_width(self) -> float:
        """The widest admissible pair, (1 - width_margin) * max_opening, metres."""
        return (1.0 - self.width_margin) * self.max_opening


@dataclass(frozen=True)
class BoundaryParams:
    """The object's outline in its principal plane.

    hull : "concave" (default, the paper's choice) or "convex".
    concave_ratio : float in [0, 1]. shapely's ``concave_hull`` ratio: 0 is the most concave
        outline, 1 the convex hull. Relative to the spread of Delaunay edge lengths, so it does not
        depend on the object's size or the cloud's density.
    """

    hull: str = "concave"
    concave_ratio: float = 0.1

    def __post_init__(self):
        _check_choice("hull", self.hull, HULLS)
        _check_range("concave_ratio", self.concave_ratio, 0.0, 1.0)


@dataclass(frozen=True)
class NormalParams:
    """How the boundary normals are estimated (eq. 3).

    source : "cloud" (default): PCA of the k nearest neighbours in the full object cloud, read at
        the boundary points; "outline": PCA of the k nearest outline vertices, within the
        principal plane.
    k : int >= 3. Neighbourhood size in the cloud (source "cloud").
    outline_k : int >= 3. Neighbourhood size along the outline (source "outline"); small,
        because outline vertices are sparse and a wide window rounds off corners.
    """

    source: str = "cloud"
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
    """

    strategy: str = "combined"
    weight_angle: float = 0.75
    weight_centroid: float = 0.25
    max_contact_angle: float = 0.7

    def __post_init__(self):
        _check_choice("strategy", self.strategy, STRATEGIES)
        _check_range("weight_angle", self.weight_angle, 0.0, math.inf, high_open=True)
        _check_range("weight_centroid", self.weight_centroid, 0.0, math.inf, high_open=True)
        _check_range("max_contact_angle", self.max_contact_angle, 0.0, math.pi / 2, low_open=True)
        if self.weight_angle + self.weight_centroid <= 0:
            raise InvalidParameter("weight_angle and weight_centroid must not both be 0")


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


_GROUPS = {"gripper": GripperParams, "boundary": BoundaryParams, "normals": NormalParams,
           "scoring": ScoreParams}


def _replace_nested(obj, changes: Mapping[str, Any]):
    kwargs = {}
    names = {f.name for f in dataclasses.fields(obj)}
    for key, value in changes.items():
        if key not in names:
            raise InvalidParameter(
                f"unknown parameter {key!r} in {type(obj).__name__}; known: {', '.join(sorted(names))}"
            )
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current) and isinstance(value, Mapping):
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
