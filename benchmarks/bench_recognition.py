"""Recognition accuracy and speed: single Kinect-like views (0.5-0.8 m, 35-70 degrees,
sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 m, 1% dropped pixels) of the ten built-in models in random
poses, recognised against all ten.

Prints: the right-model rate, and for the right matches the rate with rotation error <= 5 degrees
(modulo each model's symmetries) and centroid error <= 5 mm; recognition time per object
(median) against 10 models; the database build time per model. Also compares, in the same run,
the defaults with no axis hypotheses, with no re-tries and with 5000 RANSAC iterations.

With --catalogue N: a database of N models (the ten built-in ones, the same ten at 0.7x, the
rest pybullet_data's random_urdfs meshes at their URDF scale), one view of each (seeds never
tuned on), recognised with the prefilter registering the 8 nearest by view descriptor (the
default), with every model the size test keeps (prefilter = 0) and with 5000 RANSAC
iterations (the default until session 10, now 3000), in the same run: right model, ADD-S <= 5 mm
among the right ones (the mean distance from each model point
in the true pose to the nearest model point in the estimated one, as in YCB-Video), time per
object median and p95, and every confusion (a 0.7x look-alike taken for its original or back).

Run:  python benchmarks/bench_recognition.py [--views 10] [--catalogue 50]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_recognition import single_view  # noqa: E402  (the tests' view generator)

from pairgrasp.recognition import build_database, recognize, rotation_error  # noqa: E402
from pairgrasp.synthetic.models import BUILTIN_MODELS, write_builtin_models  # noqa: E402


def score(views, models, kwargs, pose_ok):
    """Recognise each view (name, points, T_true, camera): (right, right with pose_ok(name,
    match, T_true), times ms, confusions {"true->got": count})."""
    right = good = 0
    times, confusions = [], {}
    for name, pts, T, cam in views:
        t = time.perf_counter()
        match, _ = recognize(pts, models, viewpoint=cam[:3, 3], **kwargs)
        times.append(1000 * (time.perf_counter() - t))
        got = match.model.name if match else "none"
        if got != name:
            confusions[f"{name}->{got}"] = confusions.get(f"{name}->{got}", 0) + 1
            continue
        right += 1
        good += bool(pose_ok(name, match, T))
    return right, good, times, confusions


def _random_meshes(n: int):
    """(name, vertices, faces) of pybullet_data's first random_urdfs meshes, at their URDF scale."""
    import re

    import pybullet_data

    from pairgrasp._common import o3d

    root = Path(pybullet_data.getDataPath()) / "random_urdfs"
    out = []
    for k in range(1000):
        if len(out) == n:
            break
        urdf = root / f"{k:03d}" / f"{k:03d}.urdf"
        if not urdf.is_file():
            continue
        scale = float(re.search(r'scale="([0-9.eE+-]+)', urdf.read_text()).group(1))
        mesh = o3d.io.read_triangle_mesh(str(urdf.with_suffix(".obj")))
        v, f = np.asarray(mesh.vertices) * scale, np.asarray(mesh.triangles)
        if len(f) >= 4:
            out.append((f"random-{k:03d}", v, f))
    return out


