"""What a single view shows to be free space, and the pads' landing zones (visibility.py)."""
import numpy as np
import pytest

from pairgrasp.perception.camera import KINECT_V1
from pairgrasp._common import frame_from_axes
from pairgrasp.config import GripperParams, PlanParams
from pairgrasp.method.scene import plan_scene, scene_from_depth
from pairgrasp.synthetic.shapes import cylinder
from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene
from pairgrasp.perception.visibility import SeenSpace

R, H = 0.025, 0.08          # an upright cylinder at the origin, seen from +x at 45 degrees


def _view():
    scene, _ = tabletop_scene([cylinder(R, H)], seed=0)
    T = camera_on_sphere([0, 0, H / 2], 0.6, np.radians(45), 0.0)
    sc = scene_from_depth(scene.render(T, seed=1), KINECT_V1, T)
    pts = sc.points[np.isfinite(sc.points).all(axis=1)]
    return sc, SeenSpace.of(pts, sc.camera_position, [0, 0, H / 2], 0.15)


def test_seen_free_in_front_of_the_surface_and_unknown_behind_it():
    _, seen = _view()
    near = np.array([[R + 0.01, 0, H / 2], [R + 0.05, 0, 0.01]])   # camera side, in the open
    behind = np.array([[-R - 0.005, 0, H / 2], [-R - 0.005, 0, 0.01], [0, 0, H / 2]])  # far side, inside
    assert seen.seen_free(near).all()
    assert not seen.seen_free(behind).any()
    assert 0.001 < seen.angle < 0.01          # about two pixels of a 525 px focal length


def test_landing_zone_of_the_far_pad_is_unseen_and_of_side_pads_seen():
    _, seen = _view()
    g = GripperParams()
    down = np.array([0.0, 0.0, -1.0])
    c = np.array([0.0, 0.0, H / 2])
    # closing along the view (x): one pad on the camera side, one behind the cylinder
    along = frame_from_axes(c, np.array([1.0, 0, 0]), down)[0]
    contacts = np.array([[-R, 0, H / 2], [R, 0, H / 2]])
    assert seen.landing_unseen(along, contacts, g) > 0.5
    # closing across the view (y): both pads beside the cylinder, where the camera looks past it
    across = frame_from_axes(c, np.array([0, 1.0, 0]), down)[0]
    contacts = np.array([[0, -R, H / 2], [0, R, H / 2]])
    assert seen.landing_unseen(across, contacts, g) <= 0.5


def test_planner_ranks_grasps_landing_on_unseen_ground_last():
    sc, seen = _view()
    on = plan_scene(sc, PlanParams().replace(collision={"unseen_landing": 0.5})).result
    off = plan_scene(sc, PlanParams().replace(collision={"landing_room": 0.0})).result  # no tier
    assert "n_unseen_landing" not in off.diagnostics
    assert on.diagnostics["n_unseen_landing"] >= 1      # some of the best pairs land unseen...
    assert set(off.grasps.scores[:3]) - set(on.grasps.scores)   # ...and made way for others
    g = on.grasps
    unseen = [on.obstacles.seen.landing_unseen(g.poses[k], g.contacts[k], on.params.gripper)
              for k in range(len(g))]
    assert unseen[0] <= 0.5                      # the best grasp lands on seen ground
    # seen-landing grasps first, each group in score order
    flags = [u > 0.5 for u in unseen]
    assert flags == sorted(flags)
    assert on.obstacles.seen is not None and off.obstacles.seen is not None
    assert np.isfinite(off.grasps.landing_unseen).all()     # measured and reported all the same


def test_a_blind_landing_close_to_the_open_finger_ranks_last():
    """A cylinder 74 mm across seen from +x at 45 degrees, the preset opening 85 mm: a grasp
    closing along the view puts its far pad on ground the camera did not see, 5.5 mm from the
    open finger (landing_room 8 mm: the landing tier); closing across the view, both pads land
    beside the silhouette, where the camera looks past it, and those grasps come first. With
    landing_room 0 the same view's best grasp closes along the view."""
    wide = 0.037
    scene, _ = tabletop_scene([cylinder(wide, H)], seed=0)
    T = camera_on_sphere([0, 0, H / 2], 0.6, np.radians(45), 0.0)
    sc = scene_from_depth(scene.render(T, seed=1), KINECT_V1, T)
    view = np.array([1.0, 0.0])                  # the camera's side, horizontally
    plans = {room: plan_scene(sc, PlanParams().replace(collision={"landing_room": room})).result
             for room in (0.0, 0.008)}
    along = {room: abs(p.grasps.poses[0][:2, 0] @ view) for room, p in plans.items()}
    on = plans[0.008]
    assert on.diagnostics["n_unseen_landing"] >= 1
    assert along[0.0] > 0.7 and plans[0.0].grasps.landing_unseen[0] > 0.5   # off: blind, along
    assert along[0.008] < 0.5 and on.grasps.landing_unseen[0] <= 0.5    # on: seen, across
    # what demoted the off plan's best grasp: its room beside the open finger
    off = plans[0.0]
    assert (off.params.gripper.max_opening - off.grasps.widths[0]) / 2 < 0.008


