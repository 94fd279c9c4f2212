"""pairgrasp: parallel-gripper grasp planning by normal angle and centroid distance (Zou et al.).

    >>> import pairgrasp
    >>> result = pairgrasp.plan(points, max_opening=0.085)      # points: (N, 3) metres
    >>> result.grasps.poses[0]                                  # best grasp, 4x4, cloud frame

The packages follow the pipeline: perception/ (camera, cloud files, segmentation), method/ (the
paper's steps on one object, the candidate table and the ranking policy, the scene driver and the
clutter ranking), reach/ (gripper geometry, collision), recognition/ (model database, SAC-IA +
ICP), output/ (JSON, exports, figures), synthetic/ (built-in objects and scenes), sim/ (pybullet
verification), app/ (the command line, the service, batches, the process / Ray pool).
"""
import importlib.abc
import importlib.util
import sys

from .config import (BoundaryParams, CollisionParams, GripperParams, NormalParams, PlanParams,
                     RecognitionParams, SceneParams, ScoreParams, load_params)
from .errors import (CameraError, CloudFileError, InvalidCloud, InvalidParameter, NoGraspFound,
                     PairgraspError, SegmentationError)
# the rest on first use (PEP 562): `pairgrasp --help` need not load SciPy, numba and Open3D
_LAZY = {
    "GraspSet": "method.grasps", "PlanResult": "method.planner", "plan": "method.planner",
    "load_cloud": "perception.cloud_io", "save_cloud": "perception.cloud_io",
    "SceneInput": "perception.scene_input", "load_scene": "perception.scene_input",
    "scene_from_cloud": "perception.scene_input", "scene_from_depth": "perception.scene_input",
    "ScenePlan": "method.scene", "plan_scene": "method.scene",
}
# modules that moved, importable at their old paths (pairgrasp.scene is pairgrasp.method.scene)
MOVED = {"scene": "method.scene", "clutter": "method.clutter", "cli": "app.cli",
         "service": "app.service", "batch": "app.batch", "parallel": "app.parallel"}


class _MovedFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """``import pairgrasp.scene`` gives the module at its new path (one module, not a copy)."""

    def find_spec(self, fullname, path=None, target=None):
        old = fullname.rpartition(".")[2] if fullname.startswith(__name__ + ".") else None
        if old not in MOVED or fullname.count(".") != 1:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        return importlib.import_module(f"{__name__}.{MOVED[spec.name.rpartition('.')[2]]}")

    def exec_module(self, module):
        pass

    def get_code(self, fullname):
        """``python -m pairgrasp.cli`` (runpy asks for the code): the moved module's ``main``."""
        new = f"{__name__}.{MOVED[fullname.rpartition('.')[2]]}"
        return compile(f"import sys\nfrom {new} import main\nsys.exit(main())\n", new, "exec")


if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
    sys.meta_path.append(_MovedFinder())


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'pairgrasp' has no attribute {name!r}")


__version__ = "0.1.0"

__all__ = [
    "plan", "PlanResult", "plan_scene", "ScenePlan", "SceneInput", "load_scene", "scene_from_cloud",
    "scene_from_depth", "GraspSet", "PlanParams", "GripperParams", "BoundaryParams", "NormalParams",
    "ScoreParams", "SceneParams", "CollisionParams", "RecognitionParams", "load_params",
    "load_cloud", "save_cloud", "PairgraspError", "InvalidParameter", "CloudFileError",
    "InvalidCloud", "NoGraspFound", "CameraError", "SegmentationError", "__version__",
]


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
