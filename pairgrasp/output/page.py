"""The interactive 3D page of a plan (a leaf: nothing in the core imports it): one self-contained
HTML file, plotly's JavaScript embedded, so it works offline."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..reach.gripper import BOX_EDGES, box_corners, gripper_boxes
from .figures import BOUNDARY_COLOR, OBJECT_COLORS, RANK_COLORS
from .report import write_text_atomic


def check_plan_document(doc) -> None:
    """Raise InvalidParameter naming the first field of a ``pairgrasp.plan/1`` document that the
    page cannot draw (missing, of the wrong type or shape, or not finite)."""
    from ..errors import InvalidParameter

    def bad(where, what):
        raise InvalidParameter(f"not a valid pairgrasp.plan/1 document: {where} must be {what}")

    def number(v, where, *, optional=False):
        if v is None and optional:
            return
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            bad(where, "a finite number")

    def whole(v, low=0):
        return isinstance(v, int) and not isinstance(v, bool) and v >= low

    def array(v, shape, where):
        try:
            a = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            bad(where, f"numbers of shape {shape}")
        if a.ndim != len(shape) or any(s is not None and n != s for n, s in zip(a.shape, shape)) \
                or not np.isfinite(a).all():
            bad(where, f"finite numbers of shape {tuple('n' if s is None else s for s in shape)}")

    if not isinstance(doc, dict) or doc.get("schema") != "pairgrasp.plan/1":
        bad("schema", "'pairgrasp.plan/1'")
    for key in ("frame", "source", "strategy"):
        if doc.get(key) is not None and not isinstance(doc[key], str):
            bad(key, "a string")
    if not isinstance(doc.get("object"), dict):
        bad("object", "an object (its centroid, ...)")
    if doc["object"].get("centroid") is not None:
        array(doc["object"]["centroid"], (3,), "object.centroid")
    if "gripper" in doc and not isinstance(doc["gripper"], dict):
        bad("gripper", "an object of gripper fields")
    if "boundary" in doc:
        if not isinstance(doc["boundary"], dict) or "points" not in doc["boundary"]:
            bad("boundary", "an object with points")
        array(doc["boundary"]["points"], (None, 3), "boundary.points")
    if not isinstance(doc.get("grasps"), list):
        bad("grasps", "a list")
    for r, g in enumerate(doc["grasps"]):
        at = f"grasps[{r}]"
        if not isinstance(g, dict):
            bad(at, "an object")
        array(g.get("pose"), (4, 4), f"{at}.pose")
        array(g.get("contacts"), (2, 3), f"{at}.contacts")
        idx = g.get("indices")
        if not isinstance(idx, list) or len(idx) != 2 or not all(whole(i) for i in idx):
            bad(f"{at}.indices", "two whole numbers")
        if not whole(g.get("rank"), 1):
            bad(f"{at}.rank", "a whole number >= 1")
        for key in ("width", "score", "score_angle", "score_centroid"):
            number(g.get(key), f"{at}.{key}")
        for key in ("mu_required", "approach_tilt"):
            number(g.get(key), f"{at}.{key}", optional=True)
        if not whole(g.get("object", 0)):
            bad(f"{at}.object", "a whole number >= 0")


def _gripper_lines(T: np.ndarray, gripper, width: float) -> np.ndarray:
    """Polyline (with NaN breaks) of the gripper's outline at pose T, jaws at ``width``."""
    boxes = box_corners(gripper_boxes(gripper, opening=width))
    segs = []
    for corners in boxes:
        w = corners @ T[:3, :3].T + T[:3, 3]
        for a, b in BOX_EDGES:
            segs += [w[a], w[b], [np.nan] * 3]
    return np.asarray(segs)


def _text(value) -> str:
    """A document's string made safe for the page: HTML-escaped (also inside plotly's JSON, so
    that no "</script>" can end its script element)."""
    import html as _html

    return _html.escape(str(value), quote=True)


MAX_SCENE_POINTS = 15_000    # scene points drawn (every n-th): a 640x480 frame's page < 2 MB
MAX_OBJECT_POINTS = 10_000   # per object
PLOTLY_JS = "plotly.min.js"  # written beside the page once, shared by every page of the folder


