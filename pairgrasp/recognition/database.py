"""The model database (the paper's model library): each model file sampled on its outer surface,
with outward normals, FPFH features and its centroid, cached beside the models.

A database is a folder of models (meshes .obj/.stl/.ply/.off, or clouds .pcd/.ply/.xyz/.npy);
each model's name is its file's stem. ``build_database`` samples every model to a point cloud
(one point per ``voxel_size`` cube of its outer surface: faces inside the solid, as where the
parts of a mesh touch, are left out), computes outward normals and FPFH features at two scales,
and caches them beside the models in ``.pairgrasp-models.npz``, rebuilt when a model file or a
parameter (RecognitionParams.voxel_size, the seed, the FPFH scales) changes, or when the cache is
unreadable (never trusted blindly).
"""
from __future__ import annotations

import functools
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._common import (LENGTH_TOL, fibonacci_sphere, finite_rows, one_thread, sample_surface,
                       voxel_downsample, write_atomic)
from ..errors import PairgraspError
from ..perception.cloud_io import CLOUD_SUFFIXES
from .features import D2_BINS, D2_PAIRS, FPFH_SCALES, features

CACHE_NAME = ".pairgrasp-models.npz"
CACHE_VERSION = 2
MESH_SUFFIXES = (".obj", ".stl", ".off", ".ply")
MODEL_SUFFIXES = tuple(sorted(set(MESH_SUFFIXES + CLOUD_SUFFIXES)))
MIN_MODEL_POINTS = 50
RAY_OFFSET = 1e-5           # metres: rays start this far off the surface they leave


VIEW_DIRECTIONS = 24      # directions a model's view descriptors are taken from (the prefilter)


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

    @functools.cached_property
    def diameter(self) -> float:
        """The largest distance between two of its points, metres (computed once)."""
        from .features import diameter

        return diameter(self.points)

    @functools.cached_property
    def views(self) -> np.ndarray:
        """What a camera sees of it from VIEW_DIRECTIONS directions: the D2 shape distribution
        (features.shape_distribution) of the points visible from each, (D, 40); computed once,
        kept in the database's cache."""
        from .._common import fibonacci_sphere, to_pcd
        from .features import shape_distribution

        c = self.points.mean(axis=0)
        far = 10.0 * max(self.diameter, 1e-3)
        pcd = to_pcd(self.points)
        out = []
        for u in fibonacci_sphere(VIEW_DIRECTIONS):
            _, seen = pcd.hidden_point_removal(c + far * u, 100.0 * far)
            idx = np.asarray(seen, dtype=np.int64)
            idx = idx[self.normals[idx] @ u > 0.0]
            if len(idx) >= 10:
                out.append(shape_distribution(self.points[idx]))
        return np.stack(out) if out else shape_distribution(self.points)[None]


NO_ORIGIN = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ModelFile:
    """Where a model comes from: its name, its mesh or cloud file, the scale applied to it and
    where it is placed: ``origin`` (x, y, z, roll, pitch, yaw; m, rad), an object folder's URDF
    <visual> <origin>, which puts the mesh in the URDF link's frame (the frame a simulator or a
    robot cell reports the object's pose in; recognition's T_scene_model is that frame's).
    A plain file: scale 1, no origin (the model's frame is the file's)."""

    name: str
    path: Path
    scale: tuple = (1.0, 1.0, 1.0)
    origin: tuple = NO_ORIGIN

    def placed(self, points: np.ndarray) -> np.ndarray:
        """``points`` (N, 3) of the file, scaled and placed in the model's frame: the URDF's
        R(roll, pitch, yaw) (fixed axes x, y, z) times the scaled points, plus (x, y, z)."""
        from scipy.spatial.transform import Rotation

        out = np.asarray(points, dtype=np.float64) * np.asarray(self.scale)
        if tuple(self.origin) == NO_ORIGIN:
            return out
        rot = Rotation.from_euler("xyz", self.origin[3:]).as_matrix()
        return out @ rot.T + np.asarray(self.origin[:3])


def _object_folder(folder: Path) -> ModelFile:
    """An object folder of the pybullet-object-models layout: its model.urdf's <visual> mesh
    (and scale), named after the folder."""
    import xml.etree.ElementTree as ET

    urdf = folder / "model.urdf"
    try:
        root = ET.parse(urdf).getroot()
        mesh = root.find("link/visual/geometry/mesh")
    except (ET.ParseError, OSError, UnicodeDecodeError) as exc:
        raise ModelDatabaseError(f"{urdf} is not readable URDF: {exc}") from None
    name = None if mesh is None else mesh.get("filename")
    if not name or not (folder / name).is_file():
        raise ModelDatabaseError(f"{urdf} names no <visual> mesh that is in {folder}")
    try:
        scale = tuple(float(v) for v in (mesh.get("scale") or "1 1 1").split())
    except ValueError:
        scale = ()
    if len(scale) != 3 or not all(np.isfinite(scale)) or min(scale) <= 0:
        raise ModelDatabaseError(f"{urdf}: the visual mesh's scale must be three positive "
                                 f"numbers, got {mesh.get('scale')!r}")
    return ModelFile(folder.name, folder / name, scale, _visual_origin(root, urdf))


