"""Synthetic depth-camera scenes: a table, objects on it, a Kinect-like camera (tests, benchmarks,
the demo). Depth is rendered by ray casting (Open3D RaycastingScene), then degraded with the
Kinect noise model sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 m along the ray and dropped pixels.

World frame: z up, the table top at z = 0. Camera frame: OpenCV (x right, y down, z forward).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._common import UNIT_TOL
from ..perception.camera import KINECT_V1, Intrinsics
from .shapes import box


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_world_camera for a camera at ``eye`` looking at ``target`` (OpenCV axes, image 'up' ~ +up)."""
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < UNIT_TOL:
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def camera_on_sphere(target, distance: float, elevation: float, azimuth: float) -> np.ndarray:
    """T_world_camera looking at ``target`` from ``distance`` m, ``elevation`` rad above the table
    plane, ``azimuth`` rad around z."""
    target = np.asarray(target, dtype=float)
    d = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                  np.sin(elevation)])
    return look_at(target + distance * d, target)


def kinect_sigma(z):
    """Kinect-like depth noise standard deviation at depth z, metres."""
    return 0.0012 + 0.0019 * (np.asarray(z) - 0.4) ** 2


def degrade_depth(depth: np.ndarray, intrinsics: Intrinsics, *, noise: bool = True,
                  dropout: float = 0.01, seed=0) -> np.ndarray:
    """Kinect-like degradation of a clean depth image (metres, NaN = none): Gaussian range noise
    sigma(z) along each pixel's ray, and a fraction ``dropout`` of pixels lost. Seeded."""
    rng = np.random.default_rng(seed)
    depth = depth.copy()
    if noise:
        h, w = depth.shape
        u, v = np.meshgrid(np.arange(w), np.arange(h))
        ray_len = np.sqrt(1 + ((u - intrinsics.cx) / intrinsics.fx) ** 2
                          + ((v - intrinsics.cy) / intrinsics.fy) ** 2)
        # a range error delta along the ray moves the depth (z) by delta / ray_len
        depth = depth + rng.normal(size=depth.shape) * kinect_sigma(depth) / ray_len
    if dropout > 0:
        depth[rng.random(depth.shape) < dropout] = np.nan
    return depth


@dataclass
class Scene:
    """Meshes in the world frame: a list of (vertices (V, 3), faces (F, 3))."""

    meshes: list = field(default_factory=list)

    def add(self, vertices, faces, *, T=None) -> "Scene":
        v = np.asarray(vertices, dtype=float)
        if T is not None:
            v = v @ T[:3, :3].T + T[:3, 3]
        self.meshes.append((v, np.asarray(faces, dtype=np.int64)))
        return self

    @classmethod
    def table(cls, size=(1.0, 0.8), thickness=0.03) -> "Scene":
        v, f = box((size[0], size[1], thickness))
        return cls().add(v - [0, 0, thickness], f)

    def render(self, T_world_camera: np.ndarray, intrinsics: Intrinsics = KINECT_V1, *,
               noise: bool = True, dropout: float = 0.01, seed=0) -> np.ndarray:
        """Depth image (H, W) in metres, NaN = no reading (nothing hit, or dropped)."""
        from .._common import o3d

        rc = o3d.t.geometry.RaycastingScene()
        for v, f in self.meshes:
            rc.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
        rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
            o3d.core.Tensor(intrinsics.matrix), o3d.core.Tensor(np.linalg.inv(T_world_camera)),
            intrinsics.width, intrinsics.height)
        depth = rc.cast_rays(rays)["t_hit"].numpy().astype(np.float64)  # ray direction has z = 1
        depth[~np.isfinite(depth)] = np.nan
        return degrade_depth(depth, intrinsics, noise=noise, dropout=dropout, seed=seed)


def tabletop_scene(objects, *, seed=0, spacing=0.15):
    """A table with the given meshes standing on it, each turned by a random yaw and placed in a
    row along x with ``spacing`` m between centres (the first at the origin... centred)."""
    rng = np.random.default_rng(seed)
    scene = Scene.table()
    n = len(objects)
    placed = []
    for k, (v, f) in enumerate(objects):
        yaw = rng.uniform(0, 2 * np.pi)
        c, s = np.cos(yaw), np.sin(yaw)
        T = np.eye(4)
        T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        T[:3, 3] = [(k - (n - 1) / 2) * spacing, 0.0, 0.0]
        scene.add(v, f, T=T)
        placed.append(T)
    return scene, placed
