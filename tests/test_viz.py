"""Pictures: the plane figure, the comparison figure, the interactive 3D page in a real browser."""
import json
import os
import shutil

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.image import imread

from pairgrasp.app.cli import main
from pairgrasp.perception.cloud_io import save_cloud
from pairgrasp.method.planner import plan
from pairgrasp.synthetic.shapes import revolving_body_cloud
from pairgrasp.output.figures import BOUNDARY_COLOR, plot_compare, plot_plane


@pytest.fixture(scope="module")
def result():
    return plan(revolving_body_cloud(n=8000, seed=2, noise=0.0002))


def _rgb(hex_color):
    return np.array([int(hex_color[k:k + 2], 16) for k in (1, 3, 5)]) / 255.0


def test_plane_figure_shows_the_boundary_where_it_is(result, tmp_path):
    path = tmp_path / "plane.png"
    px = plot_plane(path, result)
    img = imread(path)[:, :, :3]
    assert path.stat().st_size > 20000 and img.shape[0] > 500 and img.shape[1] > 500
    red = np.linalg.norm(img - _rgb(BOUNDARY_COLOR), axis=-1) < 0.15
    assert red.sum() > 500
    # at (almost) every outline vertex, a boundary-coloured pixel within 3 px
    hits = 0
    for c, r in np.round(px).astype(int):
        win = red[max(r - 3, 0):r + 4, max(c - 3, 0):c + 4]
        hits += bool(win.any())
    assert hits >= 0.9 * len(px)
    # and not where the object's inside is: the centre of the outline's box is no boundary
    c, r = np.round(px.mean(axis=0)).astype(int)
    assert not red[r - 3:r + 4, c - 3:c + 4].any()


def test_compare_figure(result, tmp_path):
    path = tmp_path / "cmp.png"
    plot_compare(path, result)
    img = imread(path)[:, :, :3]
    assert img.shape[1] > 1000 and len(np.unique((img * 255).astype(int).reshape(-1, 3), axis=0)) > 20


def test_cli_plot_and_html_and_view(tmp_path, capsys):
    import json

    cloud = tmp_path / "body.ply"
    save_cloud(cloud, revolving_body_cloud(n=6000, seed=1, noise=0.0002))
    png, html, js = tmp_path / "p.png", tmp_path / "p.html", tmp_path / "p.json"
    assert main(["plan", str(cloud), "--plot", str(png), "--html", str(html), "--json", str(js),
                 "--include-boundary", "--quiet"]) == 0
    assert png.stat().st_size > 20000
    text = html.read_text()
    assert "plotly" in text.lower() and "<script" in text
    assert '<script src="http' not in text and "<script src='http" not in text   # nothing fetched
    capsys.readouterr()
    assert main(["view", str(js), "--html", str(tmp_path / "v.html")]) == 0
    # the plotting library beside the pages (works offline), once for the folder
    from pairgrasp.output.page import PLOTLY_JS

    assert (tmp_path / PLOTLY_JS).stat().st_size > 1_000_000
    assert f'<script src="{PLOTLY_JS}">' in (tmp_path / "v.html").read_text()
    assert "warning" not in capsys.readouterr().err
    bare = json.loads(js.read_text())
    del bare["boundary"]
    (tmp_path / "bare.json").write_text(json.dumps(bare))
    assert main(["view", str(tmp_path / "bare.json"), "--html", str(tmp_path / "b.html")]) == 0
    assert "no boundary (plan with --include-boundary" in capsys.readouterr().err
    assert main(["compare", str(cloud), "--plot", str(tmp_path / "c.png")]) == 0
    # strings from the document are escaped: a crafted frame or source cannot run a script

    doc = json.loads(js.read_text())
    doc["frame"] = "</script><script>alert(1)</script>"
    doc["source"] = "<img src=x onerror=alert(2)>"
    js.write_text(json.dumps(doc))
    assert main(["view", str(js), "--html", str(tmp_path / "x.html")]) == 0
    page = (tmp_path / "x.html").read_text()
    assert "<script>alert(1)" not in page and "<img src=x" not in page
    assert "&lt;img src=x onerror=alert(2)&gt;" in page