def catalogue(n: int, seed: int = 7100, variants=None) -> None:
    from scipy.spatial import cKDTree

    from pairgrasp.perception.camera import KINECT_V1, depth_to_valid_points, transform_points
    from pairgrasp.synthetic.models import write_obj
    from pairgrasp.synthetic.scenes import Scene, camera_on_sphere
    from scipy.spatial.transform import Rotation

    meshes = [(name, *BUILTIN_MODELS[name][0]()) for name in sorted(BUILTIN_MODELS)]
    meshes += [(f"{name}-0.7x", v * 0.7, f) for name, v, f in list(meshes)]
    meshes += _random_meshes(max(0, n - len(meshes)))
    with tempfile.TemporaryDirectory() as d:
        for name, v, f in meshes:        # each centred on its box: the model frame of the views
            write_obj(Path(d) / f"{name}.obj", v - (v.min(axis=0) + v.max(axis=0)) / 2, f)
        t0 = time.perf_counter()
        models, _ = build_database(d, rebuild=True)
        by_name = {m.name: m for m in models}
        print(f"\ncatalogue: {len(models)} models (10 built-in, their 0.7x look-alikes, "
              f"{len(models) - 20} random_urdfs), built in {time.perf_counter() - t0:.0f} s")
        views = []
        for k, (name, v, f) in enumerate(meshes):
            rng = np.random.default_rng([seed, k])
            T = np.eye(4)
            T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
            T[:3, 3] = [0.0, 0.0, 0.1]
            cam = camera_on_sphere([0, 0, 0.1], rng.uniform(0.5, 0.8), np.radians(rng.uniform(35, 70)),
                                   rng.uniform(0, 2 * np.pi))
            centred = v - (v.min(axis=0) + v.max(axis=0)) / 2
            depth = Scene().add(centred, f, T=T).render(cam, seed=seed + k)
            pts = transform_points(cam, depth_to_valid_points(depth, KINECT_V1))
            if len(pts) >= 50:
                views.append((name, pts, T, cam))
        print(f"{len(views)} views (one per model with at least 50 points seen)")
        for label, kw in variants or (("prefilter: the 8 nearest registered (default)", {}),
                                      ("every model the size test keeps", {"prefilter": 0}),
                                      ("RANSAC 5000 iterations (before)",
                                       {"ransac_iterations": 5000})):
            def add_s_ok(name, match, T):
                m = by_name[name]
                true = m.points @ T[:3, :3].T + T[:3, 3]
                est = m.points @ match.pose[:3, :3].T + match.pose[:3, 3]
                return float(cKDTree(est).query(true, k=1)[0].mean()) <= 0.005

            right, good, times, confusions = score(views, models, kw, add_s_ok)
            n_v = len(views)
            times.sort()
            print(f"{label}: right model {right}/{n_v} = {100 * right / n_v:.1f}%; ADD-S <= 5 mm "
                  f"{good}/{right} = {100 * good / max(right, 1):.1f}% of those; time per object "
                  f"median {statistics.median(times):.0f} ms, p95 {times[int(0.95 * (n_v - 1))]:.0f} ms")
            looks = sum(v for k, v in confusions.items()
                        if k.replace("-0.7x", "").split("->")[0] == k.replace("-0.7x", "").split("->")[1])
            print(f"  look-alikes confused: {looks}; confusions: " +
                  (", ".join(f"{k} {v}" for k, v in sorted(confusions.items())) or "none"))


def resting_poses(urdf: Path, n: int, seed: int) -> list[np.ndarray]:
    """n poses T_world_link in which the object of ``urdf`` comes to rest on the table z = 0,
    each dropped from its own random orientation (pybullet)."""
    import pybullet as p

    from pairgrasp.sim.world import link_pose

    out = []
    for k in range(n):
        rng = np.random.default_rng([seed, k])
        cid = p.connect(p.DIRECT)
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
        p.createMultiBody(0, plane, physicsClientId=cid)
        q = Rotation.random(random_state=int(rng.integers(1 << 30))).as_quat()
        body = p.loadURDF(str(urdf), [0, 0, 0.15], q.tolist(), physicsClientId=cid)
        for _ in range(900):
            p.stepSimulation(physicsClientId=cid)
        out.append(link_pose(cid, body))
        p.disconnect(cid)
    return out


def real_views(folders: list[Path], poses: int, seed: int) -> list:
    """(name, points, T_world_model, camera) views of each object folder's visual mesh in
    ``poses`` resting poses, each from a Kinect-like camera 0.5-0.8 m away, 35-70 degrees up."""
    from pairgrasp.perception.camera import KINECT_V1, depth_to_valid_points, transform_points
    from pairgrasp.recognition.database import _load_mesh_of
    from pairgrasp.synthetic.scenes import Scene, camera_on_sphere

    views = []
    for j, folder in enumerate(folders):
        v, f = _load_mesh_of(folder)
        for k, T in enumerate(resting_poses(folder / "model.urdf", poses, seed + j)):
            rng = np.random.default_rng([seed, j, k])
            centre = T[:3, :3] @ ((v.min(axis=0) + v.max(axis=0)) / 2) + T[:3, 3]
            cam = camera_on_sphere(centre, rng.uniform(0.5, 0.8), np.radians(rng.uniform(35, 70)),
                                   rng.uniform(0, 2 * np.pi))
            depth = Scene().add(v, f, T=T).render(cam, seed=seed + 31 * j + k)
            pts = transform_points(cam, depth_to_valid_points(depth, KINECT_V1))
            if len(pts) >= 50:
                views.append((folder.name, pts, T, cam))
    return views