def _frustum(intrinsics, T: np.ndarray, depth: float) -> np.ndarray:
    """The camera's view pyramid as a polyline (with NaN breaks), scene frame: the optical
    centre to the image's four corners back-projected to ``depth`` metres."""
    w, h = intrinsics.width, intrinsics.height
    corners = np.array([[(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, 1.0]
                        for u, v in ((0, 0), (w, 0), (w, h), (0, h))]) * depth
    world = corners @ T[:3, :3].T + T[:3, 3]
    o, gap = T[:3, 3], np.full(3, np.nan)
    lines = [world[[0, 1, 2, 3, 0]], gap[None]]
    for c in world:
        lines += [np.stack([o, c]), gap[None]]
    return np.concatenate(lines)


def plan_page(path, doc: dict, *, cloud: np.ndarray | None = None, scene: np.ndarray | None = None,
              gripper=None, k: int = 5, clouds: list | None = None, camera=None) -> None:
    """An interactive 3D page (plotly; works offline: its JavaScript is written once beside the
    page as PLOTLY_JS) of a ``pairgrasp.plan/1`` document: the scene and object points (thinned
    to MAX_SCENE_POINTS and MAX_OBJECT_POINTS), the boundary, the camera's view pyramid
    (``camera``: (Intrinsics, T (4, 4) camera in the scene frame), when known), the top-k grasps
    as gripper outlines with their centre and scores on hover, and the scores table below."""
    try:
        import plotly.graph_objects as go
    except ImportError:  # pragma: no cover
        from ..errors import PairgraspError

        raise PairgraspError("the 3D page needs plotly: pip install 'pairgrasp[viz]'") from None
    from ..config import GripperParams

    check_plan_document(doc)
    if gripper is None:
        fields = {f: doc["gripper"][f] for f in GripperParams.__dataclass_fields__ if f in doc.get("gripper", {})}
        gripper = GripperParams(**fields)
    fig = go.Figure()
    _point_traces(fig, go, scene, cloud, clouds, camera)
    if "boundary" in doc:
        pts = np.asarray(doc["boundary"]["points"])
        starts = [0, *doc["boundary"].get("parts", []), len(pts)]
        # each closed ring (the outline, then any cross-sections), NaN rows between them
        rings = [np.vstack([pts[a:b], pts[a:a + 1], np.full((1, 3), np.nan)])
                 for a, b in zip(starts[:-1], starts[1:]) if b > a]
        b = np.vstack(rings)
        fig.add_trace(go.Scatter3d(x=b[:, 0], y=b[:, 1], z=b[:, 2], mode="lines+markers",
                                   name="boundary", line=dict(color=BOUNDARY_COLOR, width=4),
                                   marker=dict(size=2, color=BOUNDARY_COLOR), hoverinfo="skip"))
    o = doc["object"].get("centroid")
    if o is not None:
        fig.add_trace(go.Scatter3d(x=[o[0]], y=[o[1]], z=[o[2]], mode="markers", name="centroid",
                                   marker=dict(size=6, color="black", symbol="cross")))
    rows = _grasp_traces(fig, go, doc, gripper, k)
    frame, source = _text(doc.get("frame")), _text(doc.get("source") or "plan")
    fig.update_layout(scene=dict(aspectmode="data", xaxis_title=f"x [m] ({frame})",
                                 yaxis_title="y [m]", zaxis_title="z [m]"),
                      margin=dict(l=0, r=0, t=30, b=0), height=650,
                      title=f"pairgrasp: {source}, strategy {_text(doc.get('strategy'))}")
    table = "".join(
        f"<tr><td>{int(g['rank'])}</td><td>{int(g['indices'][0])}, {int(g['indices'][1])}</td>"
        f"<td>{g['score_angle']:.2f}</td><td>{g['score_centroid']:.2f}</td><td>{g['score']:.2f}</td>"
        f"<td>{g['width']:.4f}</td><td>{g.get('mu_required') or float('nan'):.3f}</td>"
        f"<td>{g.get('approach_tilt') or 0.0:.2f}</td></tr>" for g in rows)
    body = fig.to_html(full_html=False, include_plotlyjs=False)
    _write_plotly_js(Path(path).parent)
    html = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>pairgrasp plan</title>
<script src="{PLOTLY_JS}"></script>
<style>body{{font-family:sans-serif;margin:12px}} table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:3px 8px;text-align:right}}</style></head>
<body>{body}
<h3>Grasps (frame {frame}, metres, radians, scores 0-100)</h3>
<table><tr><th>rank</th><th>pair</th><th>A</th><th>B</th><th>score</th><th>width</th>
<th>mu required</th><th>approach tilt</th></tr>{table}</table>
</body></html>
"""
    write_text_atomic(path, html)


def _point_traces(fig, go, scene, cloud, clouds, camera) -> None:
    """The scene's and the objects' points (thinned) and the camera's view pyramid."""

    def pts_trace(p, name, color, size, most):
        p = np.asarray(p, dtype=float)
        p = np.round(p[np.isfinite(p).all(axis=1)][::max(1, -(-len(p) // most))], 4)  # 0.1 mm
        fig.add_trace(go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="markers", name=name,
                                   marker=dict(size=size, color=color), hoverinfo="skip"))

    if scene is not None and len(scene):
        pts_trace(scene, "scene", "#bbbbbb", 1, MAX_SCENE_POINTS)
    if cloud is not None and len(cloud):
        pts_trace(cloud, "object", "#4477aa", 2, MAX_OBJECT_POINTS)
    for j, c in enumerate(clouds or []):
        if len(c):
            pts_trace(c, f"object {j}" if len(clouds) > 1 else "object",
                      OBJECT_COLORS[j % len(OBJECT_COLORS)] if len(clouds) > 1 else "#4477aa", 2,
                      MAX_OBJECT_POINTS)
    if camera is not None and camera[0] is not None and scene is not None and len(scene):
        intr, T_cam = camera
        reach = float(np.nanmedian(np.linalg.norm(np.asarray(scene) - T_cam[:3, 3], axis=1)))
        f = _frustum(intr, np.asarray(T_cam, dtype=float), 0.5 * reach)
        fig.add_trace(go.Scatter3d(x=f[:, 0], y=f[:, 1], z=f[:, 2], mode="lines",
                                   name="camera (view pyramid)", line=dict(color="#333333", width=2),
                                   hoverinfo="skip"))


def _grasp_traces(fig, go, doc: dict, gripper, k: int) -> list[dict]:
    """The k best grasps of ``doc``, and every other object's best, drawn as gripper outlines
    with their contacts; returns those grasps' records."""
    firsts = {}
    for r, g in enumerate(doc["grasps"]):
        firsts.setdefault(g.get("object", 0), r)
    rows = [g for r, g in enumerate(doc["grasps"]) if r < k or r in firsts.values()]
    for g in rows[::-1]:
        T = np.asarray(g["pose"])
        lines = _gripper_lines(T, gripper, min(gripper.max_opening, g["width"] + 0.01))
        centre = ", ".join(f"{v:.3f}" for v in T[:3, 3])
        hover = (f"rank {g['rank']}, object {g.get('object', 0)}<br>centre ({centre}) m"
                 f"<br>score {g['score']:.2f}<br>A {g['score_angle']:.2f}"
                 f"<br>B {g['score_centroid']:.2f}<br>width {g['width']:.4f} m"
                 f"<br>mu required {g.get('mu_required') or float('nan'):.3f}")
        col = RANK_COLORS[(g["rank"] - 1) % len(RANK_COLORS)]
        fig.add_trace(go.Scatter3d(x=lines[:, 0], y=lines[:, 1], z=lines[:, 2], mode="lines",
                                   name=f"grasp #{g['rank']} ({g['score']:.1f})",
                                   line=dict(color=col, width=6 if g["rank"] == 1 else 3),
                                   hovertext=hover, hoverinfo="text"))
        c = np.asarray(g["contacts"])
        fig.add_trace(go.Scatter3d(x=c[:, 0], y=c[:, 1], z=c[:, 2], mode="markers",
                                   marker=dict(size=5, color=col), showlegend=False,
                                   hovertext=hover, hoverinfo="text"))
    return rows


def _write_plotly_js(folder: Path) -> None:
    """plotly's JavaScript as PLOTLY_JS in ``folder``, unless the same one is there already."""
    from plotly.offline import get_plotlyjs

    js = get_plotlyjs()
    target = folder / PLOTLY_JS
    if target.is_file() and target.stat().st_size == len(js.encode("utf-8")):
        return
    write_text_atomic(target, js)
