"""The hidden side completed by the object's mirror image (perception/completion.py), on synthetic
views whose answer is known."""
import numpy as np
import pytest

from pairgrasp.config import PlanParams
from pairgrasp.method.scene import plan_scene, scene_from_depth
from pairgrasp.perception.camera import KINECT_V1
from pairgrasp.perception.completion import MAX_FREE, MIN_AGREE, mirror_completion, reflect
from pairgrasp.perception.visibility import SeenSpace
from pairgrasp.synthetic.scenes import Scene, camera_on_sphere
from pairgrasp.synthetic.shapes import box, cylinder

R, L = 0.03, 0.12            # a can lying on the table, its axis along y through (0, 0, R)
TABLE = np.array([0.0, 0.0, 1.0, 0.0])


def _lying_can():
    v, f = cylinder(R, L, z0=-L / 2)
    v = v @ np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]).T + [0, 0, R]   # z -> y, lifted
    return v, f


def _view(mesh, azimuth=np.radians(20), elevation=np.radians(40)):
    """The scene points above the table seen by one camera 0.6 m away, its free space and the
    camera's position."""
    scene = Scene.table()
    scene.add(*mesh, T=np.eye(4))
    T = camera_on_sphere([0, 0, R], 0.6, elevation, azimuth)
    sc = scene_from_depth(scene.render(T, seed=3), KINECT_V1, T)
    pts = sc.points[np.isfinite(sc.points).all(axis=1)]
    seen = SeenSpace.of(pts, sc.camera_position, [0, 0, R], 0.2)
    obj = pts[(pts[:, 2] > 0.004) & (np.abs(pts[:, :2]) < 0.1).all(axis=1)]
    return sc, obj, seen


def test_reflect_is_its_own_inverse():
    p = np.random.default_rng(0).normal(size=(20, 3))
    n = np.array([0.6, 0.8, 0.0])
    assert np.allclose(reflect(reflect(p, n, 0.3), n, 0.3), p)
    assert np.allclose(reflect(p, n, 0.3) @ n, 0.6 - p @ n)


def test_a_lying_can_is_completed_on_its_hidden_side():
    sc, obj, seen = _view(_lying_can())
    found = mirror_completion(obj, TABLE, seen, sc.camera_position)
    assert found is not None and found.accepted
    # the plane stands through the can's axis (x = 0): its normal along x, its offset 0 (the
    # point-to-plane fit; the search's grid alone left it 2.1 mm off)
    assert abs(found.normal[0]) > 0.9999 and abs(found.offset) < 0.001
    # what it adds lies on the can's hidden surface (the distance from the axis is R: 0.8 mm off
    # at the median, 1.9 mm at the 90th percentile; 4.0 and 7.3 mm without the fit)
    r = np.hypot(found.added[:, 0], found.added[:, 2] - R)
    assert len(found.added) > 0.1 * len(obj)
    assert np.median(np.abs(r - R)) < 0.0015 and np.quantile(np.abs(r - R), 0.9) < 0.003
    # along the middle of the can (away from the end cap the camera sees whole) the seen points
    # stop short of the far side; with the image they reach it
    mid = lambda p: p[np.abs(p[:, 1]) < 0.04]
    assert mid(obj)[:, 0].min() > -R + 0.008
    both = mid(np.concatenate([obj, found.added]))
    assert abs(both[:, 0].min() + R) < 0.004 and abs(both[:, 0].max() - R) < 0.003


def test_a_step_that_no_mirror_explains_gets_nothing_added():
    low = box((0.04, 0.10, 0.02))
    high = box((0.04, 0.10, 0.06))
    v = np.concatenate([low[0] + [0.02, 0, 0], high[0] + [-0.02, 0, 0]])
    f = np.concatenate([low[1], high[1] + len(low[0])])
    sc, obj, seen = _view((v, f), azimuth=0.0)          # the low step faces the camera
    found = mirror_completion(obj, TABLE, seen, sc.camera_position)
    assert found is not None and not found.accepted and len(found.added) == 0


def _wedge(h_near, h_far, depth=0.08, width=0.10):
    """A prism whose top falls from h_near at x = +depth/2 (the camera's side) to h_far."""
    v = np.array([[x, y, z] for y in (-width / 2, width / 2)
                  for x, z in ((-depth / 2, 0), (depth / 2, 0), (depth / 2, h_near),
                               (-depth / 2, h_far))])
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6], [0, 4, 5], [0, 5, 1], [1, 5, 6],
                  [1, 6, 2], [2, 6, 7], [2, 7, 3], [3, 7, 4], [3, 4, 0]])
    return v, f


