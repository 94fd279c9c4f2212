"""pairgrasp: parallel-gripper grasp planning by normal angle and centroid distance (Zou et al.).

    >>> import pairgrasp
    >>> result = pairgrasp.plan(points, max_opening=0.085)      # points: (N, 3) metres
    >>> result.grasps.poses[0]                                  # best grasp, 4x4, cloud frame

The packages follow the pipeline: perception/ (camera, cloud files, segmentation), method/ (the
paper's steps on one object), reach/ (gripper geometry, collision), recognition/ (model database,
SAC-IA + ICP), scene.py (the scene driver), output/ (JSON, exports, figures), synthetic/ (built-in
objects and scenes), sim/ (pybullet verification), cli.py.
"""
from .config import (BoundaryParams, CollisionParams, GripperParams, NormalParams, PlanParams,
                     RecognitionParams, SceneParams, ScoreParams, load_params)
from .errors import (CameraError, CloudFileError, InvalidCloud, InvalidParameter, NoGraspFound,
                     PairgraspError, SegmentationError)
from .method.grasps import GraspSet
from .method.planner import PlanResult, plan
from .perception.cloud_io import load_cloud, save_cloud
from .perception.scene_input import SceneInput, load_scene, scene_from_cloud, scene_from_depth
from .scene import ScenePlan, plan_scene

__version__ = "0.1.0"

__all__ = [
    "plan", "PlanResult", "plan_scene", "ScenePlan", "SceneInput", "load_scene", "scene_from_cloud",
    "scene_from_depth", "GraspSet", "PlanParams", "GripperParams", "BoundaryParams", "NormalParams",
    "ScoreParams", "SceneParams", "CollisionParams", "RecognitionParams", "load_params",
    "load_cloud", "save_cloud", "PairgraspError", "InvalidParameter", "CloudFileError",
    "InvalidCloud", "NoGraspFound", "CameraError", "SegmentationError", "__version__",
]
