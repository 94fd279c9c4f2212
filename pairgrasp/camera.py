"""Public API kept at its old path: the camera loaders live in :mod:`pairgrasp.perception.camera`."""
from .perception.camera import *  # noqa: F401,F403
from .perception.camera import (KINECT_V1, Intrinsics, check_depth, check_rigid_transform,  # noqa: F401
                                depth_to_points, depth_to_valid_points, load_depth, load_extrinsic,
                                load_intrinsics, save_depth_png, transform_points)
