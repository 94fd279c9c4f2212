"""Recognition and pose by SAC-IA + ICP against the model database (the paper's steps 5-6).

``recognize`` registers the observed cloud (source, normals turned toward the camera) to each
model (target), in named steps:

1. ``_first_pass``: RANSAC on FPFH correspondences (Open3D's feature-matching registration,
   seeded), plus one hypothesis from the principal axes, each refined by point-to-plane ICP;
2. ``_recheck``: while no model explains the view, the best-fitting models get more tries (RANSAC
   at both FPFH scales, the axis hypotheses);
3. ``_passing`` and ``_visible_coverage``: a model matches when at least ``min_fitness`` of the
   observed points lie within ``1.25 voxel_size`` of it after ICP (inlier RMSE below
   ``max_rmse``), and it explains the view and the view shows it: the share of the view off
   the model plus the share of its camera-visible surface not near the view is at most
   ``max_unexplained``, and the view lies on its surface within ``max_residual`` along its
   normals (else it is not the object: "unknown", None);
4. ``_choose``: among the matches, the best explanation of the view, and among near-equals the
   model whose own camera-visible surface the view covers best (a big model "explains" a small
   object too);
5. ``_refine``: a last, tighter ICP. The pose returned is T_cloud_model, moved within the
   model's symmetry family (a can turned about its axis, a ball) to the member the camera fixes
   (symmetry.py): the template, and the grasp on it, do not depend on which ICP found.

The template cloud (the model's points in that pose) then replaces the observed points for the
boundary and normals, and the centroid is the model's: for a closed mesh its volume centroid (the
centre of mass of a uniform solid, which the centroid criterion is about), else the mean of its
surface samples.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from .._common import finite_rows, one_thread, to_pcd, voxel_downsample
from ..method.frame import principal_frame
from .database import MIN_MODEL_POINTS, Model
from .features import FPFH_SCALES, diameter, features, fpfh, shape_distribution
from .symmetry import canonical_pose, symmetry_of


@dataclass(frozen=True)
class Match:
    """A recognition result: the model, T_cloud_model (4, 4), fitness (fraction of observed
    points explained), rmse (m), coverage (fraction of the model's points near the view), and
    every model's scores (for the report)."""

    model: Model
    pose: np.ndarray
    fitness: float
    rmse: float
    coverage: float
    candidates: list

    def template(self) -> np.ndarray:
        """The model's points in the observed pose, (N, 3), cloud frame."""
        return self.model.points @ self.pose[:3, :3].T + self.pose[:3, 3]

    def centroid(self) -> np.ndarray:
        return self.pose[:3, :3] @ self.model.centroid + self.pose[:3, 3]


def _pairings() -> np.ndarray:
    """The 24 right-handed signed permutation matrices (24, 3, 3)."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            P = np.zeros((3, 3))
            P[range(3), perm] = signs
            if np.linalg.det(P) > 0:
                out.append(P)
    return np.array(out)


PAIRINGS = _pairings()


class _View:
    """The observed view, prepared once: its points at the database resolution with normals and
    FPFH, k-d trees, its principal frame, and the thresholds (all lengths in metres)."""

    def __init__(self, points: np.ndarray, viewpoint, params, support=None):
        self.params = params
        # the support plane (a, b, c, d), unit normal toward the camera, or None
        self.support = None if support is None else np.asarray(support, dtype=np.float64) / \
            np.linalg.norm(np.asarray(support, dtype=np.float64)[:3])
        self.voxel = params.voxel_size
        self.viewpoint = np.asarray(viewpoint, dtype=np.float64)
        self.obs = voxel_downsample(finite_rows(points), self.voxel)
        self.dist = 2.0 * self.voxel                 # ICP search distance, coverage distance
        self.tight = 1.25 * self.voxel               # inlier distance of the fitness
        self.max_rmse = self.voxel if params.max_rmse is None else params.max_rmse
        self._trees: dict[str, cKDTree] = {}
        self.descriptor: dict[str, float] = {}   # each model's view descriptor distance (prefilter)

    def prepare(self) -> None:
        # the first pass uses the coarse scale alone; the others are computed when a re-try needs them
        self.src, (coarse,) = features(self.obs, self.voxel, toward=self.viewpoint - self.obs,
                                       scales=(0,))
        self._fpfh = {0: coarse}
        self.tree = cKDTree(self.obs)
        self.frame = principal_frame(self.obs)
        self.few = self.obs[::max(1, len(self.obs) // 150)]       # enough to rank hypotheses

    def fpfh(self, scale: int):
        """The view's FPFH at FPFH_SCALES[scale] (computed once, when first asked for)."""
        if scale not in self._fpfh:
            self._fpfh[scale] = fpfh(self.src, self.voxel, scale)
        return self._fpfh[scale]

    def model_tree(self, m: Model) -> cKDTree:
        if m.name not in self._trees:
            self._trees[m.name] = cKDTree(m.points)
        return self._trees[m.name]

    def posed(self, m: Model, T: np.ndarray):
        """The model's points in pose T (T_cloud_model), and which of them face the camera."""
        moved = m.points @ T[:3, :3].T + T[:3, 3]
        to_cam = self.viewpoint - moved
        facing = np.einsum("ij,ij->i", m.normals @ T[:3, :3].T, to_cam) > 0.3 * np.linalg.norm(to_cam, axis=1)
        return moved, facing


def _evaluate(view: _View, m: Model, T_mc: np.ndarray):
    """ICP from T_mc (model from cloud), then (T_cloud_model, scores)."""
    from .._common import o3d

    reg = o3d.pipelines.registration
    fine = reg.registration_icp(view.src, to_pcd(m.points, m.normals), view.dist, T_mc,
                                reg.TransformationEstimationPointToPlane(),
                                reg.ICPConvergenceCriteria(max_iteration=40))
    T_mc = np.asarray(fine.transformation)
    T = np.linalg.inv(T_mc)                                # T_cloud_model
    moved, facing = view.posed(m, T)
    d, _ = view.tree.query(moved, k=1)
    # coverage counts only the model's surface that faces the camera (its outward normals):
    # what the view should show if this were the object
    d = d[facing] if facing.sum() >= 20 else d
    # fitness at a tight threshold (the ICP's own is at its looser search distance)
    in_model = view.obs @ T_mc[:3, :3].T + T_mc[:3, 3]
    e, near = view.model_tree(m).query(in_model, k=1)
    inl = e <= view.tight
    # the residual along the model's normal: what is left once the grids' offset along the
    # surface is taken out (sensor noise for the right shape, the shapes' difference otherwise)
    off = np.abs(np.einsum("ij,ij->i", in_model[inl] - m.points[near[inl]], m.normals[near[inl]]))
    return T, {"name": m.name, "fitness": float(inl.mean()),
               "rmse": float(np.sqrt(np.mean(e[inl] ** 2))) if inl.any() else 0.0,
               "coverage": float(np.mean(d <= view.dist)),
               "normal_rmse": float(np.sqrt(np.mean(off ** 2))) if inl.any() else 0.0}


def _ransac(view: _View, m: Model, scale: int, runs: int, share: float = 1.0):
    """RANSAC on the FPFH correspondences at FPFH_SCALES[scale], ``runs`` times (the best
    consensus is kept), ``share`` of ransac_iterations each, then ICP: (T_cloud_model,
    scores)."""
    from .._common import o3d

    reg = o3d.pipelines.registration
    p, v = view.params, view.voxel
    tgt = to_pcd(m.points, m.normals)
    tgt_f = reg.Feature()
    tgt_f.data = m.fpfh[scale]
    coarse = None
    for _ in range(runs):
        run = reg.registration_ransac_based_on_feature_matching(
            view.src, tgt, view.fpfh(scale), tgt_f, p.mutual_filter, 1.5 * v,
            reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
             reg.CorrespondenceCheckerBasedOnDistance(1.5 * v)],
            reg.RANSACConvergenceCriteria(max(1, int(share * p.ransac_iterations)), 0.999))
        if coarse is None or (run.fitness, -run.inlier_rmse) > (coarse.fitness, -coarse.inlier_rmse):
            coarse = run
    return _evaluate(view, m, coarse.transformation)


