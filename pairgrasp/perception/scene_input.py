"""Scene input: what a depth camera gives (a depth image with its intrinsics, or a scene cloud),
placed in the scene frame with where the camera is.

Frames: the *scene frame* is ``world`` when the camera extrinsic T_world_camera is given, else the
camera's own frame (``camera``) for a depth image or the file's frame (``cloud``) for a cloud.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .._common import finite_rows
from ..errors import InvalidParameter
from .camera import (Intrinsics, check_depth, depth_to_valid_points, depth_to_world_points,
                     load_depth, load_intrinsics, read_extrinsic, transform_points)
from .cloud_io import MAX_POINTS, as_points, check_extent, load_cloud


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
    camera : what the camera files were (``intrinsics_format``, ``depth_scale`` units per metre,
        ``extrinsic_format``), as load_scene read them; None otherwise.
    intrinsics, T_camera : a depth image's camera (its Intrinsics, and the (4, 4) pose of the
        camera in the scene frame); None for a cloud. depth : the depth image itself (H, W)
        metres, NaN = no reading; None for a cloud.
    views : several cameras' depth images fused (``fuse_views``): each camera's own scene, the
        first's first (whose camera the fields above describe); () for one view.
    """

    points: np.ndarray
    frame: str
    camera_position: np.ndarray
    camera_axis: np.ndarray
    is_depth_image: bool = False
    n_input: int | None = None
    single_view: bool = False
    camera: dict | None = None
    intrinsics: object = None
    T_camera: np.ndarray | None = None
    depth: np.ndarray | None = None
    views: tuple = ()


def scene_from_depth(depth: np.ndarray, intrinsics: Intrinsics,
                     T_world_camera: np.ndarray | None = None) -> SceneInput:
    """Back-project a depth image (H, W, metres, NaN = no reading) into the scene frame."""
    check_depth(depth, intrinsics)
    if T_world_camera is None:          # the points stay in the camera frame
        scene = _placed(depth_to_valid_points(depth, intrinsics), None, "camera",
                        is_depth_image=True, n_input=depth.size)
        T = np.eye(4)
    else:
        T = np.asarray(T_world_camera, dtype=float)
        scene = _placed(depth_to_world_points(depth, intrinsics, T), T, "camera",
                        is_depth_image=True, n_input=depth.size)
    return replace(scene, intrinsics=intrinsics, T_camera=T.copy(), depth=depth)


def fuse_views(scenes) -> SceneInput:
    """One scene from the depth images of several calibrated cameras taken at the same time
    (each ``scene_from_depth`` with its T_world_camera, all in one world frame): their points
    together, the first camera as the scene's camera, and every view kept (``views``) so that
    what each camera saw free is known (visibility.SeenViews)."""
    scenes = tuple(scenes)
    if not scenes:
        raise InvalidParameter("no views to fuse")
    for k, sc in enumerate(scenes):
        if sc.depth is None or sc.frame != "world":
            raise InvalidParameter(f"view {k + 1} is not a depth image placed in the world frame: "
                                   "each view needs its intrinsics and T_world_camera")
    if len(scenes) == 1:
        return scenes[0]
    first = scenes[0]
    camera = None if first.camera is None else {**first.camera, "views": len(scenes)}
    return replace(first, points=np.concatenate([sc.points for sc in scenes]),
                   n_input=sum(sc.n_input for sc in scenes), single_view=False, views=scenes,
                   camera=camera)


VIEW_TILT_LIMIT = math.radians(5.0)   # two cameras' tables further apart than this, or
VIEW_OFFSET_LIMIT = 0.01              # than this (m), warn that an extrinsic may be wrong
VIEW_FREE_LIMIT = 0.2                 # or when more of a camera's points above the table lie
                                      # where the first camera saw free space
VIEW_CHECK_POINTS = 20000             # points per view the check looks at


