"""`pairgrasp serve`: a real server process answering real HTTP requests (httpx), good, bad and
concurrent ones; its answers are the CLI's documents."""
import json
import socket
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")

from pairgrasp.app.cli import main  # noqa: E402
from pairgrasp.config import PlanParams  # noqa: E402
from pairgrasp.perception.camera import KINECT_V1, save_depth_png  # noqa: E402
from pairgrasp.perception.cloud_io import save_cloud  # noqa: E402
from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene  # noqa: E402
from pairgrasp.synthetic.shapes import box, revolving_body, revolving_body_cloud  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("serve")
    scene, _ = tabletop_scene([box((0.04, 0.05, 0.10)), revolving_body(0.55),
                               box((0.03, 0.07, 0.06))], seed=7)
    T = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), -0.3)
    save_depth_png(d / "depth.png", scene.render(T, KINECT_V1, seed=7), KINECT_V1)
    (d / "camera.json").write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": T.tolist()}))
    empty, _ = tabletop_scene([], seed=3)
    save_depth_png(d / "table.png", empty.render(T, KINECT_V1, seed=3), KINECT_V1)
    save_cloud(d / "body.ply", revolving_body_cloud(n=6000, seed=1, noise=0.0002))
    T2 = camera_on_sphere([0.0, 0.0, 0.05], 0.65, np.radians(50.0), -0.3 + np.pi)   # opposite
    save_depth_png(d / "depth_2.png", scene.render(T2, KINECT_V1, seed=8), KINECT_V1)
    (d / "camera_2.json").write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": T2.tolist()}))
    (d / "intrinsics.json").write_text(json.dumps(KINECT_V1.to_dict()))
    return d


@pytest.fixture(scope="module")
def server():
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "pairgrasp", "serve", "--port", str(port),
                             "--max-body-mb", "2", "--workers", "1"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}"
    deadline = time.time() + 120
    while time.time() < deadline:
        try:
            if httpx.get(url + "/health", timeout=1).json()["warm"]:
                break
        except httpx.HTTPError:
            pass
        if proc.poll() is not None:
            pytest.fail("the server exited: " + proc.stdout.read())
        time.sleep(0.3)
    else:
        proc.kill()
        pytest.fail("the server did not come up in 120 s")
    yield url
    proc.terminate()
    proc.wait(timeout=20)


def _plan(url, files, **fields):
    up = {k: (v.name, v.read_bytes()) for k, v in fields.items() if hasattr(v, "read_bytes")}
    data = {k: v for k, v in fields.items() if not hasattr(v, "read_bytes")}
    return httpx.post(url + "/plan", files=up, data=data, timeout=60)


def test_a_served_plan_is_the_clis_document(server, files, tmp_path, capsys):
    r = _plan(server, files, depth=files / "depth.png", camera=files / "camera.json")
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["schema"] == "pairgrasp.plan/1" and doc["frame"] == "world"
    out = tmp_path / "cli.json"
    assert main(["plan", str(files / "depth.png"), "--intrinsics", str(files / "camera.json"),
                 "--extrinsic", str(files / "camera.json"), "--json", str(out), "--quiet"]) == 0
    cli = json.loads(out.read_text())
    assert len(doc["grasps"]) == len(cli["grasps"]) > 0
    for a, b in zip(doc["grasps"], cli["grasps"]):
        assert a["object"] == b["object"]
        assert np.allclose(a["pose"], b["pose"], atol=1e-9)
    assert "served" in doc["timing_ms"]