def _axis_hypotheses(view: _View, m: Model, keep: int = 2):
    """Hypotheses that need no features: the view's principal axes on the model's, in each of
    the 24 right-handed pairings, the view's centroid on that of the model's surface that would
    face the camera; the ``keep`` that explain most of the view go through ICP. Flat-faced parts,
    whose FPFH is the same all over a face, are where RANSAC needs this."""
    R = np.einsum("ji,pjk,kl->pil", principal_frame(m.points).axes, PAIRINGS,
                  view.frame.axes)                           # (24, 3, 3) model from cloud
    d = R @ (view.viewpoint - view.frame.centroid)           # (24, 3) the view direction
    facing = (m.normals @ d.T > 0.3 * np.linalg.norm(d, axis=1)).astype(float)  # (N, 24)
    count = facing.sum(axis=0)
    c_vis = np.where(count[:, None] >= 10, (facing.T @ m.points) / np.maximum(count, 1)[:, None],
                     m.centroid)
    t = c_vis - R @ view.frame.centroid                      # (24, 3)
    return _best_hypotheses(view, m, R, t, keep)


def _best_hypotheses(view: _View, m: Model, R: np.ndarray, t: np.ndarray, keep: int) -> list:
    """Of the poses (R (H, 3, 3), t (H, 3): model from cloud), the ``keep`` that put most of a
    sample of the view near the model, each through ICP (_evaluate)."""
    e, _ = view.model_tree(m).query(
        (np.einsum("pij,nj->pni", R, view.few) + t[:, None]).reshape(-1, 3), k=1)
    score = np.mean(e.reshape(len(R), -1) <= 2 * view.tight, axis=1)
    best = []
    for p in np.argsort(-score, kind="stable")[:keep]:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R[p], t[p]
        best.append(_evaluate(view, m, T))
    return best


