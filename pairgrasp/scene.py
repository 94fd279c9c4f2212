"""The scene driver: from what a depth camera gives (a depth image or a scene cloud) to grasps on
the target object, through the preprocessing steps of segmentation.py and the core planner.

Frames: the *scene frame* is ``world`` when the camera extrinsic T_world_camera is given, else the
camera's own frame (``camera``) for a depth image or the file's frame (``cloud``) for a cloud.
Grasps are reported in the scene frame, and the camera position is the viewpoint that orients the
approach axes.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .camera import Intrinsics, check_depth, depth_to_valid_points, transform_points
from .collision import Obstacles
from .config import PlanParams
from .errors import NoGraspFound, PairgraspError, SegmentationError
from .io import as_points
from .planner import PlanResult, plan
from .segmentation import (PlaneFit, complete_to_support, crop_to_workspace, denoise, drop_invalid, euclidean_clusters,
                           remove_support_plane, select_target, voxel_downsample)
from .visibility import SeenSpace


@dataclass(frozen=True)
class SceneInput:
    """A scene cloud in the scene frame, with where the camera is.

    points : (N, 3) float64, metres, scene frame (NaN rows allowed). frame : its name.
    camera_position : (3,) the sensor, scene frame. camera_axis : (3,) unit optical axis.
    is_depth_image : the cloud came from a depth image (a scene by construction).
    n_input : pixels of the depth image (its points holds only those with a reading); None for
        a cloud.
    single_view : one camera at camera_position saw all of it (a depth image, or a cloud in
        its camera's frame): then what it shows to be free space is known (visibility.py).
    """

    points: np.ndarray
    frame: str
    camera_position: np.ndarray
    camera_axis: np.ndarray
    is_depth_image: bool = False
    n_input: int | None = None
    single_view: bool = False


def scene_from_depth(depth: np.ndarray, intrinsics: Intrinsics,
                     T_world_camera: np.ndarray | None = None) -> SceneInput:
    """Back-project a depth image (H, W, metres, NaN = no reading) into the scene frame."""
    check_depth(depth, intrinsics)
    pts = depth_to_valid_points(depth, intrinsics)
    return _placed(pts, T_world_camera, "camera", is_depth_image=True, n_input=depth.size)


def scene_from_cloud(points, *, T_world_camera: np.ndarray | None = None,
                     viewpoint=None) -> SceneInput:
    """A scene cloud file's points: in the camera frame when T_world_camera is given (then moved
    to world), else in its own frame with the sensor at ``viewpoint`` (default the origin)."""
    pts = as_points(points)
    if T_world_camera is not None:
        return _placed(pts, T_world_camera, "camera")
    vp = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, dtype=float)
    return SceneInput(points=pts, frame="cloud", camera_position=vp,
                      camera_axis=np.array([0.0, 0.0, 1.0]))


def _placed(pts, T, own_frame, is_depth_image=False, n_input=None) -> SceneInput:
    if T is None:
        return SceneInput(pts, own_frame, np.zeros(3), np.array([0.0, 0.0, 1.0]), is_depth_image,
                          n_input, single_view=is_depth_image)
    return SceneInput(points=transform_points(T, pts), frame="world", camera_position=T[:3, 3].copy(),
                      camera_axis=T[:3, 2].copy(), is_depth_image=is_depth_image, n_input=n_input,
                      single_view=True)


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
        (see planner.plan); grasps it rejects are skipped.

    Raises SegmentationError (no plane where required, no cluster), NoGraspFound, InvalidCloud.
    """
    params = params or PlanParams()
    sp = params.scene
    t0 = time.perf_counter()
    st = _Stages()
    st.add("input", scene.n_input if scene.n_input is not None else len(scene.points))
    pts = valid = drop_invalid(scene.points)   # every ray's hit: the free space it shows
    st.add("valid", len(pts))
    pts = crop_to_workspace(pts, sp.workspace)
    st.add("workspace", len(pts))
    if len(pts) == 0:
        raise SegmentationError(f"no point left after cropping to the workspace ({st.summary()})")
    params = params.replace(viewpoint=tuple(scene.camera_position))
    plane_mode = "required" if scene.is_depth_image and sp.plane == "auto" else sp.plane
    fit = None
    if segmented:
        mode = "segmented"
        # with nothing cropped, the planner sees the raw rows and counts the NaN/inf it drops
        cloud = scene.points if sp.workspace is None else pts
        clusters = [np.arange(len(cloud))]
    else:
        cloud = pts
        mode = "scene-no-plane"
        if plane_mode != "none":
            above, fit = remove_support_plane(
                pts, scene.camera_position, distance=sp.plane_distance,
                iterations=sp.plane_iterations, seed=sp.seed, required=plane_mode == "required",
                min_above=min(30, sp.min_cluster_size))
            st.add("plane", len(above), support=fit.support, reason=fit.reason,
                   plane=fit.plane.tolist())
            if fit.support:
                mode, cloud = "scene", above
            elif plane_mode == "auto":
                # a cloud file with no support plane: one object already (the core planner's input)
                mode = "segmented"
                cloud = scene.points if sp.workspace is None else pts
        if mode != "segmented":
            cloud = voxel_downsample(cloud, sp.voxel_size)
            st.add("voxel", len(cloud), voxel_size=sp.voxel_size)
        if mode == "segmented":
            clusters = [np.arange(len(cloud))]
        else:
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
    if params.normals.source == "auto":
        # a single view: its silhouette runs along sides the camera does not see (normals.py)
        params = params.replace(normals={"source": "cloud" if mode == "segmented" else "outline"})
    target = 0 if len(clusters) == 1 else select_target(
        clusters, cloud, how=sp.target, camera_position=scene.camera_position,
        camera_axis=scene.camera_axis, point=sp.target_point)
    st.add("target", len(clusters[target]), how=sp.target if len(clusters) > 1 else "only")
    order = list(range(len(clusters))) if all_objects else [target]
    obstacles = None
    if params.collision.enabled and mode != "segmented":
        # everything that stands in the scene (all clusters, stray points too) and the table
        # a depth image also shows where the gripper's pads would land on unseen ground
        seen = None
        if scene.single_view and params.collision.unseen_landing < 1.0 and len(cloud):
            centre = cloud.mean(axis=0)
            seen = SeenSpace.of(valid, scene.camera_position, centre,
                                float(np.linalg.norm(cloud - centre, axis=1).max()) + 0.05)
        obstacles = Obstacles.of(cloud, fit.plane if fit is not None and fit.support else None,
                                 seen=seen)
    objects = []
    support = fit.plane if fit is not None and fit.support else None
    for c in order:
        pts_c = cloud[clusters[c]]
        planned = pts_c
        if support is not None and sp.complete == "support":
            planned = complete_to_support(pts_c, support, step=max(sp.voxel_size, 0.003))
        objects.append(_plan_object(pts_c, planned, params, obstacles,
                                    raise_errors=not all_objects, models=models,
                                    viewpoint=scene.camera_position, reach=reach))
    if all_objects and all(o.result is None for o in objects):
        raise NoGraspFound("no grasp on any of the {} objects: {}".format(
            len(objects), "; ".join(f"object {k}: {o.error}" for k, o in enumerate(objects))))
    st.add("plan", sum(o.size for o in objects))
    total = 1000.0 * (time.perf_counter() - t0)
    timing = {r["stage"]: r["ms"] for r in st.rows}
    timing["total"] = total
    return ScenePlan(objects=objects, target=order.index(target), frame=scene.frame,
                     camera_position=np.asarray(scene.camera_position, dtype=float), mode=mode,
                     stages=st.rows, plane=fit, n_clusters=len(clusters), timing_ms=timing)


