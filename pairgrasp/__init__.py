"""pairgrasp: parallel-gripper grasp planning by normal angle and centroid distance (Zou et al.).

    >>> import pairgrasp
    >>> result = pairgrasp.plan(points, max_opening=0.085)      # points: (N, 3) metres
    >>> result.grasps.poses[0]                                  # best grasp, 4x4, cloud frame
"""
from .config import (BoundaryParams, GripperParams, NormalParams, PlanParams, ScoreParams,
                     load_params)
from .errors import CloudFileError, InvalidCloud, InvalidParameter, NoGraspFound, PairgraspError
from .grasps import GraspSet
from .io import load_cloud, save_cloud
from .planner import PlanResult, plan

__version__ = "0.1.0"

__all__ = [
    "plan", "PlanResult", "GraspSet", "PlanParams", "GripperParams", "BoundaryParams",
    "NormalParams", "ScoreParams", "load_params", "load_cloud", "save_cloud", "PairgraspError",
    "InvalidParameter", "CloudFileError", "InvalidCloud", "NoGraspFound", "__version__",
]