YAWS = 12      # turns about the support's normal tried per resting axis


def _support_hypotheses(view: _View, m: Model, keep: int = 2):
    """Hypotheses from the support plane (an object on a table rests on a face): each of the
    model's six principal directions pointing up, turned about the plane's normal in YAWS steps,
    the model's lowest point on the plane and its camera-facing surface's centroid over the
    view's; the ``keep`` that explain most of the view go through ICP. A face-on view (a box seen
    from straight above) shows one face, which fits many models in some pose; resting on the
    table, with its top where the view's top is, fits few."""
    up, off = view.support[:3], view.support[3]
    axes = principal_frame(m.points).axes
    yaws = Rotation.from_rotvec(np.outer(2 * np.pi * np.arange(YAWS) / YAWS, up)).as_matrix()
    # the model axis a that points up (model frame), then each turn about the plane's normal
    R = np.concatenate([yaws @ Rotation.align_vectors([up], [a])[0].as_matrix()
                        for a in (*axes, *(-axes))])          # (H, 3, 3) cloud from model
    pts = np.einsum("hij,nj->hni", R, m.points)               # (H, N, 3)
    nrm = np.einsum("hij,nj->hni", R, m.normals)
    to_cam = view.viewpoint - view.frame.centroid
    facing = (nrm @ to_cam > 0.3 * np.linalg.norm(to_cam)).astype(float)     # (H, N)
    count = facing.sum(axis=1)
    c_vis = np.where(count[:, None] >= 10,
                     np.einsum("hn,hni->hi", facing, pts) / np.maximum(count, 1)[:, None],
                     pts.mean(axis=1))
    t = view.frame.centroid - c_vis                           # (H, 3) centroids over each other
    t -= np.outer((pts @ up).min(axis=1) + t @ up + off, up)  # the lowest point on the plane
    R_mc = np.transpose(R, (0, 2, 1))
    return _best_hypotheses(view, m, R_mc, -np.einsum("hij,hj->hi", R_mc, t), keep)


