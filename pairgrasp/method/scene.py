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

import dataclasses
import functools
import time
from dataclasses import dataclass, field

import numpy as np

from .._common import finite_rows, log, plane_up
from ..config import PlanParams, default_params
from ..errors import NoGraspFound, PairgraspError, SegmentationError
from .planner import Known, PlanResult, plan
from .policy import safe_friction
from ..perception.cloud_io import sparse_hint
from ..perception.scene_input import SceneInput, load_scene, scene_from_cloud, scene_from_depth  # noqa: F401
from ..perception.segmentation import (PlaneFit, complete_to_support, crop_to_workspace, denoise,
                                      drop_invalid, euclidean_clusters, remove_support_plane,
                                      select_target, support_plane, voxel_downsample)
from .clutter import SceneRanking, rank_scene
from ..perception.convexity import Segmenting, split_touching
from ..perception.visibility import SeenSpace, SeenViews, fill_below
from ..reach.collision import Obstacles, lift_clear, lift_direction
from ..reach.hold import centre_of_mass


@dataclass(frozen=True)
class ObjectPlan:
    """One object of the scene: its points and its plan (None with ``error`` when planning failed
    or it was not planned).

    points : (M, 3) the cluster's points; bbox_min, bbox_max, centroid : (3,), scene frame.
    recognition : with a model database: the match (model, fitness, rmse, coverage, pose
        T_scene_model, centroid and its kind) or why there is none, and every model's scores.
    cluster : the Euclidean cluster it came from (several objects share one when touching
        objects were split). planned : False for the objects a one-object target left out.
    """

    points: np.ndarray
    bbox_min: np.ndarray
    bbox_max: np.ndarray
    centroid: np.ndarray
    result: PlanResult | None
    error: str | None = None
    recognition: dict | None = None
    cluster: int = 0
    planned: bool = True

    @property
    def size(self) -> int:
        return len(self.points)


@dataclass(frozen=True)
class ScenePlan:
    """What :func:`plan_scene` found.

    objects : every object of the scene, in the same order whatever is planned (an object's
        index is its place here); with a one-object target only that one is planned.
    target : index of the target in ``objects`` (with target "best": the object of the best grasp).
    mode : "scene" (support plane removed, clustered), "scene-no-plane", or "segmented".
    stages : one dict per stage: ``stage``, ``points`` kept, ``ms``, and stage details.
    plane : the support plane fit (None when not fitted). n_clusters : Euclidean clusters found.
    ranking : clutter.SceneRanking, every planned object's grasps in one list, best first.
    warnings : one line each, what looked wrong but did not stop the plan (e.g. an extrinsic
        that looks inverted: the CLI's --strict makes it an error).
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
    ranking: SceneRanking | None = None
    how: str = "best"
    warnings: list = field(default_factory=list)
    params: PlanParams | None = None      # as given (each object's: its result's params)

    @functools.cached_property
    def retreat_up(self) -> np.ndarray | None:
        """(G, 3): each grasp's retreat, the lift against gravity (reach/collision.py
        lift_direction), a row of NaN where the hand, closed on its object, would meet another
        object on the way up (the retreat is then back along the approach, the path cleared on
        the way in); None when the up direction is not known. Computed when first asked for (a
        document or an export), not in every plan."""
        plane = self.plane.plane if self.plane is not None and self.plane.support else None
        up = lift_direction(self.frame, plane)
        if up is None or not len(self.grasps):
            return None
        params = self.params or PlanParams()
        out = np.tile(up, (len(self.grasps), 1))
        objects = self.grasp_objects
        for o in np.unique(objects):
            res = self.objects[int(o)].result
            obs = None if res is None else res.obstacles
            if obs is None or obs.exempt is None:
                continue            # no other object is known
            rows = np.flatnonzero(objects == o)
            clear = lift_clear(obs, self.grasps.poses[rows], self.grasps.widths[rows],
                               params.gripper, up, params.collision.retreat_distance,
                               params.collision.clearance)
            out[rows[~clear]] = np.nan
        return out

    @property
    def result(self) -> PlanResult:
        """The target object's plan."""
        return self.objects[self.target].result

    @property
    def grasps(self):
        """The grasps to execute, best first: with target "best" every object's (scene-ranked;
        ``ranking.objects`` says whose), else the target's."""
        if self.how == "best" and self.ranking is not None:
            return self.ranking.grasps
        return self.result.grasps

    @property
    def grasp_objects(self) -> np.ndarray:
        """(G,) the object index of each of :attr:`grasps`."""
        if self.how == "best" and self.ranking is not None:
            return self.ranking.objects
        return np.full(len(self.result.grasps), self.target)


