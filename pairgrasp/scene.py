"""The scene driver: from what a depth camera gives (a depth image or a scene cloud) to grasps,
as a sequence of named steps:

1. ``segment``: invalid points, workspace crop, support plane, voxel grid, denoising, Euclidean
   clustering (perception/segmentation.py) -> a :class:`Segmentation`;
2. ``select_target``: the target cluster (nearest the optical axis, largest, nearest a point);
3. ``scene_obstacles``: what the open gripper must not hit (every seen point, the table) and what
   the camera saw to be free (perception/visibility.py);
4. ``plan_object`` per object: recognition against a model database if given (recognition/), then
   the paper's method with the reachability checks (method/planner.py).

Grasps are reported in the scene frame (perception/scene_input.py), and the camera position is the
viewpoint that orients the approach axes.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ._common import finite_rows, log
from .config import PlanParams
from .errors import NoGraspFound, PairgraspError, SegmentationError
from .method.planner import PlanResult, plan
from .perception.scene_input import SceneInput, load_scene, scene_from_cloud, scene_from_depth  # noqa: F401
from .perception.segmentation import (PlaneFit, complete_to_support, crop_to_workspace, denoise,
                                      drop_invalid, euclidean_clusters, remove_support_plane,
                                      select_target, voxel_downsample)
from .perception.visibility import SeenSpace
from .reach.collision import Obstacles


@dataclass(frozen=True)
class ObjectPlan:
    """One object of the scene: its cluster and its plan (None with ``error`` when planning failed).

    points : (M, 3) the cluster's points; bbox_min, bbox_max, centroid : (3,), scene frame.
    recognition : with a model database: the match (model, fitness, rmse, coverage, pose
        T_scene_model, centroid and its kind) or why there is none, and every model's scores.
    """

    points: np.ndarray
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    centroid: np.ndarray
    result: PlanResult | None
    error: str | None = None
    recognition: dict | None = None

    @property
    def size(self) -> int:
        return len(self.points)


@dataclass(frozen=True)
class ScenePlan:
    """What :func:`plan_scene` found.

    objects : the planned objects (the target alone, or every cluster with all_objects).
    target : index of the target in ``objects``.
    mode : "scene" (support plane removed, clustered), "scene-no-plane", or "segmented".
    stages : one dict per stage: ``stage``, ``points`` kept, ``ms``, and stage details.
    plane : the support plane fit (None when not fitted). n_clusters : clusters found.
    """

    objects: list[ObjectPlan]
    target: int
    frame: str
    camera_position: np.ndarray
    mode: str
    stages: list[dict]
    plane: PlaneFit | None
    n_clusters: int
    timing_ms: dict = field(default_factory=dict)

    @property
    def result(self) -> PlanResult:
        """The target object's plan."""
        return self.objects[self.target].result


class _Stages:
    def __init__(self):
        self.rows: list[dict] = []
        self.t = time.perf_counter()

    def add(self, stage: str, points: int, **extra) -> None:
        now = time.perf_counter()
        self.rows.append({"stage": stage, "points": int(points), "ms": 1000.0 * (now - self.t), **extra})
        self.t = now

    def summary(self) -> str:
        return ", ".join(f"{r['stage']} {r['points']}" for r in self.rows)


@dataclass(frozen=True)
class Segmentation:
    """What :func:`segment` made of a scene.

    mode : "scene" (support plane removed, clustered), "scene-no-plane" (clustered without a
        plane), or "segmented" (the cloud is one object).
    cloud : (M, 3) the points the clusters index, scene frame. clusters : list of index arrays.
    valid : (V, 3) every valid point (each one a ray's hit: the free space it shows).
    plane : the support plane fit (None when not fitted). stages : the per-stage rows.
    """

    mode: str
    cloud: np.ndarray
    clusters: list
    valid: np.ndarray
    plane: PlaneFit | None
    stages: "_Stages"

    @property
    def support(self) -> np.ndarray | None:
        """The support plane's (4,) coefficients when one was found, else None."""
        return self.plane.plane if self.plane is not None and self.plane.support else None