def _plan_object(points: np.ndarray, planned: np.ndarray, params: PlanParams, obstacles, *,
                 raise_errors: bool, models=None, viewpoint=None, reach=None) -> ObjectPlan:
    """Plan on ``planned`` (the cluster, or its completion, or a recognised model's template);
    report the cluster ``points``."""
    finite = points[np.isfinite(points).all(axis=1)]
    box = dict(bbox_min=finite.min(axis=0), bbox_max=finite.max(axis=0), centroid=finite.mean(axis=0))
    centroid, recog = None, None
    if models is not None:
        import warnings

        from .recognition import recognize

        t0 = time.perf_counter()
        match, table = recognize(finite, models, viewpoint=viewpoint, seed=params.scene.seed)
        recog = {"matched": match is not None, "candidates": table,
                 "ms": 1000.0 * (time.perf_counter() - t0)}
        if match is None:
            recog["note"] = "no model passed the thresholds: planned on the observed points"
            warnings.warn(f"recognition: no model matches this object ({len(table)} tried); "
                          "planning on the observed points", stacklevel=2)
        else:
            planned = match.template()
            centroid = match.centroid()
            recog.update(model=match.model.name, fitness=match.fitness, rmse=match.rmse,
                         coverage=match.coverage, pose=match.pose.tolist(),
                         centroid=centroid.tolist(), centroid_kind=match.model.centroid_kind)
    try:
        result = plan(planned, params=params, obstacles=obstacles, centroid=centroid, reach=reach)
        return ObjectPlan(points=points, result=result, recognition=recog, **box)
    except PairgraspError as exc:
        if raise_errors:
            raise
        return ObjectPlan(points=points, result=None, error=str(exc), recognition=recog, **box)
