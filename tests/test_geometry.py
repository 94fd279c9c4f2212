"""PCA frame, outline, normals (eq. 3) and the gripper pose, on hand-built inputs."""
import numpy as np
import pytest

from pairgrasp.method.boundary import extract_outline, min_outline_width
from pairgrasp.errors import InvalidCloud
from pairgrasp.method.frame import principal_frame
from pairgrasp.method.normals import cloud_normals
from pairgrasp.method.pose import approach_direction, grasp_poses


def test_frame_centroid_eq_9_and_axes():
    rng = np.random.default_rng(0)
    pts = rng.random((5000, 3)) * np.array([0.3, 0.1, 0.01]) + np.array([1.0, 2.0, 3.0])
    f = principal_frame(pts)
    assert np.allclose(f.centroid, pts.mean(axis=0))
    assert abs(f.axes[0, 0]) > 0.99 and abs(f.axes[1, 1]) > 0.99 and abs(f.axes[2, 2]) > 0.99
    assert np.allclose(f.axes @ f.axes.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(f.axes) == pytest.approx(1.0)
    assert np.all(np.diff(f.variances) <= 0)


def test_collinear_cloud_is_degenerate():
    t = np.linspace(0, 1, 100)
    with pytest.raises(InvalidCloud, match="degenerate"):
        principal_frame(np.c_[t, 2 * t, -t])


def test_outline_of_a_rectangle_holds_its_corners():
    gx, gy = np.linspace(0, 0.05, 11), np.linspace(0, 0.03, 7)
    xx, yy = np.meshgrid(gx, gy)
    pts = np.c_[xx.ravel(), yy.ravel(), np.zeros(xx.size)]
    f = principal_frame(pts)
    for hull in ("convex", "concave"):
        o = extract_outline(pts, f, hull=hull)
        assert np.allclose(o.points, pts[o.index])          # every vertex is a cloud point
        on_border = (np.isclose(o.points[:, 0], 0) | np.isclose(o.points[:, 0], 0.05)
                     | np.isclose(o.points[:, 1], 0) | np.isclose(o.points[:, 1], 0.03))
        assert on_border.all()
        corners = {(0.0, 0.0), (0.05, 0.0), (0.0, 0.03), (0.05, 0.03)}
        assert corners <= {tuple(np.round(p[:2], 9)) for p in o.points}
    assert min_outline_width(o.plane_coords) == pytest.approx(0.03)


def test_normals_eq_3_on_a_tilted_plane():
    rng = np.random.default_rng(2)
    xy = rng.random((500, 2)) * 0.05
    pts = np.c_[xy, xy[:, 0]]              # plane z = x, normal (1, 0, -1)/sqrt 2
    n = cloud_normals(pts, k=15)
    assert np.allclose(np.abs(n @ np.array([1, 0, -1]) / np.sqrt(2)), 1.0, atol=1e-6)
    # by hand: covariance of the 15 nearest neighbours of point 0 (eq. 3)
    d = np.linalg.norm(pts - pts[0], axis=1)
    nb = pts[np.argsort(d)[:15]]
    c = (nb - nb.mean(0)).T @ (nb - nb.mean(0)) / 15
    w, v = np.linalg.eigh(c)
    assert abs(np.dot(v[:, 0], n[0])) == pytest.approx(1.0, abs=1e-9)


def test_pose_axes_by_hand():
    ci = np.array([[0.0, 0.0, 0.5]])
    cj = np.array([[0.06, 0.0, 0.5]])
    p = grasp_poses(ci, cj, np.array([0.0, 0.0, 1.0]), np.eye(3)[:2])
    T = p["poses"][0]
    assert np.allclose(T[:3, 0], [1, 0, 0]) and np.allclose(T[:3, 2], [0, 0, 1])
    assert np.allclose(T[:3, 1], [0, 1, 0]) and np.allclose(T[:3, 3], [0.03, 0, 0.5])
    assert p["widths"][0] == pytest.approx(0.06)


def test_pose_orthogonalises_a_tilted_approach():
    ci, cj = np.zeros((1, 3)), np.array([[0.05, 0.0, 0.05]])
    p = grasp_poses(ci, cj, np.array([0.0, 0.0, 1.0]), np.eye(3)[:2])
    x, z = p["closing_axes"][0], p["approach_axes"][0]
    assert abs(np.dot(x, z)) < 1e-12 and z[2] > 0
    assert np.allclose(z, np.array([-1.0, 0, 1.0]) / np.sqrt(2))


def test_approach_points_from_the_viewpoint():
    n = np.array([0.0, 0.0, 1.0])
    assert np.allclose(approach_direction(n, np.array([0, 0, 1.0]), np.zeros(3)), [0, 0, 1])
    assert np.allclose(approach_direction(n, np.array([0, 0, 1.0]), np.array([0, 0, 3.0])), [0, 0, -1])


def test_hull_candidates_keep_every_hull_vertex_and_drop_the_inside():
    """The throw-away step before qhull (segmentation's support test, the footprint width): on
    a disc, a thin strip, a ring and a grid with repeated points the same hull, and the inside of
    the disc is gone."""
    from scipy.spatial import ConvexHull

    from pairgrasp._common import hull_candidates

    rng = np.random.default_rng(4)
    a = rng.random(3000) * 2 * np.pi
    clouds = {"disc": np.sqrt(rng.random((3000, 1))) * np.c_[np.cos(a), np.sin(a)],
              "strip": rng.normal(size=(3000, 2)) * [1.0, 1e-3],
              "ring": np.c_[np.cos(a), np.sin(a)] * (1.0 + 1e-4 * rng.random((3000, 1))),
              "grid": np.round(rng.random((3000, 2)) * 4) / 4 + [3.0, -2.0]}
    for name, uv in clouds.items():
        kept = hull_candidates(uv)
        hull = ConvexHull(uv)
        assert {tuple(p) for p in uv[hull.vertices]} <= {tuple(p) for p in kept}, name
        assert ConvexHull(kept).volume == pytest.approx(hull.volume, rel=1e-12), name
    assert len(hull_candidates(clouds["disc"])) < 0.2 * 3000
    line = np.c_[np.linspace(0, 1, 100), np.zeros(100)]
    assert len(hull_candidates(line)) == 100        # no polygon: nothing is thrown away


def test_the_hot_paths_helpers_give_numpys_numbers():
    """_common.median, cross, dot3, norm3 and rows_all (the hot paths' stand-ins for np.median,
    np.cross, np.sum(a * b, axis=-1), np.linalg.norm(v, axis=-1) and mask.all(axis=1)) give
    exactly numpy's numbers: odd and even counts, repeated values, float32; single vectors,
    stacks and a vector against a stack; masks of 1 to 8 columns."""
    from pairgrasp._common import cross, dot3, median, norm3, rows_all

    rng = np.random.default_rng(7)
    for n in [*range(1, 30), 200, 201]:
        for scale in (1e-3, 1.0, 1e3):
            x = rng.normal(size=n) * scale
            for v in (x, np.round(x, 1), x.astype(np.float32)):
                assert median(v) == np.median(v), (n, scale, v.dtype)
    a, b = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    assert np.array_equal(cross(a, b), np.cross(a, b))
    for u, v in zip(a, b):
        assert np.array_equal(cross(u, v), np.cross(u, v))
    assert np.array_equal(cross([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0])
    for scale in (1e-3, 1.0, 1e5):
        u, v = rng.normal(size=(300, 3)) * scale, rng.normal(size=(300, 3))
        for p, q in ((u, v), (u, v[0]), (u[:, None], v[:4])):
            assert np.array_equal(dot3(p, q), np.sum(p * q, axis=-1))
        assert np.array_equal(norm3(u), np.linalg.norm(u, axis=-1))
    for k in range(1, 9):
        mask = rng.random((500, k)) < 0.8
        assert np.array_equal(rows_all(mask), mask.all(axis=1)), k