def segment(scene: SceneInput, params: PlanParams, *, segmented: bool = False) -> Segmentation:
    """Steps 1-4 of the paper's preprocessing on a scene (see the module docstring).

    Raises SegmentationError when nothing is left after the crop, no plane is found where one
    is required, or no cluster is left.
    """
    sp = params.scene
    st = _Stages()
    st.add("input", scene.n_input if scene.n_input is not None else len(scene.points))
    pts = valid = drop_invalid(scene.points)
    st.add("valid", len(pts))
    pts = crop_to_workspace(pts, sp.workspace)
    st.add("workspace", len(pts))
    if len(pts) == 0:
        raise SegmentationError(f"no point left after cropping to the workspace ({st.summary()})")
    # with nothing cropped, a one-object cloud goes to the planner raw: it counts the NaN/inf it drops
    whole = scene.points if sp.workspace is None else pts
    if segmented:
        return Segmentation("segmented", whole, [np.arange(len(whole))], valid, None, st)
    plane_mode = "required" if scene.is_depth_image and sp.plane == "auto" else sp.plane
    cloud, mode, fit = pts, "scene-no-plane", None
    if plane_mode != "none":
        above, fit = remove_support_plane(
            pts, scene.camera_position, distance=sp.plane_distance,
            iterations=sp.plane_iterations, seed=sp.seed, required=plane_mode == "required",
            min_above=min(30, sp.min_cluster_size))
        st.add("plane", len(above), support=fit.support, reason=fit.reason, plane=fit.plane.tolist())
        if fit.support:
            mode, cloud = "scene", above
        elif plane_mode == "auto":
            # a cloud file with no support plane: one object already (the core planner's input)
            return Segmentation("segmented", whole, [np.arange(len(whole))], valid, fit, st)
    cloud = voxel_downsample(cloud, sp.voxel_size)
    st.add("voxel", len(cloud), voxel_size=sp.voxel_size)
    cloud = denoise(cloud, method=sp.denoise, neighbors=sp.sor_neighbors,
                    std_ratio=sp.sor_std_ratio, radius=sp.radius,
                    min_neighbors=sp.radius_min_neighbors)
    st.add("denoise", len(cloud), method=sp.denoise)
    clusters = euclidean_clusters(cloud, tolerance=sp.cluster_tolerance,
                                  min_size=sp.min_cluster_size, max_size=sp.max_cluster_size)
    st.add("cluster", sum(len(c) for c in clusters), clusters=len(clusters))
    if not clusters:
        raise SegmentationError(
            f"no cluster of {sp.min_cluster_size}-{sp.max_cluster_size} points left after "
            f"filtering (points per stage: {st.summary()})")
    return Segmentation(mode, cloud, clusters, valid, fit, st)


def scene_obstacles(scene: SceneInput, seg: Segmentation, params: PlanParams) -> Obstacles | None:
    """Everything that stands in the scene (all clusters, stray points too) and the table; from a
    single view also what the camera saw to be free, where the gripper's pads would land. None
    with the collision check off, or for a one-object cloud (the planner uses its own points)."""
    if not params.collision.enabled or seg.mode == "segmented":
        return None
    cloud, seen = seg.cloud, None
    if scene.single_view and params.collision.unseen_landing < 1.0 and len(cloud):
        centre = cloud.mean(axis=0)
        seen = SeenSpace.of(seg.valid, scene.camera_position, centre,
                            float(np.linalg.norm(cloud - centre, axis=1).max()) + 0.05)
    return Obstacles.of(cloud, seg.support, seen=seen)