MIN_SCENE_POINTS = 10      # fewer valid points than this: no scene to segment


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
    cloud : (M, 3) the points the objects index, scene frame. clusters : list of index arrays,
        one per object (touching objects split apart). labels : per object, a convex-segment
        label per point (a grasp's contacts must share one), or None.
    parents : per object, its Euclidean cluster. n_clusters : Euclidean clusters.
    valid : (V, 3) every valid point (each one a ray's hit: the free space it shows).
    plane : the support plane fit (None when not fitted). stages : the per-stage rows.
    uncut : the Euclidean clusters before touching objects were split apart, when a cluster
        was cut into parts or keeps parts that a grasp's contacts may not span (None otherwise):
        :meth:`whole` plans each cluster as one object without parts.
    recognised : per cluster recognised whole before planning (its index into ``uncut``), what
        recognize_object answered: its object takes that match instead of asking again.
    """

    mode: str
    cloud: np.ndarray
    clusters: list
    valid: np.ndarray
    plane: PlaneFit | None
    stages: "_Stages"
    labels: list | None = None
    parents: list | None = None
    n_clusters: int = 1
    uncut: list | None = None
    recognised: dict = field(default_factory=dict, repr=False, compare=False)
    _centres: dict = field(default_factory=dict, repr=False, compare=False)

    def merging(self, clusters) -> "Segmentation":
        """The same scene with each Euclidean cluster of ``clusters`` (indices into ``uncut``)
        one object again, without parts, in the place of its first part (the stages shared:
        what follows is added to the same rows)."""
        objects, labels, parents = [], [], []
        for k, parent in enumerate(self.parents):
            if parent not in clusters:
                objects.append(self.clusters[k])
                labels.append(self.labels[k])
                parents.append(parent)
            elif parent not in parents:
                objects.append(self.uncut[parent])
                labels.append(None)
                parents.append(parent)
        return dataclasses.replace(self, clusters=objects, labels=labels, parents=parents,
                                   _centres={})

    def whole(self) -> "Segmentation":
        """The same scene with every Euclidean cluster one object without parts, as if touching
        objects were not split apart (scene.split_touching off)."""
        return self if self.uncut is None else self.merging(range(len(self.uncut)))

    @property
    def support(self) -> np.ndarray | None:
        """The support plane's (4,) coefficients when one was found, else None."""
        return support_plane(self.plane)

    def whole_centre(self, k: int) -> np.ndarray | None:
        """The estimated centre of mass (reach/hold.py centre_of_mass) of the Euclidean cluster
        object ``k`` was cut from, when it was cut (other objects share its parent), else None;
        computed once per cluster."""
        if self.parents is None:
            return None
        parent = self.parents[k]
        if parent not in self._centres:
            same = [i for i, p in enumerate(self.parents) if p == parent]
            self._centres[parent] = None if len(same) < 2 else centre_of_mass(
                self.cloud[np.concatenate([self.clusters[i] for i in same])], self.support)
        return self._centres[parent]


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
    if len(pts) < MIN_SCENE_POINTS:
        n_in = st.rows[0]["points"]
        raise SegmentationError(f"too few points: {len(pts)} valid of {n_in} ({n_in - len(pts)} "
                                f"dropped as NaN/inf or no reading); at least {MIN_SCENE_POINTS} needed")
    pts = crop_to_workspace(pts, sp.workspace)
    st.add("workspace", len(pts))
    if len(pts) == 0:
        raise SegmentationError(f"no point left after cropping to the workspace ({st.summary()})")
    # the non-finite rows are dropped here, once, and counted in the "valid" stage (and in the
    # object's diagnostics): nothing after this sees them
    whole = valid if sp.workspace is None else pts
    if segmented:
        return Segmentation("segmented", whole, [np.arange(len(whole))], valid, None, st)
    plane_mode = "required" if scene.is_depth_image and sp.plane == "auto" else sp.plane
    cloud, mode, fit = pts, "scene-no-plane", None
    if plane_mode != "none":
        try:
            above, fit = remove_support_plane(
                pts, scene.camera_position, distance=sp.plane_distance,
                iterations=sp.plane_iterations, seed=sp.seed, required=plane_mode == "required",
                min_above=min(30, sp.min_cluster_size))
        except SegmentationError as exc:
            if scene.is_depth_image or np.any(np.asarray(scene.camera_position) != 0.0):
                raise
            # a cloud with no viewpoint given: the origin decides which side is "above"
            raise SegmentationError(f"{exc}; the viewpoint decides which side of a plane is "
                                    "above, and none was given (the origin was used): pass "
                                    "--viewpoint X,Y,Z, the camera's position") from None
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
    clusters, n_small = euclidean_clusters(cloud, tolerance=sp.cluster_tolerance,
                                           min_size=sp.min_cluster_size,
                                           max_size=sp.max_cluster_size, count_dropped=True)
    st.add("cluster", sum(len(c) for c in clusters), clusters=len(clusters),
           dropped_small=n_small)
    if not clusters:
        what = "no objects above the support plane" if mode == "scene" else "no objects"
        raise SegmentationError(
            f"{what}: no cluster of {sp.min_cluster_size}-{sp.max_cluster_size} points left "
            f"after filtering ({n_small} smaller ones dropped; points per stage: {st.summary()})"
            + sparse_hint(cloud, sp.cluster_tolerance))
    if not sp.split_touching:
        return Segmentation(mode, cloud, clusters, valid, fit, st, None,
                            list(range(len(clusters))), len(clusters))
    support = support_plane(fit)
    objects, labels, parents, n_split = split_touching(
        cloud, clusters, scene.camera_position, None if support is None else support[:3],
        max_width=params.gripper.max_width,
        how=Segmenting(sp.patch_size, sp.concavity_tolerance, sp.min_cluster_size),
        min_part=sp.min_part_size)
    st.add("split", sum(len(c) for c in objects), objects=len(objects), split_clusters=n_split)
    parted = n_split or any(lab.max() > 0 for lab in labels)
    return Segmentation(mode, cloud, objects, valid, fit, st, labels, parents, len(clusters),
                        clusters if parted else None)


def scene_obstacles(scene: SceneInput, seg: Segmentation, params: PlanParams) -> Obstacles | None:
    """Everything that stands in the scene (all clusters, stray points too) and the table; from
    depth images also what the cameras saw to be free, where the gripper's pads would land. None
    with the collision check off, or for a one-object cloud (the planner uses its own points)."""
    if not params.collision.enabled or seg.mode == "segmented":
        return None
    cloud, seen = seg.cloud, None
    if scene.views and len(cloud):
        # several cameras: space any of them saw free is free
        views = [SeenSpace.of_depth(v.depth, v.intrinsics, v.T_camera) for v in scene.views]
        views = tuple(v for v in views if v is not None)     # (a view with no readings: none)
        seen = SeenViews(views) if views else None
    elif scene.single_view and len(cloud):
        if scene.depth is not None:
            # a depth image: its pixels are the rays (no k-d tree to build)
            seen = SeenSpace.of_depth(scene.depth, scene.intrinsics, scene.T_camera)
        else:
            centre = cloud.mean(axis=0)
            seen = SeenSpace.of(seg.valid, scene.camera_position, centre,
                                float(np.linalg.norm(cloud - centre, axis=1).max()) + 0.05)
    owner = np.full(len(cloud), -1, dtype=np.int64)
    for k, idx in enumerate(seg.clusters):
        owner[idx] = k
    if params.collision.fill_unseen and seg.support is not None:
        # the space under each object's seen surface that no camera saw free is solid down to
        # the table
        fills = [fill_below(cloud[idx], seg.support, seen)[0] for idx in seg.clusters]
        owner = np.concatenate([owner] + [np.full(len(f), k, dtype=np.int64)
                                          for k, f in enumerate(fills)])
        cloud = np.concatenate([cloud] + fills)
    return Obstacles.of(cloud, seg.support, seen=seen, owner=owner)


def _object_params(params: PlanParams, seg: Segmentation, scene: SceneInput) -> PlanParams:
    """The parameters each object is planned with: the camera's position as the viewpoint,
    ``top_k_per_object`` grasps (default top_k), the normals' source for the input, and for the
    paper's plain ranking of one object's cloud no voxel grid's minimum width."""
    params = params.replace(viewpoint=tuple(scene.camera_position),
                            top_k=params.top_k_per_object or params.top_k)
    if seg.mode == "segmented" and not params.collision.enabled:
        # no voxel grid was applied, so none limits the narrowest pair (eqs. 1-2 exactly); with
        # the collision check, pairs narrower than 1.5 default voxels stay out (two samples of
        # one surface, or noise)
        params = params.replace(scene={"voxel_size": 0.0})
    if params.normals.source == "auto":
        # a single view: its silhouette runs along sides the camera does not see (normals.py)
        params = params.replace(normals={"source": "cloud" if seg.mode == "segmented" else "outline"})
    return params


SCENE_HINT_SHARE = 0.3      # a plane holding this share of a "one object" cloud: likely a table


def _scene_hint(seg: Segmentation, scene: SceneInput) -> str:
    """For a cloud taken as one object whose largest plane holds much of it (a table, most
    likely) but was not taken as a support plane: how to have it segmented ("" otherwise)."""
    fit = seg.plane
    if seg.mode != "segmented" or fit is None or fit.support or scene.is_depth_image:
        return ""
    n = len(seg.cloud)
    if not n or fit.n_inliers < SCENE_HINT_SHARE * n:
        return ""
    return (f"; the cloud was taken as one object, but its largest plane holds {fit.n_inliers} "
            f"of its {n} points ({fit.reason}): if it is a scene on a table, give --viewpoint "
            "X,Y,Z (the camera's position, metres) so that the table is found and removed (if it "
            "is one object, --segmented says so)")


def _whole_frame_params(params: PlanParams, seg: Segmentation) -> PlanParams:
    """The parameters for each object when a frame's objects are all planned: each gets a
    shorter search and its own number of cross-sections (the scene's list has the others); the
    parts of one Euclidean cluster (one object cut at its creases: a hammer's head and handle)
    keep the mirror of an object seen alone, several clusters take scene_mirror."""
    b = params.boundary
    return params.replace(collision={"max_pairs": params.collision.scene_max_pairs},
                          boundary={"sections": b.scene_sections,
                                    "mirror": b.scene_mirror if seg.n_clusters > 1 else b.mirror})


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

    When no object of the scene has a grasp and splitting touching objects apart cut a cluster
    into parts (or kept parts in it that a grasp's contacts may not span), the scene is planned
    once more with every cluster one object without parts (:data:`UNCUT_WARNING`): of one object
    cut in two at a crease, each part's grasps meet the other part, and a grasp across both
    is refused.

    Raises SegmentationError (no plane where required, no cluster), NoGraspFound, InvalidCloud.
    """
    params = params or default_params()
    t0 = time.perf_counter()
    seg = segment(scene, params, segmented=segmented)
    if models is not None and seg.uncut is not None:
        seg = _recognised_whole(seg, scene, models, params)
    plan_seg = functools.partial(_plan_segmentation, scene, params=params, t0=t0,
                                 all_objects=all_objects, models=models, reach=reach)
    try:
        return plan_seg(seg)
    except NoGraspFound as cut:
        if seg.uncut is None:
            raise
        seg.stages.add("uncut", sum(len(c) for c in seg.uncut), objects=len(seg.uncut))
        try:
            whole_plan = plan_seg(seg.whole())
        except NoGraspFound as whole:
            raise NoGraspFound(f"{cut}; with every cluster one object (touching objects not "
                               f"split apart): {whole}") from None
    whole_plan.warnings.append(UNCUT_WARNING)
    return whole_plan


def _recognised_whole(seg: Segmentation, scene: SceneInput, models, params: PlanParams):
    """``seg`` with every cluster that was cut into parts and that recognition takes, whole,
    for a model of the database one object again: a part of a model shows too little of it to
    be recognised (recognition.max_unexplained), so the parts of a known object cut at its
    creases (a drill's body and handle) would each be planned unrecognised. The match is kept
    for the object (Segmentation.recognised); a cluster kept whole is recognised as it is
    planned."""
    cut = sorted({p for p in seg.parents if seg.parents.count(p) > 1})
    if not cut:
        return seg
    answers = {c: recognize_object(finite_rows(seg.cloud[seg.uncut[c]]), models, params,
                                   scene.camera_position, seg.support) for c in cut}
    known = {c: answer for c, answer in answers.items() if answer[0] is not None}
    seg.stages.add("recognised-whole", sum(len(seg.uncut[c]) for c in known), tried=len(cut),
                   clusters=len(known))
    return dataclasses.replace(seg.merging(known), recognised=known) if known else seg


# the scene's plan when no part of a cut cluster had a grasp (plan_scene)
UNCUT_WARNING = ("no grasp with touching objects split apart at concave creases (each part's "
                 "grasps meet the other part, and none may close across two), so every cluster "
                 "was planned as one object: if one is two objects in contact, its grasp may "
                 "close on both")


def _plan_segmentation(scene: SceneInput, seg: Segmentation, *, params: PlanParams, t0: float,
                       all_objects: bool, models, reach) -> ScenePlan:
    """:func:`plan_scene` on one segmentation of the scene (``t0``: when the plan began)."""
    given, st, clusters = params, seg.stages, seg.clusters
    scene_k = params.top_k
    params = _object_params(params, seg, scene)
    sp = params.scene
    how = sp.target if len(clusters) > 1 else "only"
    chosen = None
    if how not in ("best", "only"):
        chosen = select_target(clusters, seg.cloud, how=sp.target,
                               camera_position=scene.camera_position,
                               camera_axis=scene.camera_axis, point=sp.target_point)
        st.add("target", len(clusters[chosen]), how=how)
    plan_all = chosen is None or all_objects
    obstacles = scene_obstacles(scene, seg, params)
    full_max_pairs = params.collision.max_pairs
    if plan_all and len(clusters) > 1:
        params = _whole_frame_params(params, seg)

    def plan_k(k: int, params: PlanParams) -> ObjectPlan:
        pts_k = seg.cloud[seg.clusters[k]]
        planned = pts_k
        if seg.support is not None and sp.complete == "support":
            planned = complete_to_support(pts_k, seg.support, step=max(sp.voxel_size, 0.003))
        parent = seg.parents[k] if seg.parents is not None else k
        job = ObjectJob(pts_k, planned, None if seg.labels is None else seg.labels[k], parent,
                        seg.support, seg.whole_centre(k), seg.recognised.get(parent))
        return plan_object(
            job, params, None if obstacles is None else obstacles.for_object(k),
            raise_errors=chosen is not None and not all_objects, models=models,
            viewpoint=scene.camera_position, reach=reach)

    objects = [plan_k(k, params) if plan_all or k == chosen
               else _unplanned(seg.cloud[idx], seg, k, how) for k, idx in enumerate(clusters)]
    st.add("plan", sum(o.size for o in objects if o.planned))
    if plan_all and params.collision.max_pairs < full_max_pairs \
            and all(o.result is None for o in objects if o.planned):
        # the shorter searches found nothing: the objects get the full one (of the same
        # candidates) before the scene has none
        full = params.replace(collision={"max_pairs": full_max_pairs})
        objects = [plan_k(k, full) if o.planned else o for k, o in enumerate(objects)]
        st.add("plan-full-search", sum(o.size for o in objects if o.planned))
    if plan_all and all(o.result is None for o in objects):
        raise NoGraspFound("no grasp on any of the {} objects: {}".format(
            len(objects), "; ".join(f"object {k}: {o.error}" for k, o in enumerate(objects)))
            + _scene_hint(seg, scene))
    ranking = rank_scene([o.result for o in objects], [o.points for o in objects], seg.support,
                         params.gripper, params.collision.pad_overlap, safe_friction(params),
                         params.collision.min_pad_patch,
                         params.scoring.arm_scale).first(scene_k)
    target = chosen if chosen is not None else int(ranking.objects[0]) if len(ranking) else 0
    if chosen is None:       # the target: the object of the scene's best grasp
        st.add("target", len(clusters[target]), how=how)
    timing = {r["stage"]: r["ms"] for r in st.rows}
    timing["total"] = 1000.0 * (time.perf_counter() - t0)
    low = low_view_warning(scene, objects[target].centroid, seg.support) if objects else ""
    return ScenePlan(objects=objects, target=target, frame=scene.frame,
                     camera_position=np.asarray(scene.camera_position, dtype=float), mode=seg.mode,
                     stages=st.rows, plane=seg.plane, n_clusters=seg.n_clusters, timing_ms=timing,
                     ranking=ranking, how="best" if chosen is None else how, params=given,
                     warnings=[low] if low else [])


# rad: one camera this low over the table sees little of an object's top and none of its far
# side; measured in simulation (docs/results.md, session 34): the top grasp held on 80% of the
# scanned household objects that fit the opening with the camera 20-35 degrees above the table,
# 94% at 35-70 degrees, 99% at 70-88 degrees (seeds 69000 and 86000, 300 fitting trials each)
LOW_VIEW = np.radians(35.0)


def low_view_warning(scene: SceneInput, centroid, support) -> str:
    """A warning when a single camera looks at the object (its ``centroid``) from less than
    LOW_VIEW above the ``support`` plane (a, b, c, d, normal up; "" without one, with several
    cameras, or from higher)."""
    if support is None or not scene.single_view or centroid is None:
        return ""
    v = np.asarray(scene.camera_position, dtype=float) - np.asarray(centroid, dtype=float)
    dist = float(np.linalg.norm(v))
    if not np.isfinite(dist) or dist == 0:
        return ""
    elevation = float(np.arcsin(np.clip(v @ plane_up(support) / dist, -1.0, 1.0)))
    if elevation >= LOW_VIEW:
        return ""
    return (f"the camera looks at the object from {np.degrees(elevation):.0f} degrees above the "
            f"table: below {np.degrees(LOW_VIEW):.0f} one camera sees little of its top and none "
            "of its far side, and grasps hold less often (simulated, on scanned household "
            "objects: 80% at 20-35 degrees, 94% at 35-70, 99% at 70-88; docs/results.md); "
            "mount the camera higher or add a second one (--view)")


def _extent(points: np.ndarray) -> dict:
    """An object's box and centroid (its finite points'), as ObjectPlan fields."""
    finite = finite_rows(points)
    return dict(bbox_min=finite.min(axis=0), bbox_max=finite.max(axis=0), centroid=finite.mean(axis=0))


def _unplanned(points: np.ndarray, seg: Segmentation, k: int, how: str) -> ObjectPlan:
    return ObjectPlan(points=points, result=None, planned=False,
                      error=f"not planned: --target {how} plans one object",
                      cluster=seg.parents[k] if seg.parents is not None else k, **_extent(points))


def recognize_object(points: np.ndarray, models, params: PlanParams, viewpoint, support=None):
    """Recognition of one object against the database (``support``: the plane it may stand on):
    (template points or None, its centroid or None, the JSON record)."""
    from ..recognition import recognize

    t0 = time.perf_counter()
    match, table = recognize(points, models, viewpoint=viewpoint, params=params.recognition,
                             seed=params.scene.seed, support=support)
    record = {"matched": match is not None, "candidates": table,
              "ms": 1000.0 * (time.perf_counter() - t0)}
    if match is None:
        record["note"] = ("unknown: no model of the database explains the view and shows what it "
                          "would show ((1 - fitness) + (1 - coverage) <= "
                          "max_unexplained, normal_rmse <= max_residual; the candidates' scores "
                          "are listed): planned on the observed points")
        log.warning("recognition: no model matches this object (%d tried); planning on the "
                    "observed points", len(table))
        return None, None, record
    centroid = match.centroid()
    record.update(model=match.model.name, fitness=match.fitness, rmse=match.rmse,
                  coverage=match.coverage, pose=match.pose.tolist(), centroid=centroid.tolist(),
                  centroid_kind=match.model.centroid_kind)
    return match.template(), centroid, record


@dataclass(frozen=True)
class ObjectJob:
    """One object to plan: its ``points`` (reported), the points ``planned`` (the object's, or
    their completion to the support, or a recognised model's template), a convex-segment label
    per point of ``planned`` when it is the object's points (a grasp's contacts must share one),
    the Euclidean cluster it came from and the support plane (or None)."""

    points: np.ndarray
    planned: np.ndarray
    labels: np.ndarray | None = None
    cluster: int = 0
    support: object = None
    whole_centre: np.ndarray | None = None     # the centre of mass of the cluster it was cut from
    recognised: tuple | None = None             # recognize_object's answer, when already asked


def plan_object(job: ObjectJob, params: PlanParams, obstacles, *, raise_errors: bool,
                models=None, viewpoint=None, reach=None) -> ObjectPlan:
    """Plan on ``job.planned``; report the object's ``job.points``."""
    points, planned, labels, cluster = job.points, job.planned, job.labels, job.cluster
    box = _extent(points)
    centroid, record = None, None
    if labels is not None and len(labels) != len(planned):
        labels = None
    if models is not None:
        template, centroid, record = job.recognised or recognize_object(
            finite_rows(points), models, params, viewpoint, job.support)
        if template is not None:
            planned, labels = template, None
    try:
        result = plan(planned, params=params, reach=reach,
                      known=Known(obstacles=obstacles, centroid=centroid, labels=labels,
                                  whole_centre=job.whole_centre))
        return ObjectPlan(points=points, result=result, recognition=record, cluster=cluster, **box)
    except PairgraspError as exc:
        if raise_errors:
            raise
        return ObjectPlan(points=points, result=None, error=str(exc), recognition=record,
                          cluster=cluster, **box)
