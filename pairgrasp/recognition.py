"""Recognition and pose by SAC-IA + ICP against a model database (the paper's steps 5-6).

A database is a folder of models (meshes .obj/.stl/.ply/.off, or clouds .pcd/.ply/.xyz/.npy);
each model's name is its file's stem. ``build_database`` samples every model to a point cloud
(one point per ``voxel_size`` cube of its outer surface: faces inside the solid, as where the
parts of a mesh touch, are left out), computes outward normals and FPFH features at two scales,
and caches them beside the models in ``.pairgrasp-models.npz``, rebuilt when a model file or a
parameter changes, or when the cache is unreadable (never trusted blindly).

``recognize`` registers the observed cloud (source, normals turned toward the camera) to each
model (target): RANSAC on FPFH correspondences (Open3D's feature-matching registration, seeded),
plus one hypothesis from the principal axes, then point-to-plane ICP. The models that fit best
but do not yet explain the view get more tries (RANSAC at both FPFH scales, the axis hypotheses).
A model matches when at least ``min_fitness`` of the observed points lie within
``1.25 voxel_size`` of it after ICP (inlier RMSE below ``max_rmse``); among those, the best is
the one whose own camera-visible surface is best covered by the view (``coverage``), which keeps
a big model from "explaining" a small object. The pose returned is T_cloud_model.

The template cloud (the model's points in that pose) then replaces the observed points for the
boundary and normals, and the centroid is the model's: for a closed mesh its volume centroid (the
centre of mass of a uniform solid, which the centroid criterion is about), else the mean of its
surface samples.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import PairgraspError
from .frame import principal_frame
from .segmentation import drop_invalid, voxel_downsample

CACHE_NAME = ".pairgrasp-models.npz"
CACHE_VERSION = 2
MESH_SUFFIXES = (".obj", ".stl", ".off", ".ply")
CLOUD_SUFFIXES = (".pcd", ".xyz", ".npy", ".ply")
MIN_MODEL_POINTS = 50


class ModelDatabaseError(PairgraspError, ValueError):
    """A model folder that cannot be used (missing, empty, unreadable model, too few points)."""


@dataclass(frozen=True)
class Model:
    """One database model: points (N, 3) and normals (N, 3) in its own frame (metres), fpfh
    (len(FPFH_SCALES), 33, N), centroid (3,), centroid_kind ("volume" or "surface")."""

    name: str
    points: np.ndarray
    normals: np.ndarray
    fpfh: np.ndarray
    centroid: np.ndarray
    centroid_kind: str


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


def _o3d():
    from ._o3d import o3d

    return o3d


def _pcd(points, normals=None):
    from ._o3d import to_pcd

    return to_pcd(points, normals)


# FPFH at two scales, radii in voxels with their neighbour caps: the wide one (half a typical
# part's size) tells flat-faced parts apart and gives the better poses, the narrow one finds
# alignments the wide one misses on partial views (their far side is not in the view)
FPFH_SCALES = ((10.0, 300), (5.0, 100))


def features(points: np.ndarray, voxel_size: float, *, toward: np.ndarray):
    """(pcd with normals, [FPFH feature per FPFH_SCALES]) of points already at the voxel
    resolution. Normals are PCA normals (radius 2.5 voxels) turned to agree with ``toward``
    (N, 3): the outward side, so that FPFH, which depends on the normals' signs, describes the
    view and the model alike (the view's toward the camera, the model's out of its solid)."""
    o3d = _o3d()
    pcd = _pcd(points)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * voxel_size, max_nn=30))
    n = np.asarray(pcd.normals)
    n[np.einsum("ij,ij->i", n, toward) < 0] *= -1.0
    pcd.normals = o3d.utility.Vector3dVector(n)
    return pcd, [o3d.pipelines.registration.compute_fpfh_feature(
        pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=r * voxel_size, max_nn=nn))
        for r, nn in FPFH_SCALES]


# ---------------------------------------------------------------------------- the database
def _model_files(folder: Path) -> list[Path]:
    if not folder.exists():
        raise ModelDatabaseError(f"model folder not found: {folder}")
    if not folder.is_dir():
        raise ModelDatabaseError(f"not a folder: {folder}")
    files = sorted(p for p in folder.iterdir()
                   if p.is_file() and p.suffix.lower() in set(MESH_SUFFIXES + CLOUD_SUFFIXES)
                   and not p.name.startswith("."))
    if not files:
        raise ModelDatabaseError(f"no model files (.obj .stl .off .ply .pcd .xyz .npy) in {folder}")
    return files


def _file_key(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()


def _volume_centroid(v: np.ndarray, f: np.ndarray):
    """Centroid of the solid a closed, consistently oriented mesh bounds (None if not closed)."""
    tri = v[f]
    signed = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    vol = signed.sum()
    if abs(vol) < 1e-12:
        return None
    return (signed[:, None] * tri.sum(axis=1) / 4.0).sum(axis=0) / vol


def _fibonacci_sphere(n: int) -> np.ndarray:
    """n nearly evenly spread unit vectors (n, 3)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5 ** 0.5) * k
    r = np.sqrt(1.0 - z ** 2)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _raycasting(mesh):
    o3d = _o3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    return scene