def test_a_second_camera_is_the_clis_view(server, files, tmp_path):
    """depth_2 with camera_2: the document of plan --view; a second camera without its pose, or
    beside a cloud, is a one-line 400."""
    r = _plan(server, files, depth=files / "depth.png", camera=files / "camera.json",
              depth_2=files / "depth_2.png", camera_2=files / "camera_2.json")
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["scene"]["camera"]["views"] == 2
    out = tmp_path / "cli.json"
    cam, cam2 = str(files / "camera.json"), str(files / "camera_2.json")
    assert main(["plan", str(files / "depth.png"), "--intrinsics", cam, "--extrinsic", cam,
                 "--view", str(files / "depth_2.png"), cam2, cam2, "--json", str(out), "--quiet"]) == 0
    cli = json.loads(out.read_text())
    assert len(doc["grasps"]) == len(cli["grasps"]) > 0
    assert all(np.allclose(a["pose"], b["pose"], atol=1e-9) for a, b in zip(doc["grasps"], cli["grasps"]))
    for fields, needle in [(dict(depth=files / "depth.png", camera=files / "camera.json",
                                 depth_2=files / "depth_2.png", camera_2=files / "intrinsics.json"),
                            "camera 2 needs extrinsic_2"),
                           (dict(cloud=files / "body.ply", depth_2=files / "depth_2.png",
                                 camera_2=files / "camera_2.json"), "go with a depth image"),
                           (dict(depth=files / "depth.png", camera=files / "camera.json",
                                 depth_9=files / "depth_2.png"), "unknown field 'depth_9'")]:
        r = _plan(server, files, **fields)
        assert r.status_code == 400, r.text
        message = r.json()["error"]
        assert needle in message and "\n" not in message and "pairgrasp-serve-" not in message


def test_parameters_and_a_cloud(server, files, tmp_path):
    r = _plan(server, files, cloud=files / "body.ply", segmented="true",
              params=json.dumps({"gripper": {"max_opening": 0.1}, "top_k": 2}))
    assert r.status_code == 200, r.text
    doc = r.json()
    assert len(doc["grasps"]) == 2 and doc["gripper"]["max_opening"] == 0.1
    params = tmp_path / "params.json"                  # the parameters sent as a file
    params.write_text(json.dumps({"top_k": 3}))
    r = _plan(server, files, cloud=files / "body.ply", segmented="true", params=params)
    assert r.status_code == 200 and len(r.json()["grasps"]) == 3


@pytest.mark.parametrize("fields, status, needle", [
    (dict(camera="camera.json"), 400, "a depth image (field depth) or a cloud"),
    (dict(depth="depth.png"), 400, "needs its camera's intrinsics"),
    (dict(depth="depth.png", camera="camera.json", params='{"gripper": {"fingers": 3}}'), 400,
     "unknown parameter 'fingers'"),
    (dict(depth="depth.png", camera="camera.json", params="max_opening=0.1"), 400,
     "params must be JSON"),
    (dict(depth="depth.png", intrinsics='{"fx": -1, "fy": 525, "cx": 319.5, "cy": 239.5, '
                                        '"width": 640, "height": 480, "depth_scale": 1000}'),
     400, "fx"),
    (dict(depth="depth.png", camera="camera.json", colour="red"), 400, "unknown field 'colour'"),
    (dict(depth="table.png", camera="camera.json"), 422, "no objects above the support plane"),
    (dict(depth="depth.png", camera="camera.json",
          params='{"gripper": {"max_opening": 1' + "0" * 400 + '}}'), 400,
     "max_opening must be a finite number, got a 401-digit integer"),
    (dict(depth="depth.png", camera="camera.json", params="[" * 5000 + "]" * 5000), 400,
     "params is nested too deeply"),
    (dict(depth="depth.png", intrinsics='{"fx": 1' + "0" * 400 + ', "fy": 525, "cx": 319.5, '
                                        '"cy": 239.5, "width": 640, "height": 480}'),
     400, "fx must be a finite number"),
])
def test_bad_requests_get_a_one_line_reason_and_the_server_goes_on(server, files, fields, status,
                                                                   needle):
    fields = {k: files / v if v.endswith((".png", ".json")) else v for k, v in fields.items()}
    r = _plan(server, files, **fields)
    assert r.status_code == status, r.text
    message = r.json()["error"]
    assert needle in message and "\n" not in message and "Traceback" not in message
    assert "pairgrasp-serve-" not in message           # names the fields, not temporary files
    ok = _plan(server, files, depth=files / "depth.png", camera=files / "camera.json")
    assert ok.status_code == 200 and ok.json()["grasps"]