def test_a_landing_zone_behind_another_object_is_hidden():
    """The cylinder seen from +x hides the space behind it: for a grasp of an object standing
    there, the cylinder is another object and its pad's landing zone counts as hidden; with no
    other object given, the same zone is only unseen."""
    from pairgrasp.reach.collision import Obstacles

    def others(pts):            # the points of object 1, seen from the planning of object 0
        return Obstacles.of(pts, owner=np.ones(len(pts), dtype=int)).for_object(0).others_within

    sc, seen = _view()
    g = GripperParams()
    c = np.array([-R - 0.03, 0.0, 0.03])                  # behind the cylinder, from the camera
    T = frame_from_axes(c, np.array([1.0, 0, 0]), np.array([0.0, 0, -1.0]))[0]
    contacts = np.array([c - [0.015, 0, 0], c + [0.015, 0, 0]])
    pts = sc.points[np.isfinite(sc.points).all(axis=1)]
    cylinder_pts = pts[(np.hypot(pts[:, 0], pts[:, 1]) < R + 0.004) & (pts[:, 2] > 0.005)]
    hidden, unseen = seen.landing(T, contacts, g, others(cylinder_pts))
    assert hidden and unseen > 0.5
    assert seen.landing(T, contacts, g) == (False, unseen)
    far = np.array([0.5, 0.5, 0.5]) + cylinder_pts           # "other objects" elsewhere
    assert not seen.landing(T, contacts, g, others(far))[0]


def test_a_depth_images_pixel_rays_tell_the_same_as_the_ray_tree():
    """SeenSpace.of_depth (the image's own pixels, no k-d tree) against SeenSpace.of (a tree of
    the observed points' rays), on points all over the scene and on landing zones."""
    sc, tree = _view()
    grid = SeenSpace.of_depth(sc.depth, sc.intrinsics, sc.T_camera)
    assert grid.tree is None and np.allclose(grid.camera, tree.camera)
    rng = np.random.default_rng(4)
    pts = rng.uniform([-0.08, -0.08, 0.0], [0.08, 0.08, 0.12], size=(4000, 3))
    a, b = tree.seen_free(pts), grid.seen_free(pts)
    assert 0.2 < a.mean() < 0.9                              # a mix of seen and unseen
    assert np.mean(a == b) > 0.99
    r, _, idx = grid._rays(pts)
    hit = grid._hits(idx)                                    # where each pixel's ray stopped
    assert np.allclose(np.linalg.norm(hit - grid.camera, axis=1), grid.ranges[idx], atol=1e-9)
    g = GripperParams()
    c = np.array([0.0, 0.0, H / 2])

    def blocked(points, radius):       # "another object stopped the ray" for every blocked ray
        return len(points) > 0

    hidden = []
    for closing in ([1.0, 0, 0], [0, 1.0, 0]):
        T = frame_from_axes(c, np.array(closing), np.array([0.0, 0.0, -1.0]))[0]
        contacts = np.array([c - R * np.array(closing), c + R * np.array(closing)])
        assert tree.landing(T, contacts, g) == grid.landing(T, contacts, g)
        assert tree.landing(T, contacts, g, blocked) == grid.landing(T, contacts, g, blocked)
        hidden.append(grid.landing(T, contacts, g, blocked)[0])
    assert hidden[0]            # the far pad's zone lies behind the cylinder: its rays stop short


def _rays_numpy(seen, points):
    """The depth grid's ray look-up in plain numpy (what visibility._grid_rays compiles)."""
    from pairgrasp.perception.visibility import _NEAR_PIXELS

    intr, T, _ = seen.grid
    d = points - seen.camera
    cam = d @ T[:3, :3]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intr.fx * cam[:, 0] / cam[:, 2] + intr.cx
        v = intr.fy * cam[:, 1] / cam[:, 2] + intr.cy
    front = cam[:, 2] > 1e-12
    x = np.round(np.where(front, u, -1e6))[:, None] + _NEAR_PIXELS[:, 0]
    y = np.round(np.where(front, v, -1e6))[:, None] + _NEAR_PIXELS[:, 1]
    inside = (x >= 0) & (x < intr.width) & (y >= 0) & (y < intr.height)
    flat = np.where(inside, y * intr.width + x, 0).astype(np.int64)
    hit = inside & np.isfinite(seen.ranges[flat])
    first = np.argmax(hit, axis=1)
    found = hit[np.arange(len(d)), first]
    return (np.linalg.norm(d, axis=1), np.where(found, 0.0, np.inf),
            np.where(found, flat[np.arange(len(d)), first], 0))