SYMMETRIC = ("MasterChefCan", "TennisBall")      # ADD-S is their measure; ADD for the others


def _synthetic_catalogue(d: Path, n: int) -> None:
    """The existing catalogue's n meshes (built-in, 0.7x look-alikes, random_urdfs) in ``d``."""
    from pairgrasp.synthetic.models import write_obj

    meshes = [(name, *BUILTIN_MODELS[name][0]()) for name in sorted(BUILTIN_MODELS)]
    meshes += [(f"{name}-0.7x", v * 0.7, f) for name, v, f in list(meshes)]
    meshes += _random_meshes(max(0, n - len(meshes)))
    for name, v, f in meshes[:n]:
        write_obj(d / f"{name}.obj", v - (v.min(axis=0) + v.max(axis=0)) / 2, f)


def _real_score(views, models, known: bool) -> dict:
    """Right model, ADD-S and ADD of the right ones (known objects), or how many views were
    matched to any model (objects outside the catalogue); time per object."""
    from scipy.spatial import cKDTree

    by_name = {m.name: m for m in models}
    out = {"views": len(views), "right": 0, "adds_ok": 0, "matched": 0, "times": [], "adds": [],
           "add": [], "confusions": {}}
    for name, pts, T, cam in views:
        t = time.perf_counter()
        match, _ = recognize(pts, models, viewpoint=cam[:3, 3], support=np.array([0, 0, 1.0, 0]))
        out["times"].append(1000 * (time.perf_counter() - t))
        got = match.model.name if match else "none"
        out["matched"] += match is not None
        if not known or got != name:
            if known or match is not None:
                key = f"{name}->{got}"
                out["confusions"][key] = out["confusions"].get(key, 0) + 1
            continue
        out["right"] += 1
        m = by_name[name]
        true = m.points @ T[:3, :3].T + T[:3, 3]
        est = m.points @ match.pose[:3, :3].T + match.pose[:3, 3]
        adds = float(cKDTree(est).query(true, k=1)[0].mean())
        out["adds"].append(adds)
        out["adds_ok"] += adds <= 0.005
        if not any(s in name for s in SYMMETRIC):
            out["add"].append(float(np.linalg.norm(true - est, axis=1).mean()))
    return out


def _report(label: str, r: dict, known: bool) -> None:
    t = sorted(r["times"])
    n = max(r["views"], 1)
    timing = (f"time per object median {statistics.median(t):.0f} ms, p95 "
              f"{t[int(0.95 * (len(t) - 1))]:.0f} ms" if t else "no views")
    if known:
        adds = f", median {1000 * statistics.median(r['adds']):.1f} mm" if r["adds"] else ""
        add = (f"; ADD of the asymmetric ones median {1000 * statistics.median(r['add']):.1f} mm"
               if r["add"] else "")
        print(f"  {label}: right model {r['right']}/{r['views']} = {100 * r['right'] / n:.1f}%; "
              f"ADD-S <= 5 mm {r['adds_ok']}/{r['right']} = "
              f"{100 * r['adds_ok'] / max(r['right'], 1):.1f}% of those{adds}{add}; {timing}")
    else:
        print(f"  {label}: matched to a model {r['matched']}/{r['views']} = "
              f"{100 * r['matched'] / n:.1f}% (should be none); {timing}")
    if r["confusions"]:
        print("    " + ", ".join(f"{k} {v}" for k, v in sorted(r["confusions"].items())))