def _unexplained(row: dict) -> float:
    """What a match leaves unexplained: the view's share off the model, and the model's visible
    surface's share the view does not show."""
    return (1.0 - row["fitness"]) + (1.0 - row["coverage"])


def _key(row: dict):
    return row["fitness"], row["coverage"]


def _settled(row: dict) -> bool:
    """Explains the view and is covered by it: no other model can beat it."""
    return row["fitness"] >= 0.98 and row["coverage"] >= 0.95


SIZE_MARGIN = 2.0      # voxels: noise and sampling on the view's extent


def _prefilter(view: _View, models: list[Model], keep: int):
    """Which models get registered, cheapest evidence first: (indices, skipped rows).

    Size: a view's largest extent can never exceed its object's diameter (within SIZE_MARGIN
    voxels of noise), so a model smaller than the view is out. Shape and size together: each
    other model is scored by its best view direction (Model.views): the chi-square distance
    between the view's D2 shape distribution and that direction's; the ``keep`` nearest are
    registered (0, or no more than 2 ``keep`` left: all), nearest first. A scaled look-alike
    differs in its distances, not in local shape."""
    extent = diameter(view.obs)
    rows, fit = [], []
    for k, m in enumerate(models):
        if extent > m.diameter + SIZE_MARGIN * view.voxel:
            rows.append({"name": m.name, "fitness": 0.0, "rmse": 0.0, "coverage": 0.0,
                         "skipped": f"smaller than the view: diameter {m.diameter:.3f} m < the "
                                    f"view's {extent:.3f} m"})
        else:
            fit.append(k)
    if not fit:
        return fit, rows
    d2 = shape_distribution(view.obs)
    ranked = sorted((float(np.min(np.sum((models[k].views - d2) ** 2
                                         / np.maximum(models[k].views + d2, 1e-12), axis=1))), k)
                    for k in fit)
    view.descriptor = {models[k].name: dist for dist, k in ranked}
    if keep <= 0 or len(fit) <= 2 * keep:     # a small database: registering all costs little
        return [k for _, k in ranked], rows
    for dist, k in ranked[keep:]:
        rows.append({"name": models[k].name, "fitness": 0.0, "rmse": 0.0, "coverage": 0.0,
                     "skipped": f"view descriptor distance {dist:.3f}: not among the {keep} "
                                "nearest"})
    return [k for _, k in ranked[:keep]], rows


SETTLED_SHARE = 0.25   # of the RANSAC iterations for the models after one has settled
DESCRIPTOR_RATIO = 3.0  # and none further in view descriptor than this times the settled one


def _first_pass(view: _View, models: list[Model]) -> list:
    """Each model registered in turn (the prefilter's order: nearest view descriptor first): a
    RANSAC run, and unless it already explains the view and is covered by it (_settled), the
    axis hypotheses and, while no model before it has settled resting on the support, the
    support hypotheses (the costliest: 72 poses of the whole model). Once one has settled, the
    later models' RANSAC runs SETTLED_SHARE of the iterations: with the axis hypotheses enough
    for a look-alike to show it fits better; and a model whose view descriptor distance is over
    DESCRIPTOR_RATIO times the settled one's is not registered at all (nor those after it): it
    looks unlike the view where the settled one looks like it. A face seen from above, which a
    plate floating at its height fits, still has the box resting on the table tried (no plate
    settles floating). Returns the results of the models registered (a prefix of ``models``)."""
    p = view.params
    results, settled = [], None
    for m in models:
        d = view.descriptor
        if settled is not None and d.get(m.name, 0.0) > DESCRIPTOR_RATIO * max(d.get(settled, 0.0), 1e-3):
            break           # a settled match, and the rest look unlike the view: none can beat it
        tries = [_ransac(view, m, 0, p.restarts, SETTLED_SHARE if settled else 1.0)]
        if not _settled(tries[0][1]):
            tries += _axis_hypotheses(view, m, 1) if p.axis_hypotheses else []
            if view.support is not None and not settled:
                tries += _support_hypotheses(view, m, 1)
        top = max(r["fitness"] for _, r in tries)
        # among near-equal fits, a pose resting on the support first (see _choose)
        results.append(max(tries, key=lambda r: (r[1]["fitness"] >= top - 0.05 and
                                                 _resting(view, m, r[0]), _key(r[1]))))
        T, row = results[-1]
        if settled is None and _settled(row) and (view.support is None or _resting(view, m, T)):
            settled = m.name
    return results