def _visual_origin(root, urdf: Path) -> tuple:
    """The (x, y, z, roll, pitch, yaw) of the URDF's first <visual> <origin> (none: zeros)."""
    origin = root.find("link/visual/origin")
    if origin is None:
        return NO_ORIGIN
    try:
        xyz = tuple(float(v) for v in (origin.get("xyz") or "0 0 0").split())
        rpy = tuple(float(v) for v in (origin.get("rpy") or "0 0 0").split())
    except ValueError:
        xyz = rpy = ()
    if len(xyz) != 3 or len(rpy) != 3 or not all(np.isfinite(xyz + rpy)):
        raise ModelDatabaseError(f"{urdf}: the visual <origin> must give three numbers in xyz "
                                 f"and in rpy, got xyz={origin.get('xyz')!r} "
                                 f"rpy={origin.get('rpy')!r}")
    return xyz + rpy


def _model_files(folder: Path) -> list[ModelFile]:
    """The models of a folder: its mesh and cloud files, and its object folders (sub-folders
    holding a model.urdf, the pybullet-object-models layout: the <visual> mesh)."""
    if not folder.exists():
        raise ModelDatabaseError(f"model folder not found: {folder}")
    if not folder.is_dir():
        raise ModelDatabaseError(f"not a folder: {folder}")
    files = [ModelFile(p.stem, p) for p in sorted(folder.iterdir())
             if p.is_file() and p.suffix.lower() in MODEL_SUFFIXES and not p.name.startswith(".")]
    files += [_object_folder(d) for d in sorted(folder.iterdir())
              if d.is_dir() and (d / "model.urdf").is_file()]
    if not files:
        raise ModelDatabaseError(f"no model files (.obj .stl .off .ply .pcd .xyz .npy) or object "
                                 f"folders (with a model.urdf) in {folder}")
    names = [f.name for f in files]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ModelDatabaseError(f"two models named {twice[0]!r} in {folder}: give each its own name")
    return files


def _file_key(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()


def _volume_centroid(v: np.ndarray, f: np.ndarray):
    """Centroid of the solid a closed, consistently oriented mesh bounds (None if not closed)."""
    tri = v[f]
    signed = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    vol = signed.sum()
    if abs(vol) < LENGTH_TOL:
        return None
    return (signed[:, None] * tri.sum(axis=1) / 4.0).sum(axis=0) / vol


def _raycasting(mesh):
    from .._common import o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    return scene


def _outer_surface(mesh, pts: np.ndarray) -> np.ndarray:
    """The samples (N, 3) on the mesh's outer surface. A mesh built from touching or overlapping
    parts has faces inside the solid, which no camera can see: a sample is kept when at least one
    of 64 rays from it escapes the mesh."""
    from .._common import o3d

    scene = _raycasting(mesh)
    dirs = fibonacci_sphere(64)
    origins = np.repeat(pts, len(dirs), axis=0) + RAY_OFFSET * np.tile(dirs, (len(pts), 1))
    rays = np.hstack([origins, np.tile(dirs, (len(pts), 1))]).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().reshape(len(pts), len(dirs))
    outer = pts[np.isinf(hit).any(axis=1)]
    return outer


def _outward(mesh, pts: np.ndarray, sign: float) -> np.ndarray:
    """The outward normal (N, 3) of the triangle nearest each point (sign: the winding's, a
    negative total volume meaning inward-facing triangles)."""
    from .._common import o3d

    near = _raycasting(mesh).compute_closest_points(o3d.core.Tensor(pts.astype(np.float32)))
    return sign * near["primitive_normals"].numpy().astype(np.float64)


MODEL_SIZE = (0.001, 2.0)     # m: a model's largest extent outside this is no graspable object


def _check_size(path: Path, pts: np.ndarray) -> None:
    """A model's extent must be that of a graspable object in metres (MODEL_SIZE): a CAD export
    in millimetres is 1000 times too large, named so."""
    ext = pts.max(axis=0) - pts.min(axis=0)
    size = float(ext.max())
    lo, hi = MODEL_SIZE
    if lo <= size <= hi:
        return
    dims = " x ".join(f"{e:.4g}" for e in ext)
    hint = (f"; in millimetres it would be {size / 1000:.4g} m: scale it by 0.001"
            if lo <= size / 1000 <= hi else "")
    raise ModelDatabaseError(f"model {path.name} is {dims} m across, outside {lo:g}-{hi:g} m: "
                             f"models are in metres{hint}" if size > 0 else
                             f"model {path.name} is degenerate: all its points coincide")


def _load_mesh_of(folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), faces (F, 3)) of an object folder's <visual> mesh, scaled and placed in
    the URDF link's frame (ModelFile.placed)."""
    src = _object_folder(Path(folder))
    mesh = _read_mesh(src.path)
    if mesh is None:
        raise ModelDatabaseError(f"unreadable model {src.path.name}: no triangles")
    return src.placed(np.asarray(mesh.vertices)), np.asarray(mesh.triangles)


