"""The simulated cell in pybullet: a table, an object dropped onto it, an eye-to-hand depth camera.

World frame: z up, the table top at z = 0. Physics (stated in every trial's JSON): gravity
9.81 m/s^2, lateral friction FRICTION on fingers and objects, time step 1/240 s. Objects keep the
masses of their assets; generated ones get DENSITY kg/m^3.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..perception.camera import KINECT_V1, Intrinsics
from ..synthetic.scenes import camera_on_sphere, degrade_depth

GRAVITY = 9.81
FRICTION = 0.8
DENSITY = 800.0
TIME_STEP = 1.0 / 240.0
NAMED_OBJECTS = ("mug", "duck", "teddy", "revolving-body", "l-bracket", "t-profile",
                 "stepped-shaft", "hex-prism", "box")


def pybullet():
    try:
        import pybullet as p
        import pybullet_data
    except ImportError:  # pragma: no cover
        from ..errors import PairgraspError

        raise PairgraspError("the simulation needs pybullet: pip install pybullet") from None
    return p, pybullet_data


@dataclass
class World:
    client: int
    table: int
    obj: int
    object_name: str
    object_mass: float
    at_rest: bool               # settle's verdict: still before the camera looked


def connect() -> int:
    p, pd = pybullet()
    cid = p.connect(p.DIRECT)
    p.setAdditionalSearchPath(pd.getDataPath(), physicsClientId=cid)
    p.setGravity(0, 0, -GRAVITY, physicsClientId=cid)
    p.setTimeStep(TIME_STEP, physicsClientId=cid)
    p.setPhysicsEngineParameter(numSolverIterations=150, physicsClientId=cid)
    return cid


def _mesh_body(cid, vertices, faces, parts, color):
    """A dynamic body: visual = the mesh, collision = its convex parts (exact for our shapes);
    parts "convex" means the mesh itself, which is convex (its convex hull is the collision)."""
    p, _ = pybullet()
    vis = p.createVisualShape(p.GEOM_MESH, vertices=vertices.tolist(), indices=faces.ravel().tolist(),
                              rgbaColor=color, physicsClientId=cid)
    if parts == "convex":
        from scipy.spatial import ConvexHull

        col = p.createCollisionShape(p.GEOM_MESH, vertices=vertices.tolist(), physicsClientId=cid)
        mass = DENSITY * float(ConvexHull(vertices).volume)
        body = p.createMultiBody(baseMass=mass, baseCollisionShapeIndex=col,
                                 baseVisualShapeIndex=vis, physicsClientId=cid)
        return body, mass
    types, kw = [], {"halfExtents": [], "radii": [], "lengths": [], "collisionFramePositions": []}
    volume = 0.0
    for part in parts:
        if part[0] == "box":
            _, c, size = part
            types.append(p.GEOM_BOX)
            kw["halfExtents"].append([s / 2 for s in size])
            kw["radii"].append(0)
            kw["lengths"].append(0)
            kw["collisionFramePositions"].append(list(c))
            volume += float(np.prod(size))
        else:
            _, c, radius, height = part
            types.append(p.GEOM_CYLINDER)
            kw["halfExtents"].append([0, 0, 0])
            kw["radii"].append(radius)
            kw["lengths"].append(height)
            kw["collisionFramePositions"].append(list(c))
            volume += np.pi * radius ** 2 * height
    col = p.createCollisionShapeArray(types, physicsClientId=cid, **kw)
    mass = DENSITY * volume
    body = p.createMultiBody(baseMass=mass, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                             physicsClientId=cid)
    return body, mass


def _lathe_parts(profile_mesh_scale: float, slices: int = 24):
    """Cylinder slices approximating the revolving body (for its collision shape)."""
    from ..synthetic.shapes import REVOLVING_BODY_PROFILE, profile_radius

    prof = np.asarray(REVOLVING_BODY_PROFILE)
    edges = np.linspace(prof[0, 0], prof[-1, 0], slices + 1)
    r = profile_radius(prof, 0.5 * (edges[1:] + edges[:-1]))
    s = profile_mesh_scale
    return [("cylinder", (0.0, 0.0, s * 0.5 * (a + b)), s * ri, s * (b - a))
            for a, b, ri in zip(edges[:-1], edges[1:], r)]


URDF_OBJECTS = {"mug": "objects/mug.urdf", "duck": "duck_vhacd.urdf", "teddy": "teddy_vhacd.urdf"}


def check_object(name: str) -> str:
    """``name`` if the simulation knows the object, else InvalidParameter naming the choices."""
    from ..errors import InvalidParameter
    from . import ycb

    if ycb.is_ycb(name):
        return ycb.PREFIX + str(ycb.check_folder(name[len(ycb.PREFIX):]))
    if name.startswith("random:"):
        k = name.split(":", 1)[1]
        if k.isdigit() and 0 <= int(k) <= 999:
            return name
    elif name in NAMED_OBJECTS or name in URDF_OBJECTS:
        return name
    raise InvalidParameter(f"unknown object {name!r}: choose random:0 .. random:999, "
                           "ycb:FOLDER (an object folder of pybullet-object-models) or one of "
                           + ", ".join(NAMED_OBJECTS))


def urdf_path(name: str) -> str | None:
    """pybullet_data's URDF of a named object ('random:NNN' for its random_urdfs, mug, duck,
    teddy), a real object's model.urdf ('ycb:FOLDER', sim/ycb.py), or None for the objects
    pairgrasp generates itself."""
    from . import ycb

    if ycb.is_ycb(name):
        return ycb.urdf_of(name)
    if name.startswith("random:"):
        k = int(name.split(":", 1)[1])
        return os.path.join("random_urdfs", f"{k:03d}", f"{k:03d}.urdf")
    return URDF_OBJECTS.get(name)


def spawn_object(cid, name: str, rng, friction: float = FRICTION) -> tuple[int, float]:
    """Load a named object ('random:NNN' for pybullet_data's random_urdfs, 'ycb:FOLDER' for a
    real scanned one) above the table in a random orientation. Returns (body id, mass in kg)."""
    p, pd = pybullet()
    from ..synthetic import shapes
    from . import ycb

    yaw = rng.uniform(0, 2 * np.pi)
    pos = [rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), 0.12]
    if name.startswith("random:") or ycb.is_ycb(name):
        orn = p.getQuaternionFromEuler(rng.uniform(0, 2 * np.pi, 3).tolist())
        body = p.loadURDF(urdf_path(name), pos, orn, physicsClientId=cid)
        if ycb.is_ycb(name):
            drop_onto_table(cid, body)
    elif name in URDF_OBJECTS:
        orn = p.getQuaternionFromEuler([0, 0, yaw] if name == "mug" else [np.pi / 2, 0, yaw])
        body = p.loadURDF(urdf_path(name), pos, orn, physicsClientId=cid)
    else:
        color = [0.75, 0.45, 0.2, 1.0]
        if name == "revolving-body":
            v, f = shapes.revolving_body(0.45)
            parts = _lathe_parts(0.45)
        elif name == "box":
            v, f = shapes.box((0.05, 0.035, 0.08))
            parts = [("box", (0, 0, 0.04), (0.05, 0.035, 0.08))]
        elif name == "hex-prism":
            v, f = shapes.hex_prism()
            parts = "convex"
        elif name in shapes.WORKPIECES:
            v, f = shapes.workpiece(name)
            parts = shapes.WORKPIECES[name]
        else:
            raise ValueError(f"unknown object {name!r}")
        body, mass = _mesh_body(cid, v, f, parts, color)
        p.resetBasePositionAndOrientation(body, pos, p.getQuaternionFromEuler([0, 0, yaw]),
                                          physicsClientId=cid)
        p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=cid)
        return body, mass
    p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=cid)
    return body, float(p.getDynamicsInfo(body, -1, physicsClientId=cid)[0])


def link_pose(cid, body) -> np.ndarray:
    """(4, 4) T_world_link of ``body``: the pose of its URDF link's frame, the frame its meshes
    are given in (pybullet reports the base's inertial frame: the link's frame is that frame
    times the inverse of the URDF's <inertial> <origin>)."""
    p, _ = pybullet()
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
    info = p.getDynamicsInfo(body, -1, physicsClientId=cid)
    pos, orn = p.multiplyTransforms(pos, orn, *p.invertTransform(info[3], info[4]))
    T = np.eye(4)
    T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    T[:3, 3] = pos
    return T


def drop_onto_table(cid, body, gap: float = 0.02) -> None:
    """Move ``body`` up or down so that its lowest point is ``gap`` above the table top (z = 0):
    a real object's origin is wherever its scan put it, and a fixed drop height would start a
    large one inside the table."""
    p, _ = pybullet()
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
    lo = p.getAABB(body, physicsClientId=cid)[0]
    p.resetBasePositionAndOrientation(body, [pos[0], pos[1], pos[2] - lo[2] + gap], orn,
                                      physicsClientId=cid)


FOOTPRINT_CELL = 0.002      # m: the top-down raster of footprint_width
MAX_RAY_HITS = 64           # hits looked at along one ray at most (a body of many convex parts)
RAY_BATCH = 16000           # rays per rayTestBatch call (pybullet's limit: 2^14)


def _nth_hits(cid, starts: np.ndarray, ends: np.ndarray, n: int) -> np.ndarray:
    """(m,) the body id of each ray's n-th hit (-1: none), in batches of RAY_BATCH."""
    p, _ = pybullet()
    return np.array([r[0] for k in range(0, len(starts), RAY_BATCH)
                     for r in p.rayTestBatch(starts[k:k + RAY_BATCH].tolist(),
                                             ends[k:k + RAY_BATCH].tolist(), reportHitNumber=n,
                                             physicsClientId=cid)], dtype=np.int64)


def _hits_body(cid, body, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(n,) bool: whether each ray from ``starts`` to ``ends`` (n, 3) hits ``body`` anywhere
    along it, whatever it hits first: pybullet's n-th hits, each round over the rays still open
    (their hits so far were something else), until none is. Nothing in the world is changed:
    giving the body a collision group of its own for the rays (as this did before) makes Bullet
    drop and rebuild its contacts with the table, and a can at rest on its side rolled off by
    2 cm during the approach that followed."""
    hit = np.zeros(len(starts), dtype=bool)
    open_ = np.arange(len(starts))
    for n in range(MAX_RAY_HITS):
        if not len(open_):
            break
        ids = _nth_hits(cid, starts[open_], ends[open_], n)
        hit[open_[ids == body]] = True
        open_ = open_[(ids >= 0) & (ids != body)]
    return hit


def footprint_width(cid, body, band: float = 0.022) -> float:
    """How wide (m) the body is across its middle, seen from above in its present pose: the
    narrowest, over the directions of the table, of its top-down silhouette's extent within a
    ``band`` (a pad's width) across it, the band anywhere in the middle half of the silhouette
    (its corners and rims left out: a gripper does not hold a box by its corner). A parallel gripper closing across
    the object's middle from above needs at least this opening; an object wider than the
    gripper's opening there does not fit it in the pose it came to rest in (the benchmark's and
    the clutter report's ``fits``). The silhouette is ray cast at FOOTPRINT_CELL spacing: each
    vertical ray's every hit is looked at (``_hits_body``), so that a neighbour lying over the
    body does not hide it."""
    p, _ = pybullet()
    lo, hi = (np.asarray(v) for v in p.getAABB(body, physicsClientId=cid))
    xs = np.arange(lo[0], hi[0] + FOOTPRINT_CELL, FOOTPRINT_CELL)
    ys = np.arange(lo[1], hi[1] + FOOTPRINT_CELL, FOOTPRINT_CELL)
    gx, gy = (a.ravel() for a in np.meshgrid(xs, ys))
    top, bottom = hi[2] + 0.05, lo[2] - 0.05
    hits = _hits_body(cid, body, np.column_stack([gx, gy, np.full(len(gx), top)]),
                      np.column_stack([gx, gy, np.full(len(gx), bottom)]))
    xy = np.column_stack([gx, gy])[hits]
    if len(xy) == 0:
        return 0.0
    xy = xy - xy.mean(axis=0)
    best = np.inf
    for a in np.linspace(0.0, np.pi, 36, endpoint=False):
        along = xy @ [np.cos(a), np.sin(a)]
        across = xy @ [-np.sin(a), np.cos(a)]
        reach = (across.max() - across.min()) / 4          # the middle half across
        for o in np.arange(-reach, reach + FOOTPRINT_CELL, 2 * FOOTPRINT_CELL):
            mine = along[np.abs(across - o) <= band / 2]
            if len(mine):
                best = min(best, float(mine.max() - mine.min()) + FOOTPRINT_CELL)
    return best


TABLE_HALF = (0.4, 0.35, 0.015)   # m, half extents; the top at z = 0


def add_table(cid: int, friction: float = FRICTION) -> int:
    """The table (a box, its top at z = 0) in client ``cid``."""
    p, _ = pybullet()
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=TABLE_HALF, physicsClientId=cid)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=TABLE_HALF, rgbaColor=[0.6, 0.6, 0.6, 1],
                              physicsClientId=cid)
    table = p.createMultiBody(0, col, vis, [0, 0, -TABLE_HALF[2]], physicsClientId=cid)
    p.changeDynamics(table, -1, lateralFriction=friction, physicsClientId=cid)
    return table


def build_world(object_name: str, rng, friction: float = FRICTION) -> World:
    """Table + object (lateral friction ``friction``), the object settled from its random drop."""
    cid = connect()
    table = add_table(cid, friction)
    obj, mass = spawn_object(cid, object_name, rng, friction)
    at_rest = settle(cid, obj)
    return World(client=cid, table=table, obj=obj, object_name=object_name, object_mass=mass,
                 at_rest=at_rest)


STILL_TIME = 2.0           # s: how long the bodies must stay put before the camera looks
STILL_MOVE = 1e-3          # m: ... moving less than this
STILL_TURN = np.radians(1.0)   # rad: ... and turning less than this
REST_SPEED = 1e-3          # m/s: and at the end slower than this
REST_SPIN = 1e-2           # rad/s: ... and turning slower than this


def settle(cid, bodies, *, max_steps: int = 4800) -> bool:
    """Step until every one of ``bodies`` (a body or a list) has stayed within STILL_MOVE and
    STILL_TURN of where it was for STILL_TIME and is slower than REST_SPEED and REST_SPIN at
    its end (or max_steps). Returns whether they did.

    A low speed for an instant is not rest: an object perched on an edge of its collision hull
    (a can lying on its side) passes through zero speed and rolls on a second later, into the
    fingers coming down on the plan made from its image. STILL_TIME is longer than a trial's
    approach and close: what the camera saw is where the fingers find it."""
    p, _ = pybullet()
    bodies = [bodies] if isinstance(bodies, int) else list(bodies)
    check = 20                                   # steps between two looks at the poses
    need = int(round(STILL_TIME / TIME_STEP))

    def poses():
        return [p.getBasePositionAndOrientation(b, physicsClientId=cid) for b in bodies]

    start, since = poses(), 0
    for k in range(1, max_steps + 1):
        p.stepSimulation(physicsClientId=cid)
        if k % check:
            continue
        now = poses()
        still = all(np.linalg.norm(np.subtract(a[0], b[0])) < STILL_MOVE and
                    2 * np.arccos(min(1.0, abs(float(np.dot(a[1], b[1]))))) < STILL_TURN
                    for a, b in zip(start, now))
        if not still:
            start, since = now, k
        elif k - since >= need and all(
                np.linalg.norm(v) < REST_SPEED and np.linalg.norm(w) < REST_SPIN
                for v, w in (p.getBaseVelocity(b, physicsClientId=cid) for b in bodies)):
            return True
    return False


def random_camera(rng, target, distance=None, elevation=None) -> np.ndarray:
    """T_world_camera 0.5-0.8 m from ``target``, 35-70 degrees above the table, any azimuth;
    ``distance`` (m) and ``elevation`` (rad): another (min, max) range for either. The same three
    draws of ``rng`` either way."""
    d = rng.uniform(0.5, 0.8) if distance is None else rng.uniform(*distance)
    e = np.radians(rng.uniform(35, 70)) if elevation is None else rng.uniform(*elevation)
    return camera_on_sphere(target, d, e, rng.uniform(0, 2 * np.pi))


def opposite_camera(T_world_camera: np.ndarray, target) -> np.ndarray:
    """T_world_camera of a second camera looking at ``target`` from the opposite side: the same
    distance and elevation as ``T_world_camera``'s, its azimuth turned by pi about the vertical."""
    target = np.asarray(target, dtype=float)
    v = np.asarray(T_world_camera, dtype=float)[:3, 3] - target
    dist = float(np.linalg.norm(v))
    return camera_on_sphere(target, dist, float(np.arcsin(v[2] / dist)),
                            float(np.arctan2(v[1], v[0])) + np.pi)


@dataclass(frozen=True)
class Sensor:
    """How the simulated camera degrades and clips depth: Kinect-like ``noise`` on or off, the
    share of pixels dropped, the near and far clipping planes (m)."""

    noise: bool = True
    dropout: float = 0.01
    near: float = 0.05
    far: float = 3.0


KINECT_LIKE = Sensor()
EXACT = Sensor(noise=False, dropout=0.0)      # no noise, no dropped pixel (tests)


def render(cid, T_world_camera: np.ndarray, intrinsics: Intrinsics = KINECT_V1, *, seed=0,
           sensor: Sensor = KINECT_LIKE, segmentation: bool = False):
    """Depth (H, W) metres degraded as ``sensor`` says, and the colour image (H, W, 3) uint8,
    from pybullet's TinyRenderer (headless); with ``segmentation`` also the body id of each
    pixel (H, W) int (-1: none)."""
    p, _ = pybullet()
    noise, dropout, near, far = sensor.noise, sensor.dropout, sensor.near, sensor.far
    w, h = intrinsics.width, intrinsics.height
    # OpenGL camera axes are OpenCV's with y and z flipped
    T_gl = T_world_camera @ np.diag([1.0, -1.0, -1.0, 1.0])
    view = np.linalg.inv(T_gl).T.ravel().tolist()  # column-major
    fov_y = np.degrees(2 * np.arctan(h / (2 * intrinsics.fy)))
    proj = p.computeProjectionMatrixFOV(fov_y, w / h, near, far)
    _, _, rgba, zbuf, seg = p.getCameraImage(w, h, view, proj, renderer=p.ER_TINY_RENDERER,
                                             physicsClientId=cid)
    zbuf = np.asarray(zbuf, dtype=np.float64).reshape(h, w)
    depth = far * near / (far - (far - near) * zbuf)  # the z-buffer to metres along the axis
    depth[zbuf >= 1.0 - 1e-7] = np.nan
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3]
    depth = degrade_depth(depth, intrinsics, noise=noise, dropout=dropout, seed=seed)
    if segmentation:
        return depth, rgb, np.asarray(seg, dtype=np.int64).reshape(h, w)
    return depth, rgb