def _recheck(view: _View, models: list[Model], results: list) -> None:
    """RANSAC on near-planar features sometimes misses the right alignment: while no model
    explains the view, the best-fitting models get one more run at each feature scale and the
    axis hypotheses, and keep their best result (``results`` is updated in place)."""
    p = view.params
    order = sorted(range(len(models)), key=lambda k: -results[k][1]["fitness"])
    top_fit = results[order[0]][1]["fitness"]
    for k in order[:p.recheck]:
        row = results[k][1]
        if any(_settled(r) for _, r in results):
            break
        if row["fitness"] < top_fit - 0.15:
            continue
        tries = [_ransac(view, models[k], scale, 1) for scale in range(len(FPFH_SCALES) - 1, -1, -1)]
        if p.axis_hypotheses:
            tries += _axis_hypotheses(view, models[k], 2)
        for again in tries:
            if _key(again[1]) > _key(results[k][1]):
                results[k] = again


def _passing(view: _View, results: list) -> list[int]:
    return [k for k, (_, row) in enumerate(results)
            if row["fitness"] >= view.params.min_fitness and 0 < row["rmse"] <= view.max_rmse]


def _visible_coverage(view: _View, models: list[Model], results: list, passing: list[int]) -> None:
    """For the models that pass, coverage counts only the surface the camera would see: facing
    it and not hidden behind the model's own parts (hidden-point removal, Katz et al. 2007), so a
    concave part (a channel's inner wall behind the other wall) is not marked down."""
    for k in passing:
        T, row = results[k]
        moved, facing = view.posed(models[k], T)
        radius = 100.0 * float(np.linalg.norm(view.viewpoint - moved, axis=1).max())
        _, seen = to_pcd(moved).hidden_point_removal(view.viewpoint, radius)
        visible = np.zeros(len(moved), bool)
        visible[np.asarray(seen, dtype=int)] = True
        visible &= facing
        if visible.sum() >= 20:
            d, _ = view.tree.query(moved[visible], k=1)
            row["coverage"] = float(np.mean(d <= view.dist))


SUPPORT_TOL = 0.012    # m: a pose "rests on" the support plane when its lowest point is this near


def _choose(view: _View, models: list[Model], results: list, passing: list[int]) -> int:
    """The best explanation of the view (fitness), and among near-equals first a pose resting on
    the support plane (when one is known: a face seen from above fits a plate floating at its
    height as well as the box standing on the table), then the model whose own surface the view
    covers best (a big model explains a small object's points too)."""
    top = max(results[k][1]["fitness"] for k in passing)
    near = [k for k in passing if results[k][1]["fitness"] >= top - 0.05]
    return max(near, key=lambda k: (_resting(view, models[k], results[k][0]),
                                    results[k][1]["coverage"], -results[k][1]["rmse"]))