def _read_mesh(path: Path):
    """An Open3D TriangleMesh of a mesh file, None when it holds no triangles."""
    from .._common import o3d

    try:
        mesh = o3d.io.read_triangle_mesh(str(path))
        if len(mesh.triangles) == 0 and path.suffix.lower() == ".obj":
            mesh = _polygon_obj(path)
    except Exception:
        return None
    return mesh if mesh is not None and len(mesh.triangles) else None


def _polygon_obj(path: Path):
    """An OBJ whose faces have four or more corners (a scan's quads), which Open3D's reader
    skips: its ``v`` and ``f`` lines, each face split into a fan of triangles (None when it has
    none). Read here, not by Open3D's Assimp reader, which crashes on malformed files."""
    from .._common import o3d

    vertices, faces = [], []
    with path.open("r", errors="replace") as fh:
        for line in fh:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v" and len(parts) >= 4:
                vertices.append([float(x) for x in parts[1:4]])
            elif parts[0] == "f" and len(parts) >= 4:
                idx = [int(c.split("/")[0]) for c in parts[1:]]
                idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
                faces += [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not len(f) or f.min() < 0 or f.max() >= len(v):
        return None
    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))


def _load_model(source: ModelFile, voxel_size: float, seed: int):
    """Surface samples (N, 3), their outward directions (N, 3), the centroid and its kind of
    one model file (its coordinates scaled and placed: ModelFile.placed)."""
    path = source.path
    from .._common import o3d

    suffix = path.suffix.lower()
    mesh = None
    if suffix == ".ply":          # checked before Open3D reads it (perception/headers.py)
        from ..perception.cloud_io import MAX_POINTS
        from ..perception.headers import check_ply

        try:
            check_ply(path, MAX_POINTS)
        except PairgraspError as exc:
            raise ModelDatabaseError(f"unreadable model {path.name}: {exc}") from None
    if suffix in MESH_SUFFIXES:
        mesh = _read_mesh(path)
        if mesh is None and suffix not in CLOUD_SUFFIXES:
            raise ModelDatabaseError(f"unreadable model {path.name}: no triangles could be read "
                                     f"from this {suffix} file")
    if mesh is not None:
        mesh.vertices = o3d.utility.Vector3dVector(source.placed(np.asarray(mesh.vertices)))
        v = np.asarray(mesh.vertices, dtype=np.float64)
        f = np.asarray(mesh.triangles, dtype=np.int64)
        if not np.isfinite(v).all():
            raise ModelDatabaseError(f"model {path.name} has NaN or infinite vertices")
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise ModelDatabaseError(f"model {path.name} has triangles with vertex indices "
                                     f"outside its {len(v)} vertices")
        _check_size(path, v[np.unique(f)])
        tri = v[f]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
        if not area > 0:
            raise ModelDatabaseError(f"model {path.name} is degenerate: its triangles have no "
                                     "area (collinear or repeated vertices)")
        n = int(np.clip(8 * area / voxel_size ** 2, 500, 200000))
        pts = _outer_surface(mesh, sample_surface(v, f, n, seed=seed))
        closed = mesh.is_edge_manifold() and mesh.is_vertex_manifold() and \
            len(mesh.get_non_manifold_edges(allow_boundary_edges=False)) == 0
        c = _volume_centroid(v, f) if closed else None
        kind = "volume" if c is not None else "surface"
        tri = v[f]
        sign = 1.0 if np.einsum("ij,ij->", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) >= 0 else -1.0
    else:
        from ..perception.cloud_io import load_cloud

        try:
            pts = load_cloud(path)
        except PairgraspError as exc:
            raise ModelDatabaseError(f"unreadable model {path.name}: {exc}") from None
        pts = source.placed(finite_rows(pts))
        if len(pts):
            _check_size(path, pts)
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


