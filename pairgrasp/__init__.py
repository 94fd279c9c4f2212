"""pairgrasp: parallel-gripper grasp planning by normal angle and centroid distance (Zou et al.).

    >>> import pairgrasp
    >>> result = pairgrasp.plan(points, max_opening=0.085)      # points: (N, 3) metres
    >>> result.grasps.poses[0]                                  # best grasp, 4x4, cloud frame
"""
from .config import (BoundaryParams, GripperParams, NormalParams, PlanParams, SceneParams,
                     ScoreParams, load_params)
from .errors import (CameraError, CloudFileError, InvalidCloud, InvalidParameter, NoGraspFound,
                     PairgraspError, SegmentationError)
from .grasps import GraspSet
from .io import load_cloud, save_cloud
from .planner import PlanResult, plan
from .scene import ScenePlan, plan_scene, scene_from_cloud, scene_from_depth

__version__ = "0.1.0"

__all__ = [
    "plan", "PlanResult", "plan_scene", "ScenePlan", "scene_from_cloud", "scene_from_depth", "GraspSet", "PlanParams", "GripperParams", "BoundaryParams",
    "NormalParams", "ScoreParams", "SceneParams", "load_params", "load_cloud", "save_cloud", "PairgraspError",
    "InvalidParameter", "CloudFileError", "InvalidCloud", "NoGraspFound", "CameraError",
    "SegmentationError", "__version__",
]