def plan_scene(scene: SceneInput, params: PlanParams | None = None, *, segmented: bool = False,
               all_objects: bool = False, models=None, reach=None) -> ScenePlan:
    """Segment the scene, pick the target and plan grasps on it (or on every object).

    segmented : the cloud is one object already: skip plane removal, denoising, clustering and
        target selection (and the voxel grid: the planner gets every valid point).
    all_objects : plan on every cluster, not only the target.
    models : a model database (recognition.build_database's models): each planned object is
        recognised, and a match's template cloud and centroid replace the observed points; with
        no match the observed points are used, with a warning.
    reach : callable, gripper pose T (4, 4), scene frame -> bool: the robot's reachability test
        (see method.planner.plan); grasps it rejects are skipped.

    Raises SegmentationError (no plane where required, no cluster), NoGraspFound, InvalidCloud.
    """
    params = params or PlanParams()
    t0 = time.perf_counter()
    seg = segment(scene, params, segmented=segmented)
    st, clusters = seg.stages, seg.clusters
    params = params.replace(viewpoint=tuple(scene.camera_position))
    if params.normals.source == "auto":
        # a single view: its silhouette runs along sides the camera does not see (normals.py)
        params = params.replace(normals={"source": "cloud" if seg.mode == "segmented" else "outline"})
    sp = params.scene
    target = 0 if len(clusters) == 1 else select_target(
        clusters, seg.cloud, how=sp.target, camera_position=scene.camera_position,
        camera_axis=scene.camera_axis, point=sp.target_point)
    st.add("target", len(clusters[target]), how=sp.target if len(clusters) > 1 else "only")
    order = list(range(len(clusters))) if all_objects else [target]
    obstacles = scene_obstacles(scene, seg, params)
    objects = []
    for c in order:
        pts_c = seg.cloud[clusters[c]]
        planned = pts_c
        if seg.support is not None and sp.complete == "support":
            planned = complete_to_support(pts_c, seg.support, step=max(sp.voxel_size, 0.003))
        objects.append(plan_object(pts_c, planned, params, obstacles, raise_errors=not all_objects,
                                   models=models, viewpoint=scene.camera_position, reach=reach))
    if all_objects and all(o.result is None for o in objects):
        raise NoGraspFound("no grasp on any of the {} objects: {}".format(
            len(objects), "; ".join(f"object {k}: {o.error}" for k, o in enumerate(objects))))
    st.add("plan", sum(o.size for o in objects))
    timing = {r["stage"]: r["ms"] for r in st.rows}
    timing["total"] = 1000.0 * (time.perf_counter() - t0)
    return ScenePlan(objects=objects, target=order.index(target), frame=scene.frame,
                     camera_position=np.asarray(scene.camera_position, dtype=float), mode=seg.mode,
                     stages=st.rows, plane=seg.plane, n_clusters=len(clusters), timing_ms=timing)


def recognize_object(points: np.ndarray, models, params: PlanParams, viewpoint):
    """Recognition of one object against the database: (template points or None, its centroid or
    None, the JSON record)."""
    from .recognition import recognize

    t0 = time.perf_counter()
    match, table = recognize(points, models, viewpoint=viewpoint, params=params.recognition,
                             seed=params.scene.seed)
    record = {"matched": match is not None, "candidates": table,
              "ms": 1000.0 * (time.perf_counter() - t0)}
    if match is None:
        record["note"] = "no model passed the thresholds: planned on the observed points"
        log.warning("recognition: no model matches this object (%d tried); planning on the "
                    "observed points", len(table))
        return None, None, record
    centroid = match.centroid()
    record.update(model=match.model.name, fitness=match.fitness, rmse=match.rmse,
                  coverage=match.coverage, pose=match.pose.tolist(), centroid=centroid.tolist(),
                  centroid_kind=match.model.centroid_kind)
    return match.template(), centroid, record


def plan_object(points: np.ndarray, planned: np.ndarray, params: PlanParams, obstacles, *,
                raise_errors: bool, models=None, viewpoint=None, reach=None) -> ObjectPlan:
    """Plan on ``planned`` (the cluster, or its completion, or a recognised model's template);
    report the cluster ``points``."""
    finite = finite_rows(points)
    box = dict(bbox_min=finite.min(axis=0), bbox_max=finite.max(axis=0), centroid=finite.mean(axis=0))
    centroid, record = None, None
    if models is not None:
        template, centroid, record = recognize_object(finite, models, params, viewpoint)
        planned = planned if template is None else template
    try:
        result = plan(planned, params=params, obstacles=obstacles, centroid=centroid, reach=reach)
        return ObjectPlan(points=points, result=result, recognition=record, **box)
    except PairgraspError as exc:
        if raise_errors:
            raise
        return ObjectPlan(points=points, result=None, error=str(exc), recognition=record, **box)
