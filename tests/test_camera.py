"""Depth image -> points, intrinsics and extrinsic files, and their bad inputs."""
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pairgrasp.perception.camera import (KINECT_V1, Intrinsics, check_rigid_transform, depth_to_points,
                              load_depth, load_extrinsic, load_intrinsics, save_depth_png,
                              transform_points)
from pairgrasp.errors import CameraError


def test_back_projection_by_hand():
    intr = Intrinsics(fx=500.0, fy=520.0, cx=3.0, cy=2.0, width=6, height=4, depth_scale=1000)
    depth = np.full((4, 6), np.nan)
    depth[0, 0] = 1.0
    depth[2, 5] = 0.5
    depth[3, 3] = 2.0
    pts = depth_to_points(depth, intr).reshape(4, 6, 3)
    assert np.allclose(pts[0, 0], [(0 - 3) * 1.0 / 500, (0 - 2) * 1.0 / 520, 1.0])
    assert np.allclose(pts[2, 5], [(5 - 3) * 0.5 / 500, (2 - 2) * 0.5 / 520, 0.5])
    assert np.allclose(pts[3, 3], [0.0, (3 - 2) * 2.0 / 520, 2.0])
    assert np.isnan(pts[1, 1]).all()
    from pairgrasp.perception.camera import depth_to_valid_points
    valid = depth_to_valid_points(depth, intr)
    assert np.allclose(valid, pts.reshape(-1, 3)[np.isfinite(pts.reshape(-1, 3)).all(axis=1)])
    # and the point projects back onto its pixel
    x, y, z = pts[2, 5]
    assert intr.fx * x / z + intr.cx == pytest.approx(5) and intr.fy * y / z + intr.cy == pytest.approx(2)


def test_extrinsic_round_trip(tmp_path):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [2.1, -0.3, 0.7]).as_matrix()
    T[:3, 3] = [0.4, -0.2, 0.9]
    (tmp_path / "cam.json").write_text(json.dumps({"T_world_camera": T.tolist(), "fx": 1}))
    np.save(tmp_path / "cam.npy", T)
    for f in ("cam.json", "cam.npy"):
        T2 = load_extrinsic(tmp_path / f)
        assert np.allclose(T2, T)
    p = np.random.default_rng(0).random((50, 3))
    back = transform_points(np.linalg.inv(T), transform_points(T, p))
    assert np.allclose(back, p)


@pytest.mark.parametrize("bad,msg", [
    (np.eye(3), "4x4"),
    (np.diag([2.0, 1, 1, 1]), "not a rigid transform"),
    (np.diag([-1.0, 1, 1, 1]), "det"),
    (np.vstack([np.eye(4)[:3], [0, 0, 1, 1]]), "last row"),
    (np.full((4, 4), np.nan), "NaN"),
])
def test_malformed_extrinsic(bad, msg):
    with pytest.raises(CameraError, match=msg):
        check_rigid_transform(bad)


def test_png_round_trip_and_size_check(tmp_path):
    depth = np.full((480, 640), np.nan)
    depth[100:200, 300:400] = 0.734
    save_depth_png(tmp_path / "d.png", depth, KINECT_V1)
    back = load_depth(tmp_path / "d.png", KINECT_V1)
    assert np.allclose(back[150, 350], 0.734) and np.isnan(back[0, 0])
    small = Intrinsics(525.0, 525.0, 159.5, 119.5, 320, 240, 1000.0)
    with pytest.raises(CameraError, match="640x480 pixels but the intrinsics say 320x240"):
        load_depth(tmp_path / "d.png", small)


def test_all_zero_depth(tmp_path):
    np.save(tmp_path / "z.npy", np.zeros((480, 640), dtype=np.uint16))
    with pytest.raises(CameraError, match="no valid depth"):
        load_depth(tmp_path / "z.npy", KINECT_V1)


def test_intrinsics_file(tmp_path):
    f = tmp_path / "i.json"
    f.write_text(json.dumps({**KINECT_V1.to_dict(), "model": "kinect"}))
    assert load_intrinsics(f) == KINECT_V1
    f.write_text(json.dumps({"fx": 525}))
    with pytest.raises(CameraError, match="lacks fy"):
        load_intrinsics(f)
    f.write_text("{not json")
    with pytest.raises(CameraError, match="not readable JSON"):
        load_intrinsics(f)


def test_a_truncated_depth_png_is_refused(tmp_path):
    import numpy as np
    import pytest

    from pairgrasp.errors import CloudFileError
    from pairgrasp.perception.camera import KINECT_V1, load_depth, save_depth_png

    depth = np.full((480, 640), 0.8) + np.random.default_rng(0).normal(0, 0.002, (480, 640))
    whole = tmp_path / "d.png"
    save_depth_png(whole, depth, KINECT_V1)
    assert np.isfinite(load_depth(whole, KINECT_V1)).all()
    cut = tmp_path / "cut.png"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    with pytest.raises(CloudFileError, match="truncated"):
        load_depth(cut, KINECT_V1)