def _resting(view: _View, m: Model, T: np.ndarray) -> bool:
    """Whether model m in pose T (T_cloud_model) rests on the support plane: its lowest point
    within SUPPORT_TOL of it (False without a support plane)."""
    if view.support is None:
        return False
    low = float(((m.points @ T[:3, :3].T + T[:3, 3]) @ view.support[:3]).min() + view.support[3])
    return abs(low) <= SUPPORT_TOL


def _refine(view: _View, m: Model, T: np.ndarray) -> np.ndarray:
    """A last, tighter point-to-plane ICP for the chosen model only: T_cloud_model."""
    from .._common import o3d

    reg = o3d.pipelines.registration
    fine = reg.registration_icp(view.src, to_pcd(m.points, m.normals), view.voxel, np.linalg.inv(T),
                                reg.TransformationEstimationPointToPlane(),
                                reg.ICPConvergenceCriteria(max_iteration=60))
    return np.linalg.inv(np.asarray(fine.transformation)) if fine.fitness > 0 else T


def recognize(points: np.ndarray, models: list[Model], *, viewpoint=(0.0, 0.0, 0.0),
              params=None, seed: int = 0, support=None, **overrides) -> tuple[Match | None, list]:
    """The best model for the observed ``points`` (N, 3), seen from ``viewpoint`` (the camera,
    same frame), and its pose, or None when no model passes. Also returns every model's
    (name, fitness, rmse, coverage).

    params : config.RecognitionParams (voxel_size must be the database's; min_fitness, max_rmse,
        ransac_iterations, restarts, recheck, axis_hypotheses, mutual_filter: see there);
        ``overrides`` replace single fields, e.g. ``recheck=0``. seed : seeds Open3D's RANSAC.
    support : the support plane (a, b, c, d) the object stands on, its normal toward the camera,
        or None: then resting poses on it are hypotheses too (_support_hypotheses).
    """
    from .._common import o3d
    from ..config import RecognitionParams

    params = params or RecognitionParams()
    if overrides:
        params = RecognitionParams(**{**params.to_dict(), **overrides})
    view = _View(points, viewpoint, params, support)
    if len(view.obs) < MIN_MODEL_POINTS:
        return None, []
    # Open3D's RANSAC draws from one global generator: seeding it once, registering the models in
    # a fixed order and letting Open3D use one thread keeps the result the same whatever else the
    # machine is doing (its parallel RANSAC interleaves the draws differently under load, and its
    # parallel sums in normals, FPFH and ICP add in a different order: 1e-13 apart).
    with one_thread():
        view.prepare()
        chosen, skipped = _prefilter(view, models, params.prefilter)
        models = [models[k] for k in chosen]
        if not models:               # every model smaller than what is seen: none can be it
            return None, skipped
        o3d.utility.random.seed(int(seed))
        results = _first_pass(view, models)
        d = view.descriptor
        skipped += [{"name": m.name, "fitness": 0.0, "rmse": 0.0, "coverage": 0.0,
                     "skipped": f"not registered: a model before it explains the view, and its "
                                f"view descriptor distance {d.get(m.name, 0.0):.3f} is over "
                                f"{DESCRIPTOR_RATIO:g} times that one's"}
                    for m in models[len(results):]]
        models = models[:len(results)]
        _recheck(view, models, results)
        table = [row for _, row in results] + skipped
        passing = _passing(view, results)
        if not passing:
            return None, table
        _visible_coverage(view, models, results, passing)
        residual = 0.45 * view.voxel if params.max_residual is None else params.max_residual
        passing = [k for k in passing if _unexplained(results[k][1]) <= params.max_unexplained
                   and results[k][1]["normal_rmse"] <= residual]
        if not passing:              # what fits part of the view leaves its own surface unseen
            return None, table
        k = _choose(view, models, results, passing)
        T, row = results[k]
        T = _refine(view, models[k], T)
        T = canonical_pose(symmetry_of(models[k], view.voxel), T, view.viewpoint)
    return Match(model=models[k], pose=T, fitness=row["fitness"], rmse=row["rmse"],
                 coverage=row["coverage"], candidates=table), table