def test_wrong_content_type_and_a_too_large_body(server, files):
    r = httpx.post(server + "/plan", json={"depth": "x"}, timeout=30)
    assert r.status_code == 415 and "multipart/form-data" in r.json()["error"]
    big = np.zeros((1200, 1200), dtype=np.float32)            # 5.8 MB: over the 2 MB limit
    r = httpx.post(server + "/plan", files={"depth": ("d.npy", big.tobytes())}, timeout=30)
    assert r.status_code == 413 and "over the limit" in r.json()["error"]
    assert httpx.get(server + "/health", timeout=10).json()["status"] == "ok"


def test_concurrent_requests_all_get_the_same_answer(server, files):
    with ThreadPoolExecutor(4) as pool:
        answers = list(pool.map(lambda _: _plan(server, files, depth=files / "depth.png",
                                                camera=files / "camera.json"), range(4)))
    assert all(a.status_code == 200 for a in answers)
    first = [g["pose"] for g in answers[0].json()["grasps"]]
    assert all([g["pose"] for g in a.json()["grasps"]] == first for a in answers)


def test_health_config_and_openapi(server):
    h = httpx.get(server + "/health", timeout=10).json()
    assert h["status"] == "ok" and h["warm"] and h["served"] >= 0
    assert httpx.get(server + "/config", timeout=10).json() == json.loads(
        json.dumps(PlanParams().to_dict()))
    spec = httpx.get(server + "/openapi.json", timeout=10).json()
    assert "/plan" in spec["paths"] and httpx.get(server + "/docs", timeout=10).status_code == 200


def test_a_request_past_the_time_limit_is_stopped_and_a_full_queue_answers_503(files, tmp_path):
    """A slow request (a million random points: about 12 s of work) with --timeout 4 is answered
    504 and its work stopped (the planning process replaced, /health's abandoned and restarts),
    a request beyond --queue 1 waiting gets 503 at once, and the next ordinary frame is planned
    as before."""
    slow = tmp_path / "slow.npy"
    np.save(slow, np.random.default_rng(0).random((1_000_000, 3)))
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "pairgrasp", "serve", "--port", str(port),
                             "--timeout", "4", "--queue", "1"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}"

    def health(until):
        deadline = time.time() + 120
        while time.time() < deadline:
            try:
                h = httpx.get(url + "/health", timeout=2).json()
                if until(h):
                    return h
            except httpx.HTTPError:
                pass
            assert proc.poll() is None, proc.stdout.read()
            time.sleep(0.3)
        pytest.fail("the server did not come up in 120 s")

    try:
        before = health(lambda h: h["ready"])
        depth = dict(depth=files / "depth.png", camera=files / "camera.json")
        first = _plan(url, files, **depth)
        assert first.status_code == 200
        with ThreadPoolExecutor(3) as pool:
            t0 = time.time()
            a = pool.submit(_plan, url, files, cloud=slow)
            time.sleep(1.5)
            b = pool.submit(_plan, url, files, **depth)        # waits behind the slow one
            time.sleep(0.5)
            c = _plan(url, files, **depth)                      # one more than the queue holds
            assert c.status_code == 503 and "busy" in c.json()["error"]
            ra = a.result()
            assert ra.status_code == 504 and "stopped" in ra.json()["error"]
            assert time.time() - t0 < 8
            rb = b.result()
            assert rb.status_code in (200, 504)
        # on a loaded machine the frame behind the slow one may run out of time in its own
        # planning too (after the restart): then it is stopped and counted like the slow one
        extra = int(rb.status_code == 504 and "was stopped" in rb.json()["error"])
        after = health(lambda h: h["ready"])
        assert after["abandoned"] == 1 + extra and after["restarts"] == 1 + extra
        assert after["planner_pid"] != before["planner_pid"]
        again = _plan(url, files, **depth)
        assert again.status_code == 200
        assert [g["pose"] for g in again.json()["grasps"]] == [g["pose"] for g in first.json()["grasps"]]
    finally:
        proc.terminate()
        proc.wait(timeout=20)