def _outer_surface(mesh, pts: np.ndarray) -> np.ndarray:
    """The samples (N, 3) on the mesh's outer surface. A mesh built from touching or overlapping
    parts has faces inside the solid, which no camera can see: a sample is kept when at least one
    of 64 rays from it escapes the mesh."""
    o3d = _o3d()
    scene = _raycasting(mesh)
    dirs = _fibonacci_sphere(64)
    origins = np.repeat(pts, len(dirs), axis=0) + 1e-5 * np.tile(dirs, (len(pts), 1))
    rays = np.hstack([origins, np.tile(dirs, (len(pts), 1))]).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().reshape(len(pts), len(dirs))
    outer = pts[np.isinf(hit).any(axis=1)]
    return outer


def _outward(mesh, pts: np.ndarray, sign: float) -> np.ndarray:
    """The outward normal (N, 3) of the triangle nearest each point (sign: the winding's, a
    negative total volume meaning inward-facing triangles)."""
    o3d = _o3d()
    near = _raycasting(mesh).compute_closest_points(o3d.core.Tensor(pts.astype(np.float32)))
    return sign * near["primitive_normals"].numpy().astype(np.float64)


def _load_model(path: Path, voxel_size: float, seed: int):
    """Surface samples (N, 3), their outward directions (N, 3), the centroid and its kind of
    one model file."""
    o3d = _o3d()
    suffix = path.suffix.lower()
    mesh = None
    if suffix in MESH_SUFFIXES:
        try:
            mesh = o3d.io.read_triangle_mesh(str(path))
        except Exception:
            mesh = None
        if mesh is not None and len(mesh.triangles) == 0:
            mesh = None
    if mesh is not None:
        v = np.asarray(mesh.vertices, dtype=np.float64)
        f = np.asarray(mesh.triangles, dtype=np.int64)
        from .shapes import sample_surface

        tri = v[f]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
        n = int(np.clip(8 * area / voxel_size ** 2, 500, 200000))
        pts = _outer_surface(mesh, sample_surface(v, f, n, seed=seed))
        closed = mesh.is_edge_manifold() and mesh.is_vertex_manifold() and \
            len(mesh.get_non_manifold_edges(allow_boundary_edges=False)) == 0
        c = _volume_centroid(v, f) if closed else None
        kind = "volume" if c is not None else "surface"
        tri = v[f]
        sign = 1.0 if np.einsum("ij,ij->", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) >= 0 else -1.0
    else:
        from .io import load_cloud

        try:
            pts = load_cloud(path)
        except PairgraspError as exc:
            raise ModelDatabaseError(f"unreadable model {path.name}: {exc}") from None
        pts = pts[np.isfinite(pts).all(axis=1)]
        c, kind = None, "surface"
    if len(pts) == 0:
        raise ModelDatabaseError(f"unreadable model {path.name}: no triangles and no points")
    pts = voxel_downsample(pts, voxel_size)
    if len(pts) < MIN_MODEL_POINTS:
        raise ModelDatabaseError(
            f"model {path.name} has too few points ({len(pts)} at voxel_size {voxel_size} m; "
            f"at least {MIN_MODEL_POINTS} needed): use a smaller --voxel-size")
    c = pts.mean(axis=0) if c is None else c
    outward = _outward(mesh, pts, sign) if mesh is not None else pts - c
    return pts, outward, c, kind