def test_html_page_renders_in_a_headless_browser(tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        if os.environ.get("CI"):
            pytest.fail("CI must install Debian's chromium (see .ci/run)")
        pytest.skip("no chromium on this machine")
    sync_playwright = pytest.importorskip("playwright.sync_api").sync_playwright
    cloud = tmp_path / "body.npy"
    np.save(cloud, revolving_body_cloud(n=5000, seed=4, noise=0.0002))
    html = tmp_path / "page.html"
    assert main(["plan", str(cloud), "--html", str(html), "--quiet"]) == 0
    shot = tmp_path / "shot.png"
    errors = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--no-first-run"])
        page = browser.new_page(viewport={"width": 1000, "height": 900})
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.route("http*://**", lambda route: (errors.append(f"network request: {route.request.url}"),
                                                route.abort()))
        page.goto(html.as_uri())
        page.wait_for_selector(".plotly canvas, .js-plotly-plot .main-svg", timeout=20000)
        page.wait_for_timeout(1500)
        page.screenshot(path=str(shot))
        browser.close()
    assert errors == []
    img = imread(shot)[:, :, :3]
    colours = np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 200                 # a rendered plot, not a blank page


def test_the_page_of_a_depth_frame_is_small_and_shows_the_camera(tmp_path):
    """A 640 x 480 frame's 3D page stays under 2 MB (points thinned; the library beside it) and
    draws the camera's view pyramid; each grasp's hover names its centre."""
    from pairgrasp.perception.camera import KINECT_V1, save_depth_png
    from pairgrasp.synthetic.scenes import camera_on_sphere, tabletop_scene
    from pairgrasp.synthetic.shapes import box

    scene, _ = tabletop_scene([box((0.04, 0.05, 0.10)), box((0.03, 0.07, 0.06))], seed=3)
    T = camera_on_sphere([0.0, 0.0, 0.05], 0.6, np.radians(55.0), 0.4)
    depth = scene.render(T, KINECT_V1, seed=3)
    assert depth.shape == (480, 640)
    save_depth_png(tmp_path / "d.png", depth, KINECT_V1)
    (tmp_path / "cam.json").write_text(json.dumps({**KINECT_V1.to_dict(), "T_world_camera": T.tolist()}))
    page = tmp_path / "p.html"
    assert main(["plan", str(tmp_path / "d.png"), "--intrinsics", str(tmp_path / "cam.json"),
                 "--extrinsic", str(tmp_path / "cam.json"), "--html", str(page), "--quiet"]) == 0
    text = page.read_text()
    assert page.stat().st_size < 2_000_000
    assert "camera (view pyramid)" in text and "centre (" in text


def test_plane_figure_draws_the_top_pairs_and_the_best_grasps_jaws(result, tmp_path, monkeypatch):
    """The five best pairs (a line each, labelled by rank) and the best grasp's two jaws (the loop
    over the outline's rings once overwrote the number of pairs to draw)."""
    from matplotlib.patches import Polygon

    from pairgrasp.output import figures

    drawn = {}

    def keep(fig, path):
        ax = fig.axes[0]
        drawn["pairs"] = [ln.get_label() for ln in ax.lines if ln.get_label().startswith("#")]
        drawn["jaws"] = sum(isinstance(a, Polygon) for a in ax.patches)

    monkeypatch.setattr(figures, "_save", keep)
    plot_plane(tmp_path / "plane.png", result, k=5)
    assert [s.split(":")[0] for s in drawn["pairs"]] == ["#5", "#4", "#3", "#2", "#1"]
    assert drawn["jaws"] == 2


def test_the_demo_writes_the_readmes_pictures_beside_its_json(tmp_path, capsys):
    from pairgrasp.app.cli import main

    assert main(["demo", "--out", str(tmp_path)]) == 0
    said = capsys.readouterr().out
    for name in ("plane.png", "scene.png", "scene.html", "plan_object.json", "plan_scene.json"):
        assert (tmp_path / name).stat().st_size > 1000, name
        assert str(tmp_path / name) in said
