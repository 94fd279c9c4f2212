"""One exception family for pairgrasp.

Every error the library raises on purpose derives from :class:`PairgraspError`, so a caller (and
the command-line program) can catch the family in one place. Wrong *values* also derive from
``ValueError`` so that generic code that catches ``ValueError`` keeps working.
"""
from __future__ import annotations


class PairgraspError(Exception):
    """Base class of every error raised on purpose by pairgrasp."""


class InvalidParameter(PairgraspError, ValueError):
    """A tuning parameter is out of its allowed range (the message names it, the range, the value)."""


class CloudFileError(PairgraspError, ValueError):
    """A cloud file is missing, unreadable, empty, or of an unknown format."""


class InvalidCloud(PairgraspError, ValueError):
    """Point data of the wrong shape, with too few finite points, or degenerate (e.g. collinear)."""


class NoGraspFound(PairgraspError):
    """The planner found no admissible pair; the message says why (e.g. the object is too wide)."""


class CameraError(PairgraspError, ValueError):
    """Camera data that cannot be used: intrinsics missing or not matching the image, a depth image
    without any reading, an extrinsic that is not a rigid transform."""


class SegmentationError(PairgraspError):
    """The scene could not be reduced to a target object (no support plane where one is required,
    no cluster left); the message gives the counts per stage."""