def build_database(folder, *, voxel_size: float = 0.005, seed: int = 0, rebuild: bool = False):
    """Load (or build and cache) the model database in ``folder``. Returns (models, info) where
    info says whether the cache was used, rebuilt and why, and the build time per model."""
    import time

    folder = Path(folder)
    files = _model_files(folder)
    keys = {p.name: _file_key(p) for p in files}
    params = {"version": CACHE_VERSION, "voxel_size": voxel_size, "seed": seed,
              "fpfh": [list(sc) for sc in FPFH_SCALES]}
    cache = folder / CACHE_NAME
    reason = "rebuild asked" if rebuild else None
    if not rebuild and cache.exists():
        try:
            with np.load(cache, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                if meta.get("params") != params:
                    reason = "parameters changed"
                elif meta.get("files") != keys:
                    reason = "a model file changed"
                else:
                    models = [Model(name=m["name"], points=z[f"p{k}"], normals=z[f"n{k}"],
                                    fpfh=z[f"f{k}"], centroid=z[f"c{k}"], centroid_kind=m["kind"])
                              for k, m in enumerate(meta["models"])]
                    return models, {"cache": "used", "path": str(cache), "models": len(models)}
        except Exception as exc:  # a corrupt cache is rebuilt, never trusted
            reason = f"cache unreadable ({type(exc).__name__})"
    reason = reason or "no cache"
    models, times = [], []
    for p in files:
        t0 = time.perf_counter()
        pts, outward, centroid, kind = _load_model(p, voxel_size, seed)
        pcd, fpfh = features(pts, voxel_size, toward=outward)
        models.append(Model(name=p.stem, points=pts, normals=np.asarray(pcd.normals),
                            fpfh=np.stack([np.asarray(f.data) for f in fpfh]), centroid=np.asarray(centroid, dtype=float),
                            centroid_kind=kind))
        times.append(1000 * (time.perf_counter() - t0))
    arrays = {}
    for k, m in enumerate(models):
        arrays.update({f"p{k}": m.points, f"n{k}": m.normals, f"f{k}": m.fpfh, f"c{k}": m.centroid})
    meta = {"params": params, "files": keys,
            "models": [{"name": m.name, "kind": m.centroid_kind} for m in models]}
    try:
        np.savez_compressed(cache, meta=json.dumps(meta), **arrays)
    except OSError:
        pass  # a read-only model folder: use the models without caching them
    return models, {"cache": "rebuilt", "reason": reason, "path": str(cache), "models": len(models),
                    "build_ms_per_model": times}


# ---------------------------------------------------------------------------- recognition
def _pairings() -> list[np.ndarray]:
    """The 24 right-handed signed permutation matrices (3, 3)."""
    import itertools

    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            P = np.zeros((3, 3))
            P[range(3), perm] = signs
            if np.linalg.det(P) > 0:
                out.append(P)
    return out


PAIRINGS = np.array(_pairings())


def recognize(points: np.ndarray, models: list[Model], *, viewpoint=(0.0, 0.0, 0.0),
              voxel_size: float = 0.005, seed: int = 0,
              min_fitness: float = 0.7, max_rmse: float | None = None,
              ransac_iterations: int = 5000, restarts: int = 1,
              recheck: int = 10, axis_hypotheses: bool = True,
              mutual_filter: bool = False) -> tuple[Match | None, list]:
    """The best model for the observed ``points`` (N, 3), seen from ``viewpoint`` (the camera,
    same frame), and its pose, or None when no model passes (fitness >= min_fitness,
    rmse <= max_rmse, default voxel_size). Also returns every model's (name, fitness, rmse,
    coverage).

    ``restarts``: RANSAC runs per model in the first pass; ``recheck``: how many of the
    best-fitting models (within 0.15 of the best fitness) get more tries while no model yet
    explains the view (fitness >= 0.98, coverage >= 0.95); ``axis_hypotheses``: add the
    principal-axes hypotheses; ``mutual_filter``: keep only mutual FPFH nearest neighbours
    (measured worse here: flat faces share features, so mutual matches are rare)."""
    o3d = _o3d()
    reg = o3d.pipelines.registration
    max_rmse = voxel_size if max_rmse is None else max_rmse
    viewpoint = np.asarray(viewpoint, dtype=np.float64)
    obs = voxel_downsample(drop_invalid(points), voxel_size)
    if len(obs) < MIN_MODEL_POINTS:
        return None, []
    src, src_f = features(obs, voxel_size, toward=viewpoint - obs)
    dist = 2.0 * voxel_size

    from scipy.spatial import cKDTree

    obs_tree = cKDTree(obs)
    tight = 1.25 * voxel_size
    trees = {}

    def tree(m: Model):
        if m.name not in trees:
            trees[m.name] = cKDTree(m.points)
        return trees[m.name]

    def posed(m: Model, T: np.ndarray):
        """The model's points in pose T (T_cloud_model), and which of them face the camera."""
        moved = m.points @ T[:3, :3].T + T[:3, 3]
        to_cam = viewpoint - moved
        facing = np.einsum("ij,ij->i", m.normals @ T[:3, :3].T, to_cam) > 0.3 * np.linalg.norm(to_cam, axis=1)
        return moved, facing

    def evaluate(m: Model, T_mc: np.ndarray):
        """ICP from T_mc (model from cloud), then (T_cloud_model, scores)."""
        fine = reg.registration_icp(src, _pcd(m.points, m.normals), dist, T_mc,
                                    reg.TransformationEstimationPointToPlane(),
                                    reg.ICPConvergenceCriteria(max_iteration=40))
        T_mc = np.asarray(fine.transformation)
        T = np.linalg.inv(T_mc)                                # T_cloud_model
        moved, facing = posed(m, T)
        d, _ = obs_tree.query(moved, k=1)
        # coverage counts only the model's surface that faces the camera (its outward normals):
        # what the view should show if this were the object
        d = d[facing] if facing.sum() >= 20 else d
        # fitness at a tight threshold (the ICP's own is at its looser search distance)
        e, _ = tree(m).query(obs @ T_mc[:3, :3].T + T_mc[:3, 3], k=1)
        inl = e <= tight
        return T, {"name": m.name, "fitness": float(inl.mean()),
                   "rmse": float(np.sqrt(np.mean(e[inl] ** 2))) if inl.any() else 0.0,
                   "coverage": float(np.mean(d <= dist))}

    def register(m: Model, scale: int, runs: int):
        """RANSAC on the FPFH correspondences at FPFH_SCALES[scale], runs times (the best
        consensus is kept), then ICP: (T_cloud_model, scores)."""
        tgt = _pcd(m.points, m.normals)
        tgt_f = reg.Feature()
        tgt_f.data = m.fpfh[scale]
        coarse = None
        for _ in range(runs):
            run = reg.registration_ransac_based_on_feature_matching(
                src, tgt, src_f[scale], tgt_f, mutual_filter, 1.5 * voxel_size,
                reg.TransformationEstimationPointToPoint(False), 3,
                [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
                 reg.CorrespondenceCheckerBasedOnDistance(1.5 * voxel_size)],
                reg.RANSACConvergenceCriteria(ransac_iterations, 0.999))
            if coarse is None or (run.fitness, -run.inlier_rmse) > (coarse.fitness, -coarse.inlier_rmse):
                coarse = run
        return evaluate(m, coarse.transformation)

    obs_frame = principal_frame(obs)
    obs_few = obs[::max(1, len(obs) // 150)]                      # enough to rank hypotheses

    def along_axes(m: Model, keep: int = 2):
        """Hypotheses that need no features: the view's principal axes on the model's, in each
        of the 24 right-handed pairings, the view's centroid on that of the model's surface
        that would face the camera; the ``keep`` that explain most of the view go through ICP.
        Flat-faced parts, whose FPFH is the same all over a face, are where RANSAC needs this."""
        R = np.einsum("ji,pjk,kl->pil", principal_frame(m.points).axes, PAIRINGS,
                      obs_frame.axes)                            # (24, 3, 3) model from cloud
        d = R @ (viewpoint - obs_frame.centroid)                 # (24, 3) the view direction
        facing = (m.normals @ d.T > 0.3 * np.linalg.norm(d, axis=1)).astype(float)  # (N, 24)
        count = facing.sum(axis=0)
        c_vis = np.where(count[:, None] >= 10, (facing.T @ m.points) / np.maximum(count, 1)[:, None],
                         m.centroid)
        t = c_vis - R @ obs_frame.centroid                       # (24, 3)
        e, _ = tree(m).query((np.einsum("pij,nj->pni", R, obs_few) + t[:, None]).reshape(-1, 3), k=1)
        score = np.mean(e.reshape(len(R), -1) <= 2 * tight, axis=1)
        best = []
        for p in np.argsort(-score, kind="stable")[:keep]:
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R[p], t[p]
            best.append(evaluate(m, T))
        return best

    def key(row):
        return row["fitness"], row["coverage"]

    # Open3D's RANSAC draws from one global generator: seeding it once, registering the models in
    # a fixed order and letting Open3D use one thread keeps the result the same whatever else the
    # machine is doing (its parallel RANSAC interleaves the draws differently under load).
    from ._o3d import one_thread

    with one_thread():
        o3d.utility.random.seed(int(seed))
        results = []
        for m in models:
            tries = [register(m, 0, restarts)] + (along_axes(m, 1) if axis_hypotheses else [])
            results.append(max(tries, key=lambda r: key(r[1])))
        # RANSAC on near-planar features sometimes misses the right alignment: while no model
        # explains the view, the best-fitting models get one more run at each feature scale and
        # the axis hypotheses, and keep their best result
        order = sorted(range(len(models)), key=lambda k: -results[k][1]["fitness"])
        top_fit = results[order[0]][1]["fitness"]

        def settled(row):  # explains the view and is covered by it: no other model can beat it
            return row["fitness"] >= 0.98 and row["coverage"] >= 0.95

        for k in order[:recheck]:
            row = results[k][1]
            if any(settled(r) for _, r in results):
                break
            if row["fitness"] < top_fit - 0.15:
                continue
            tries = [register(models[k], scale, 1) for scale in range(len(FPFH_SCALES) - 1, -1, -1)]
            if axis_hypotheses:
                tries += along_axes(models[k], 2)
            for again in tries:
                if key(again[1]) > key(results[k][1]):
                    results[k] = again
    table = [row for _, row in results]
    passing = [k for k, (_, row) in enumerate(results)
               if row["fitness"] >= min_fitness and 0 < row["rmse"] <= max_rmse]
    if not passing:
        return None, table
    # for the models that pass, coverage counts only the surface the camera would see: facing it
    # and not hidden behind the model's own parts (hidden-point removal, Katz et al. 2007), so
    # a concave part (a channel's inner wall behind the other wall) is not marked down
    for k in passing:
        T, row = results[k]
        moved, facing = posed(models[k], T)
        radius = 100.0 * float(np.linalg.norm(viewpoint - moved, axis=1).max())
        _, seen = _pcd(moved).hidden_point_removal(viewpoint, radius)
        visible = np.zeros(len(moved), bool)
        visible[np.asarray(seen, dtype=int)] = True
        visible &= facing
        if visible.sum() >= 20:
            d, _ = obs_tree.query(moved[visible], k=1)
            row["coverage"] = float(np.mean(d <= dist))
    # the best explanation of the view (fitness), and among near-equals the model whose own
    # surface the view covers best (a big model explains a small object's points too)
    top = max(results[k][1]["fitness"] for k in passing)
    near = [k for k in passing if results[k][1]["fitness"] >= top - 0.05]
    k = max(near, key=lambda k: (results[k][1]["coverage"], -results[k][1]["rmse"]))
    T, row = results[k]
    # a last, tighter point-to-plane ICP for the chosen model only
    m = models[k]
    fine = reg.registration_icp(src, _pcd(m.points, m.normals), voxel_size, np.linalg.inv(T),
                                reg.TransformationEstimationPointToPlane(),
                                reg.ICPConvergenceCriteria(max_iteration=60))
    if fine.fitness > 0:
        T = np.linalg.inv(np.asarray(fine.transformation))
    return Match(model=models[k], pose=T, fitness=row["fitness"], rmse=row["rmse"],
                 coverage=row["coverage"], candidates=table), table


# ---------------------------------------------------------------------------- pose errors
def symmetry_rotations(kind: str) -> list[np.ndarray]:
    """Discrete rotation symmetries of a model (see shapes.BUILTIN_MODELS): a list of 3x3."""
    from scipy.spatial.transform import Rotation

    def rz(a):
        return Rotation.from_euler("z", a).as_matrix()

    flip = Rotation.from_euler("x", np.pi).as_matrix()
    if kind == "z2":
        return [np.eye(3), rz(np.pi)]
    if kind == "d2":
        return [np.eye(3), rz(np.pi), flip, rz(np.pi) @ flip]
    if kind == "z6d":
        return [rz(k * np.pi / 3) @ f for k in range(6) for f in (np.eye(3), flip)]
    return [np.eye(3)]


def rotation_error(R_est: np.ndarray, R_true: np.ndarray, symmetry: str = "none") -> float:
    """Angle (rad) between two model orientations, modulo the model's symmetries. "zinf": any
    turn about the model's z (only the z axes are compared); "zinf2": and flips of z."""
    if symmetry in ("zinf", "zinf2"):
        c = float(np.dot(R_est[:, 2], R_true[:, 2]))
        c = abs(c) if symmetry == "zinf2" else c
        return float(np.arccos(np.clip(c, -1.0, 1.0)))
    best = np.pi
    for S in symmetry_rotations(symmetry):
        D = R_est.T @ R_true @ S
        best = min(best, float(np.arccos(np.clip((np.trace(D) - 1) / 2, -1.0, 1.0))))
    return best