def view_warnings(scene: SceneInput, *, distance: float, iterations: int, seed: int) -> list:
    """Whether the cameras of a fused scene agree on the scene, (k, warning) for each camera k
    (2, 3, ...) that does not (its extrinsic is then likely wrong, or in another world frame):

    - its own dominant plane (segmentation.fit_plane, as the support plane is fitted) is more
      than VIEW_TILT_LIMIT off the first camera's in direction, or lies more than
      VIEW_OFFSET_LIMIT from it where that camera sees it;
    - more than VIEW_FREE_LIMIT of its points above the first camera's table (more than twice
      ``distance``) lie where the first camera's rays passed through free space (objects put
      where the first camera saw nothing).

    [] for one view."""
    from .segmentation import fit_plane
    from .visibility import SeenSpace

    if len(scene.views) < 2:
        return []
    # every view's points thinned evenly to at most VIEW_CHECK_POINTS: plenty for a share
    points = [finite_rows(v.points[::max(1, len(v.points) // VIEW_CHECK_POINTS)]) for v in scene.views]
    fits = [fit_plane(p, v.camera_position, distance=distance, iterations=iterations, seed=seed)
            if len(p) >= 3 else (None, None) for p, v in zip(points, scene.views)]
    first = fits[0][0]
    first_view = scene.views[0]
    seen = SeenSpace.of_depth(first_view.depth, first_view.intrinsics, first_view.T_camera)
    if first is None or seen is None:
        return []
    out = []
    for k, (pts, (plane, h)) in enumerate(zip(points[1:], fits[1:]), start=2):
        why = []
        inliers = None if plane is None else np.abs(h) <= distance
        if plane is not None and inliers.any():
            tilt = math.acos(min(1.0, abs(float(plane[:3] @ first[:3]))))
            offset = float(np.median(np.abs(pts[inliers] @ first[:3] + first[3])))
            if tilt > VIEW_TILT_LIMIT or offset > VIEW_OFFSET_LIMIT:
                why.append(f"its table is {math.degrees(tilt):.0f} degrees and {1000 * offset:.0f} "
                           "mm off the first camera's")
        above = pts[pts @ first[:3] + first[3] > 2.0 * distance]
        if len(above) >= 30:
            free = float(seen.seen_free(above).mean())
            if free > VIEW_FREE_LIMIT:
                why.append(f"{100 * free:.0f}% of what it sees above the table lies where the "
                           "first camera saw free space")
        if why:
            out.append((k, f"camera {k}: {'; '.join(why)}: its extrinsic may be wrong (every "
                           "camera's T_world_camera must be in the same world frame)"))
    return out


def agreeing_views(scene: SceneInput, *, distance: float, iterations: int,
                   seed: int) -> tuple[SceneInput, list[str]]:
    """A fused scene without the cameras that disagree with the first (view_warnings), and a
    warning for each left out: a wrong extrinsic would put its table and objects where there are
    none, and the plan would be made on them."""
    wrong = view_warnings(scene, distance=distance, iterations=iterations, seed=seed)
    if not wrong:
        return scene, []
    left_out = {k for k, _ in wrong}
    kept = [v for k, v in enumerate(scene.views, start=1) if k not in left_out]
    return fuse_views(kept), [f"{why}; planned without it" for _, why in wrong]


def scene_from_cloud(points, *, T_world_camera: np.ndarray | None = None,
                     viewpoint=None) -> SceneInput:
    """A scene cloud file's points: in the camera frame when T_world_camera is given (then moved
    to world), else in its own frame with the sensor at ``viewpoint`` (default the origin)."""
    pts = as_points(points)
    check_extent(finite_rows(pts), what="the scene cloud")
    if T_world_camera is not None:
        T = np.asarray(T_world_camera, dtype=float)
        return _placed(transform_points(T, pts), T, "camera")
    vp = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, dtype=float)
    return SceneInput(points=pts, frame="cloud", camera_position=vp,
                      camera_axis=np.array([0.0, 0.0, 1.0]))


def _placed(pts, T, own_frame, is_depth_image=False, n_input=None) -> SceneInput:
    """The scene of ``pts``: in ``own_frame`` when T is None, else already placed in the world
    by T (T_world_camera), which gives the camera's pose."""
    if T is None:
        return SceneInput(pts, own_frame, np.zeros(3), np.array([0.0, 0.0, 1.0]), is_depth_image,
                          n_input, single_view=is_depth_image)
    moved = as_points(pts, what="the points placed by T_world_camera")
    return SceneInput(points=moved, frame="world", camera_position=T[:3, 3].copy(),
                      camera_axis=T[:3, 2].copy(), is_depth_image=is_depth_image, n_input=n_input,
                      single_view=True)


def is_depth_image(path: str | Path) -> tuple[bool, str]:
    """Whether a file is a depth image (a .png, or a 2-D .npy that is not (N, 3)), and how it
    reads, for messages."""
    path = Path(path)
    if path.suffix.lower() == ".png":
        return True, "a depth image: it"
    if path.suffix.lower() == ".npy" and path.is_file() and path.stat().st_size > 0:
        try:
            shape = np.load(path, mmap_mode="r", allow_pickle=False).shape
        except Exception:
            return False, ""   # load_cloud reports the unreadable file
        if len(shape) == 2 and shape[1] != 3:
            return True, (f"a {tuple(shape)} array: a cloud must have shape (N, 3); read as a depth "
                          "image (H, W), it")
    return False, ""


def load_scene(path: str | Path, *, intrinsics: str | Path | None = None,
               extrinsic: str | Path | None = None, viewpoint=None,
               max_points: int = MAX_POINTS, depth_unit: float | None = None,
               depth_scale: float | None = None) -> SceneInput:
    """The scene in a file: a depth image (16-bit .png, or a 2-D .npy) with the ``intrinsics``
    file (its depth unit: ``depth_unit`` metres per unit or ``depth_scale`` units per metre
    when given, else the file's), or a cloud (.ply .pcd .xyz .npy), with the camera pose from
    the ``extrinsic`` file (T_world_camera) or, for a cloud without one, the sensor at
    ``viewpoint`` (3,) metres."""
    path = Path(path)
    T, ext_format = read_extrinsic(extrinsic) if extrinsic else (None, None)
    depth, what = is_depth_image(path)
    if depth:
        if not intrinsics:
            raise InvalidParameter(f"{path} is {what} needs --intrinsics FILE "
                                   "(fx, fy, cx, cy, width, height, depth_scale)")
        if viewpoint is not None:
            raise InvalidParameter("--viewpoint is for cloud files; a depth image's viewpoint is the camera")
        intr = load_intrinsics(intrinsics, depth_unit=depth_unit, depth_scale=depth_scale)
        scene = scene_from_depth(load_depth(path, intr), intr, T)
        return replace(scene, camera={"intrinsics_format": intr.format,
                                      "depth_scale": intr.depth_scale,
                                      "extrinsic_format": ext_format})
    if T is not None and viewpoint is not None:
        raise InvalidParameter("give either --extrinsic (the camera is the viewpoint) or --viewpoint, not both")
    scene = scene_from_cloud(load_cloud(path, max_points=max_points), T_world_camera=T,
                             viewpoint=viewpoint)
    return replace(scene, camera={"extrinsic_format": ext_format}) if ext_format else scene