def build_database(folder, *, params=None, voxel_size: float | None = None, seed: int = 0,
                   rebuild: bool = False):
    """Load (or build and cache) the model database in ``folder``.

    params : config.RecognitionParams (its voxel_size; ``voxel_size`` overrides it). seed :
        seeds the surface sampling (SceneParams.seed on the command line). Returns (models, info): whether the cache was used or rebuilt and why,
        and the build time per model.
    """
    if params is None:
        from ..config import RecognitionParams

        params = RecognitionParams()
    voxel_size = params.voxel_size if voxel_size is None else voxel_size
    folder = Path(folder)
    files = _model_files(folder)
    key = {"version": CACHE_VERSION, "voxel_size": voxel_size, "seed": seed,
           "fpfh": [list(sc) for sc in FPFH_SCALES],
           "views": [VIEW_DIRECTIONS, len(D2_BINS) - 1, float(D2_BINS[-1]), D2_PAIRS]}
    hashes = {f.name: [f.path.name, _file_key(f.path), list(f.scale), list(f.origin)]
              for f in files}
    cache = folder / CACHE_NAME
    reason = "rebuild asked"
    if not rebuild:
        models, reason = _read_cache(cache, key, hashes)
        if models is not None:
            return models, {"cache": "used", "path": str(cache), "models": len(models)}
    models, times = [], []
    with one_thread():      # the same cache from the same files (Open3D's parallel sums differ)
        for f in files:
            t0 = time.perf_counter()
            models.append(_build_model(f, voxel_size, seed))
            times.append(1000 * (time.perf_counter() - t0))
    _write_cache(cache, key, hashes, models)
    return models, {"cache": "rebuilt", "reason": reason, "path": str(cache), "models": len(models),
                    "build_ms_per_model": times}


def _build_model(source: ModelFile, voxel_size: float, seed: int) -> Model:
    pts, outward, centroid, kind = _load_model(source, voxel_size, seed)
    pcd, fpfh = features(pts, voxel_size, toward=outward)
    return Model(name=source.name, points=pts, normals=np.asarray(pcd.normals),
                 fpfh=np.stack([np.asarray(f.data) for f in fpfh]),
                 centroid=np.asarray(centroid, dtype=float), centroid_kind=kind)


def _read_cache(cache: Path, key: dict, hashes: dict):
    """(models, None) from a cache built with ``key`` from files with these ``hashes``, else
    (None, why not)."""
    if cache.is_symlink():
        return None, "the cache is a symbolic link (not trusted; replaced by a file)"
    if not cache.exists():
        return None, "no cache"
    try:
        with np.load(cache, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("params") != key:
                return None, "parameters changed"
            if meta.get("files") != hashes:
                return None, "a model file changed"
            models = [Model(name=m["name"], points=z[f"p{k}"], normals=z[f"n{k}"],
                            fpfh=z[f"f{k}"], centroid=z[f"c{k}"], centroid_kind=m["kind"])
                      for k, m in enumerate(meta["models"])]
            views = [z[f"v{k}"] for k in range(len(models))]
    except Exception as exc:  # a corrupt cache is rebuilt, never trusted
        return None, f"cache unreadable ({type(exc).__name__})"
    for m in models:
        n = len(m.points)
        ok = (m.points.shape == (n, 3) and m.normals.shape == (n, 3) and m.fpfh.ndim == 3
              and m.fpfh.shape[2] == n and m.centroid.shape == (3,) and n >= MIN_MODEL_POINTS
              and all(np.issubdtype(a.dtype, np.floating) and np.isfinite(a).all()
                      for a in (m.points, m.normals, m.fpfh, m.centroid)))
        if not ok:
            return None, f"cache holds invalid arrays for model {m.name!r} (rebuilt)"
    for m, v in zip(models, views):
        if not (v.ndim == 2 and v.shape[1] == len(D2_BINS) - 1 and len(v)
                and np.issubdtype(v.dtype, np.floating) and np.isfinite(v).all()):
            return None, f"cache holds invalid view descriptors for model {m.name!r} (rebuilt)"
        m.__dict__["views"] = v          # Model.views, as computed when the cache was written
    return models, None


def _write_cache(cache: Path, key: dict, hashes: dict, models: list[Model]) -> None:
    arrays = {}
    for k, m in enumerate(models):
        arrays.update({f"p{k}": m.points, f"n{k}": m.normals, f"f{k}": m.fpfh, f"c{k}": m.centroid,
                       f"v{k}": m.views})
    meta = {"params": key, "files": hashes,
            "models": [{"name": m.name, "kind": m.centroid_kind} for m in models]}
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, meta=json.dumps(meta), **arrays)
    try:   # renamed over the cache when complete (a symlink there is replaced, not followed)
        write_atomic(cache, buf.getvalue())
    except OSError:
        pass  # a read-only model folder: use the models without caching them