def test_the_compiled_ray_look_up_is_the_numpy_one():
    """The depth grid's rays, compiled, against the same look-up in numpy: points over the scene,
    behind the camera, beyond the image's edges, and ones that project half-way between two
    pixels. There the last bit of the projection decides (numpy's product and the kernel's sum
    may round differently) and the two may take the neighbouring pixel; everywhere else they
    agree exactly."""
    sc, _ = _view()
    grid = SeenSpace.of_depth(sc.depth, sc.intrinsics, sc.T_camera)
    intr, T, _ = grid.grid
    rng = np.random.default_rng(8)
    pts = [rng.uniform([-0.3, -0.3, -0.1], [0.3, 0.3, 0.3], size=(3000, 3)),
           grid.camera + rng.normal(0.0, 0.5, size=(300, 3)),           # some behind it
           grid.camera + (T[:3, :3] @ np.array([0.0, 0.0, -1.0])) * 0.2]  # right behind it
    # pixel centres and half-pixels back-projected at 0.6 m
    uv = np.array([[u + du, v + dv] for u in (0, 10, 320, 639) for v in (0, 240, 479)
                   for du in (-0.5, 0.0, 0.5) for dv in (-0.5, 0.0, 0.5)])
    z = 0.6
    cam = np.column_stack([(uv[:, 0] - intr.cx) / intr.fx * z, (uv[:, 1] - intr.cy) / intr.fy * z,
                           np.full(len(uv), z)])
    pts.append(cam @ T[:3, :3].T + T[:3, 3])
    pts = np.vstack(pts)
    r, gap, idx = grid._rays(pts)
    r0, gap0, idx0 = _rays_numpy(grid, pts)
    assert np.allclose(r, r0, rtol=0, atol=1e-12)
    cam = (pts - grid.camera) @ T[:3, :3]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intr.fx * cam[:, 0] / cam[:, 2] + intr.cx
        v = intr.fy * cam[:, 1] / cam[:, 2] + intr.cy
    tie = (np.abs(u - np.floor(u) - 0.5) < 1e-9) | (np.abs(v - np.floor(v) - 0.5) < 1e-9)
    assert 0 < tie.sum() < len(pts) // 10
    assert np.array_equal(gap[~tie], gap0[~tie]) and np.array_equal(idx[~tie], idx0[~tie])
    both = tie & np.isfinite(gap) & np.isfinite(gap0)
    assert (np.abs(idx[both] % intr.width - idx0[both] % intr.width) <= 1).all()
    assert (np.abs(idx[both] // intr.width - idx0[both] // intr.width) <= 1).all()
    assert 0.1 < np.isfinite(gap).mean() < 0.95          # found and not found both tested


def test_a_depth_images_ranges_are_numpys():
    """The depth image's ranges in one compiled pass (visibility._pixel_ranges) against numpy's
    select and product: no reading (NaN, inf, 0, negative) is NaN in both, and the rest the
    same numbers; fewer than 50 readings is no seen space."""
    from pairgrasp.perception.visibility import _pixel_ranges, _ray_lengths

    rng = np.random.default_rng(3)
    depth = rng.uniform(0.3, 2.0, size=(48, 64))
    for bad in (np.nan, np.inf, 0.0, -0.5):
        depth[rng.random(depth.shape) < 0.05] = bad
    lengths = _ray_lengths(depth.shape, 50.0, 50.0, 31.5, 23.5)
    z, ranges, n = _pixel_ranges(depth, lengths)
    want = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan)
    assert np.array_equal(z, want.ravel(), equal_nan=True)
    assert np.array_equal(ranges, (want * lengths).ravel(), equal_nan=True)
    assert n == np.count_nonzero(np.isfinite(want)) and 0 < n < depth.size
    sc, _ = _view()
    few = np.zeros(sc.depth.shape)
    few.flat[:49] = 0.5
    assert SeenSpace.of_depth(few, sc.intrinsics, sc.T_camera) is None
    few.flat[49] = 0.5
    assert SeenSpace.of_depth(few, sc.intrinsics, sc.T_camera) is not None


def _views():
    """The cylinder seen from +x (as _view) and from -x, each as its depth image."""
    scene, _ = tabletop_scene([cylinder(R, H)], seed=0)
    out = []
    for k, azimuth in enumerate((0.0, np.pi)):
        T = camera_on_sphere([0, 0, H / 2], 0.6, np.radians(45), azimuth)
        out.append(scene_from_depth(scene.render(T, seed=1 + k), KINECT_V1, T))
    return out


def test_several_views_see_free_what_any_of_them_saw_free():
    """SeenViews: the space behind the cylinder from the first camera, which the second camera
    faces, is seen free; inside the cylinder nothing is; the far pad's landing zone that one
    view cannot see is seen by the two; one view alone answers as its SeenSpace."""
    from pairgrasp.perception.visibility import SeenViews

    a, b = (SeenSpace.of_depth(s.depth, s.intrinsics, s.T_camera) for s in _views())
    two = SeenViews((a, b))
    behind = np.array([[-R - 0.01, 0, H / 2], [-R - 0.005, 0.01, 0.02]])   # -x side, outside
    inside = np.array([[0, 0, H / 2], [0.01, 0, 0.03]])
    assert not a.seen_free(behind).any() and b.seen_free(behind).all()
    assert two.seen_free(behind).all() and not two.seen_free(inside).any()
    g = GripperParams()
    c = np.array([0.0, 0.0, H / 2])
    along = frame_from_axes(c, np.array([1.0, 0, 0]), np.array([0.0, 0.0, -1.0]))[0]
    contacts = np.array([[-R, 0, H / 2], [R, 0, H / 2]])
    assert a.landing_unseen(along, contacts, g) > 0.5
    assert two.landing_unseen(along, contacts, g) < 0.2

    asked = []

    def blocked(points, radius):       # "another object stopped the ray" for every blocked ray
        asked.append(len(points))
        return len(points) > 0

    assert a.landing(along, contacts, g, blocked)[0]
    # the zone points whose rays stopped short: only those no camera saw free are asked about
    assert two.landing(along, contacts, g, blocked)[1] == two.landing_unseen(along, contacts, g)
    assert 0 < asked[1] < asked[0] / 4
    for T in (along, frame_from_axes(c, np.array([0, 1.0, 0]), np.array([0.0, 0.0, -1.0]))[0]):
        assert SeenViews((a,)).landing(T, contacts, g, blocked) == a.landing(T, contacts, g, blocked)


def test_fused_views_keep_each_camera_and_plan_with_their_seen_space():
    """fuse_views: the points of both images, the first camera as the scene's, both views kept;
    the planner's landing test then uses both cameras' rays."""
    from pairgrasp.perception.scene_input import fuse_views, scene_from_cloud
    from pairgrasp.perception.visibility import SeenViews

    first, second = _views()
    fused = fuse_views([first, second])
    assert len(fused.points) == len(first.points) + len(second.points)
    assert np.allclose(fused.camera_position, first.camera_position) and not fused.single_view
    assert fused.views == (first, second) and fuse_views([first]) is first
    plan = plan_scene(fused, PlanParams()).result
    assert isinstance(plan.obstacles.seen, SeenViews) and len(plan.obstacles.seen.views) == 2
    g = plan.grasps
    assert plan.obstacles.seen.landing_unseen(g.poses[0], g.contacts[0], plan.params.gripper) <= 0.5
    with pytest.raises(Exception, match="view 2 is not a depth image"):
        fuse_views([first, scene_from_cloud(second.points)])


def test_the_unseen_space_under_a_seen_top_is_filled_down_to_the_table():
    """fill_below on a box's seen top face (4 cm above the table): columns of points under it,
    strictly below the face and above the table, none where a camera saw the space free."""
    from pairgrasp.perception.visibility import FILL_STEP, fill_below

    x, y = np.meshgrid(np.arange(-0.02, 0.02, 0.002), np.arange(-0.01, 0.01, 0.002))
    top = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.04)])
    plane = np.array([0.0, 0.0, 1.0, 0.0])
    fill, idx = fill_below(top, plane)
    assert len(fill) > 0 and np.all(idx >= 0) and np.all(idx < len(top))
    assert fill[:, 2].max() <= 0.04 - FILL_STEP + 1e-9 and fill[:, 2].min() > 0.0
    # straight down: every fill point under the face's footprint
    assert np.all(np.abs(fill[:, 0]) <= 0.02) and np.all(np.abs(fill[:, 1]) <= 0.01)
    # each column reaches within a step of the table
    assert fill[:, 2].min() <= FILL_STEP

    class SawLeftHalfFree:
        def seen_free(self, pts):
            return pts[:, 0] < 0.0

    kept, _ = fill_below(top, plane, SawLeftHalfFree())
    assert len(kept) and np.all(kept[:, 0] >= 0.0) and len(kept) < len(fill)
    assert len(fill_below(np.empty((0, 3)), plane)[0]) == 0