def test_a_mirror_image_where_the_camera_saw_free_space_is_refused():
    """A wedge whose top falls away from the camera (40 mm to 30 mm): its best mirror image
    agrees with 44% of the view but would stand where the camera saw the space above the slope
    free (26% of it), so nothing is added."""
    sc, obj, seen = _view(_wedge(0.04, 0.03), azimuth=0.0)
    found = mirror_completion(obj, TABLE, seen, sc.camera_position)
    assert found is not None and not found.accepted and len(found.added) == 0
    assert found.agreement >= MIN_AGREE and found.contradiction > MAX_FREE


def test_nothing_to_search_without_a_plane_or_free_space():
    sc, obj, seen = _view(_lying_can())
    assert mirror_completion(obj, None, seen, sc.camera_position) is None
    assert mirror_completion(obj, TABLE, None, sc.camera_position) is None
    assert mirror_completion(obj[:10], TABLE, seen, sc.camera_position) is None


def test_the_planner_grasps_the_lying_can_from_above_across_its_axis_with_the_mirror():
    """boundary.mirror: the one view alone gives the can's outline a far edge where its seen
    top ends, and its best grasp closes near the top (its pads first touch within a few mm of
    the fingertips: the taper that squeezes a can out); completed, the grasp comes straight
    down across the axis with the pads well onto the can."""
    sc, _, _ = _view(_lying_can())
    plain = plan_scene(sc, PlanParams().replace(boundary={"mirror": False}))
    mirrored = plan_scene(sc, PlanParams())                 # boundary.mirror: on by default
    info = mirrored.objects[0].result.diagnostics["mirror"]
    assert info["accepted"] and info["added"] > 0
    assert "mirror" not in plain.objects[0].result.diagnostics
    g0, g1 = plain.grasps, mirrored.grasps
    T0, T1 = g0.poses[0], g1.poses[0]
    assert T1[2, 2] < -0.995 and abs(T1[0, 0]) > 0.995          # from above, closing across
    assert abs(T1[0, 3]) < 0.005                                 # over the axis
    assert g1.pad_insets[0] >= 0.006 > g0.pad_insets[0]
    assert T1[2, 3] < T0[2, 3] - 0.01


def test_in_a_scene_no_image_point_is_kept_next_to_another_object():
    """planner._mirrored: an image point within NEIGHBOUR_GAP of another object's point is
    dropped (the camera may not see between two objects; there stands the other one)."""
    from pairgrasp.method.planner import NEIGHBOUR_GAP, _mirrored
    from pairgrasp.reach.collision import Obstacles

    sc, obj, seen = _view(_lying_can())
    params = PlanParams().replace(viewpoint=tuple(sc.camera_position))
    alone = Obstacles.of(obj, TABLE, seen=seen)
    full, _ = _mirrored(obj, None, alone, params, {})
    added = full[len(obj):]
    assert len(added) > 0.1 * len(obj)
    # a neighbour standing against the can's hidden side (unseen: behind it)
    g = np.random.default_rng(0)
    wall = np.column_stack([np.full(400, -R - 0.002), g.uniform(-0.05, 0.05, 400),
                            g.uniform(0.0, 0.02, 400)])
    both = Obstacles.of(np.concatenate([obj, wall]), TABLE, seen=seen,
                        owner=np.r_[np.zeros(len(obj)), np.ones(len(wall))]).for_object(0)
    diag = {}
    near, _ = _mirrored(obj, None, both, params, diag)
    kept = near[len(obj):]
    assert 0 < len(kept) < len(added) and diag["mirror"]["added"] == len(kept)
    from scipy.spatial import cKDTree
    other = cKDTree(both.points[~both.exempt])          # the neighbour as the obstacles hold it
    assert other.query(kept)[0].min() > NEIGHBOUR_GAP
    assert (other.query(added)[0] <= NEIGHBOUR_GAP).any()