def real(folder: Path, *, poses: int, seed: int, synthetic: int) -> None:
    """The real-mesh benchmark (--real DIR): the object folders of DIR (pybullet-object-models
    layout) as the catalogue, alone and with the existing ``synthetic`` models; views of each in
    ``poses`` resting poses; then each half of the objects as the catalogue and the views of the
    other half, which must be matched to no model."""
    import shutil

    objects = sorted(d for d in folder.iterdir() if (d / "model.urdf").is_file())
    views = real_views(objects, poses, seed)
    print(f"{len(objects)} real objects of {folder}, {len(views)} views ({poses} resting poses "
          f"each, seed {seed})")
    halves = (objects[::2], objects[1::2])
    with tempfile.TemporaryDirectory() as root:
        setups = [("the real objects alone", objects, 0)]
        if synthetic:
            setups.append((f"the real objects and {synthetic} synthetic", objects, synthetic))
        setups += [(f"half of them ({', '.join(o.name for o in h)})", h, synthetic) for h in halves]
        for k, (label, chosen, n_syn) in enumerate(setups):
            d = Path(root) / f"catalogue{k}"
            d.mkdir()
            for o in chosen:
                shutil.copytree(o, d / o.name)
            if n_syn:
                _synthetic_catalogue(d, n_syn)
            t0 = time.perf_counter()
            models, _ = build_database(d, rebuild=True)
            print(f"catalogue: {label}: {len(models)} models, built in "
                  f"{time.perf_counter() - t0:.0f} s")
            names = {o.name for o in chosen}
            inside = [v for v in views if v[0] in names]
            outside = [v for v in views if v[0] not in names]
            if k < (2 if synthetic else 1):
                _report("views of the catalogue's objects", _real_score(inside, models, True), True)
            if outside:
                _report("views of objects outside it", _real_score(outside, models, False), False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=10, help="views per model")
    ap.add_argument("--catalogue", type=int, default=0, metavar="N",
                    help="also the N-model catalogue (at least 20), with and without the prefilter")
    ap.add_argument("--seed", type=int, default=7100, help="the catalogue views' seed")
    ap.add_argument("--real", metavar="DIR", type=Path,
                    help="the real-mesh benchmark: DIR's object folders (pybullet-object-models "
                         "layout) as the catalogue (with --catalogue N's synthetic models too), "
                         "views in resting poses, and views of objects outside the catalogue")
    ap.add_argument("--poses", type=int, default=4, help="--real: resting poses per object")
    args = ap.parse_args()
    if args.real:
        real(args.real, poses=args.poses, seed=args.seed, synthetic=args.catalogue)
        return
    if args.catalogue:
        catalogue(max(20, args.catalogue), args.seed)
        return
    with tempfile.TemporaryDirectory() as d:
        write_builtin_models(d)
        t0 = time.perf_counter()
        models, info = build_database(d, rebuild=True)
        build = info["build_ms_per_model"]
        print(f"database: {len(models)} models built in {1000 * (time.perf_counter() - t0):.0f} ms "
              f"(per model: median {statistics.median(build):.0f} ms, max {max(build):.0f} ms "
              f"incl. the first call's set-up)")
        views = [(name, 1000 + 97 * k + j) for k, name in enumerate(sorted(BUILTIN_MODELS))
                 for j in range(args.views)]
        data = [(name, *single_view(name, seed)) for name, seed in views]
        variants = (("defaults", {}), ("no axis hypotheses", {"axis_hypotheses": False}),
                    ("no re-tries", {"recheck": 0}),
                    ("RANSAC 5000 iterations (before)", {"ransac_iterations": 5000}))
        for label, kwargs in variants:
            def pose_ok(name, match, T):
                er = rotation_error(match.pose[:3, :3], T[:3, :3], BUILTIN_MODELS[name][1])
                et = np.linalg.norm(match.centroid() - (T[:3, :3] @ match.model.centroid + T[:3, 3]))
                return er <= np.radians(5) and et <= 0.005

            right, good, times, confusions = score(data, models, kwargs, pose_ok)
            n = len(data)
            print(f"{label}: right model {right}/{n} = {100 * right / n:.1f}%; pose "
                  f"within 5 deg and 5 mm {good}/{right} = {100 * good / max(right, 1):.1f}% of those; "
                  f"time per object median {statistics.median(times):.0f} ms, max {max(times):.0f} ms")
            print("  confusions: " + (", ".join(f"{k} {v}" for k, v in sorted(confusions.items())) or "none"))


if __name__ == "__main__":
    main()