def test_a_frame_of_several_objects_planned_whole_takes_scene_mirror():
    """boundary.scene_mirror (off by default, as scene_sections) governs each object of a frame
    of several objects (Euclidean clusters) planned whole; boundary.mirror an object seen alone
    (or the parts one object was cut into)."""
    v, f = _lying_can()
    scene = Scene.table()
    scene.add(v, f, T=np.eye(4))
    scene.add(v + [0.0, 0.0, 0.0], f, T=np.array([[1.0, 0, 0, 0.15], [0, 1, 0, 0], [0, 0, 1, 0],
                                                  [0, 0, 0, 1]]))
    T = camera_on_sphere([0.07, 0, R], 0.7, np.radians(45), np.radians(20))
    sc = scene_from_depth(scene.render(T, seed=3), KINECT_V1, T)
    off = plan_scene(sc, PlanParams())
    on = plan_scene(sc, PlanParams().replace(boundary={"scene_mirror": True}))
    assert len(off.objects) == len(on.objects) == 2
    assert not any("mirror" in o.result.diagnostics for o in off.objects)
    assert all(o.result.diagnostics["mirror"]["accepted"] for o in on.objects)


def test_an_object_with_a_known_centroid_is_not_mirrored():
    """planner.plan with Known.centroid (a recognised model: its template is complete) plans the
    points as given; the same points without it are completed."""
    from pairgrasp.method.planner import Known, plan
    from pairgrasp.reach.collision import Obstacles

    sc, obj, seen = _view(_lying_can())
    params = PlanParams().replace(viewpoint=tuple(sc.camera_position))
    obstacles = Obstacles.of(obj, TABLE, seen=seen)
    seen_only = plan(obj, params=params, known=Known(obstacles=obstacles))
    known = plan(obj, params=params, known=Known(obstacles=obstacles, centroid=obj.mean(axis=0)))
    assert seen_only.diagnostics["mirror"]["accepted"] and len(seen_only.cloud) > len(obj)
    assert "mirror" not in known.diagnostics and len(known.cloud) == len(obj)


def test_the_nearest_seen_point_within_a_radius_is_the_k_d_trees():
    """The completion's grid look-up (_Cloud.within) answers what scipy's k-d tree answers with
    distance_upper_bound: the same neighbour and distance for queries near the cloud, on its
    grid's edge and far outside it, for each radius up to the grid's, on a long thin cloud
    (coarser cells) and on one with repeated points."""
    from scipy.spatial import cKDTree

    from pairgrasp.perception.completion import _Cloud

    rng = np.random.default_rng(7)
    clouds = [rng.random((800, 3)) * [0.08, 0.05, 0.04],
              rng.random((800, 3)) * [0.6, 0.02, 0.02],
              np.repeat(rng.random((200, 3)) * 0.05, 3, axis=0)]
    for pts in clouds:
        cloud, tree = _Cloud(pts), cKDTree(pts)
        q = np.concatenate([pts[rng.integers(0, len(pts), 500)] + rng.normal(0, 0.003, (500, 3)),
                            pts.min(axis=0) - rng.random((50, 3)) * 0.01,
                            rng.random((50, 3)) * 2.0 - 1.0])
        for r in (0.002, 0.003, 0.004):
            d, i = cloud.within(q, r)
            d0, i0 = tree.query(q, distance_upper_bound=r)
            hit = np.isfinite(d0)
            assert np.array_equal(np.isfinite(d), hit)
            assert np.allclose(d[hit], d0[hit], rtol=0, atol=1e-15)
            # the same neighbour, or one exactly as near (the repeated points)
            assert np.allclose(np.linalg.norm(pts[i[hit]] - q[hit], axis=1), d0[hit], atol=1e-15)
            assert (i[~hit] == len(pts)).all()
            assert 0.05 < hit.mean() < 0.95          # both kinds of answer are checked
    with pytest.raises(ValueError, match="look-up radius"):
        _Cloud(clouds[0]).within(clouds[0][:3], 0.01)


def test_a_single_camera_low_over_the_table_is_a_warning_of_the_plan():
    """The lying can seen from 25 degrees above the table: the plan warns (naming the angle);
    from 50 degrees, or with a second camera opposite as low, it does not."""
    from pairgrasp.perception.scene_input import fuse_views

    def scene(elevation, azimuth=np.radians(20)):
        s = Scene.table()
        s.add(*_lying_can(), T=np.eye(4))
        T = camera_on_sphere([0, 0, R], 0.6, np.radians(elevation), azimuth)
        return scene_from_depth(s.render(T, seed=3), KINECT_V1, T)

    low = plan_scene(scene(25), PlanParams())
    assert len(low.warnings) == 1 and "from 25 degrees above the table" in low.warnings[0]
    assert plan_scene(scene(50), PlanParams()).warnings == []
    two = fuse_views([scene(25), scene(25, np.radians(200))])
    assert plan_scene(two, PlanParams()).warnings == []
