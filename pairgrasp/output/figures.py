"""Pictures (a leaf: nothing in the core imports it). Matplotlib with the Agg backend, so no
display is ever needed."""
from __future__ import annotations

import numpy as np

from .._common import LENGTH_TOL
from ..method.scoring import combined_score
from ..reach.gripper import BOX_EDGES, box_corners, gripper_boxes


def _plt():
    try:
        import matplotlib
    except ImportError:  # pragma: no cover
        from ..errors import PairgraspError

        raise PairgraspError("pictures need matplotlib: pip install 'pairgrasp[viz]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def project(points: np.ndarray, T_world_camera: np.ndarray, intrinsics) -> np.ndarray:
    """(N, 3) world points -> (N, 2) pixel coordinates (u, v)."""
    T = np.linalg.inv(T_world_camera)
    pc = points @ T[:3, :3].T + T[:3, 3]
    return np.stack([intrinsics.fx * pc[:, 0] / pc[:, 2] + intrinsics.cx,
                     intrinsics.fy * pc[:, 1] / pc[:, 2] + intrinsics.cy], axis=1)


# edges of a box's 8 corners as ordered by gripper.box_corners (index bits: x, y, z)


def draw_camera_view(path, depth: np.ndarray, rgb: np.ndarray | None, camera, grasps, gripper, *,
                     title: str = "", max_grasps: int = 5) -> None:
    """The camera's depth (and colour) image with the grasps drawn on it: the open gripper's
    boxes as wireframes (best grasp thick), the contacts as dots. ``camera``: (Intrinsics,
    T_world_camera (4, 4)), as plan_page takes it."""
    intrinsics, T_world_camera = camera
    plt = _plt()
    panels = 2 if rgb is not None else 1
    fig, axes = plt.subplots(1, panels, figsize=(6.4 * panels, 5.2), dpi=100)
    axes = np.atleast_1d(axes)
    shown = [(axes[0], np.ma.masked_invalid(depth), "viridis", "depth [m]")]
    if rgb is not None:
        shown.append((axes[1], rgb, None, "colour"))
    boxes = box_corners(gripper_boxes(gripper))
    for ax, img, cmap, name in shown:
        im = ax.imshow(img, cmap=cmap)
        if cmap:
            fig.colorbar(im, ax=ax, fraction=0.035, label=name)
        for k in range(min(max_grasps, len(grasps)) - 1, -1, -1):
            T = grasps.poses[k]
            color = "#ff3030" if k == 0 else "#ffd000"
            for corners in boxes:
                uv = project(corners @ T[:3, :3].T + T[:3, 3], T_world_camera, intrinsics)
                for a, b in BOX_EDGES:
                    ax.plot(uv[[a, b], 0], uv[[a, b], 1], color=color, lw=2.0 if k == 0 else 0.8)
            c = project(grasps.contacts[k], T_world_camera, intrinsics)
            ax.plot(c[:, 0], c[:, 1], "o", color=color, ms=5 if k == 0 else 3)
        ax.set_xlim(0, img.shape[1])
        ax.set_ylim(img.shape[0], 0)
        ax.set_title(name, fontsize=9)
        ax.axis("off")
    n = min(max_grasps, len(grasps))
    if n:
        axes[0].plot([], [], "-o", color="#ff3030", lw=2.0, ms=5,
                     label="grasp #1: the open gripper's boxes, its contacts")
        if n > 1:
            axes[0].plot([], [], "-o", color="#ffd000", lw=0.8, ms=3, label=f"grasps #2-#{n}")
        axes[0].legend(fontsize=7, loc="lower left", framealpha=0.85)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


BOUNDARY_COLOR = "#d62728"   # the outline's colour in plane plots (tests look for it)
RANK_COLORS = ["#2ca02c", "#1f77b4", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#7f7f7f"]


def plot_plane(path, result, *, k: int | None = None, title: str = "") -> np.ndarray:
    """The object in its principal plane (like the paper's Figs. 10-13): projected points, the
    outline, the boundary normals, the centroid, and the top-k contact pairs labelled by rank and
    score. Axes are the first two principal axes, in metres.

    Returns (n, 2) the outline vertices' pixel positions (column, row) in the written image."""
    from ..method.boundary import project_to_plane

    plt = _plt()
    frame, outline, grasps = result.frame, result.boundary, result.grasps
    k = len(grasps) if k is None else min(k, len(grasps))
    fig, ax = plt.subplots(figsize=(7.0, 5.6), dpi=110)
    if result.cloud is not None:
        uv = project_to_plane(result.cloud, frame)
        step = max(1, len(uv) // 20000)
        ax.scatter(uv[::step, 0], uv[::step, 1], s=2, c="#8a8a8a", lw=0, label="cloud (projected)")
    for n, r in enumerate(outline.rings()):      # the outline, then any cross-sections
        ring = np.vstack([outline.plane_coords[r], outline.plane_coords[r][:1]])
        ax.plot(ring[:, 0], ring[:, 1], "-" if n == 0 else ":", color=BOUNDARY_COLOR,
                lw=1.6 if n == 0 else 1.0, zorder=5,
                label=f"{outline.hull} hull ({r.stop} vertices)" if n == 0 else
                f"{len(outline.parts)} cross-sections" if n == 1 else None)
    n2 = result.boundary_normals @ frame.axes[:2].T
    n2 /= np.maximum(np.linalg.norm(n2, axis=1, keepdims=True), LENGTH_TOL)
    span = float(np.ptp(outline.plane_coords, axis=0).max())
    a, b = outline.plane_coords, outline.plane_coords + 0.04 * span * n2
    for p0, p1 in zip(a, b):
        ax.plot([p0[0], p1[0]], [p0[1], p1[1]], "-", color="#17becf", lw=0.7)
    ax.plot([], [], "-", color="#17becf", lw=0.7, label="normals (in-plane part)")
    ax.plot(0, 0, "k+", ms=14, mew=2, label="centroid O")
    placed: list = []
    for r in range(k - 1, -1, -1):
        c = project_to_plane(grasps.contacts[r], frame)
        col = RANK_COLORS[r % len(RANK_COLORS)]
        ax.plot(c[:, 0], c[:, 1], "-o", color=col, lw=2.2 if r == 0 else 1.2, ms=4,
                label=f"#{r + 1}: score {grasps.scores[r]:.1f} (A {grasps.score_angle[r]:.1f}, "
                      f"B {grasps.score_centroid[r]:.1f})")
        # the rank at the pair's first contact, stacked beside the labels already placed there
        at = c[0]
        n_near = sum(1 for q in placed if np.linalg.norm(q - at) < 0.06 * span)
        placed.append(at)
        ax.annotate(f"{r + 1}", at, color=col, fontsize=9, fontweight="bold",
                    xytext=(4 + 9 * n_near, -12), textcoords="offset points", zorder=7)
    if k:
        _draw_jaws(ax, result, frame)
    _mark_camera(ax, result, frame, span)
    ax.set_aspect("equal")
    support = result.diagnostics.get("outline_plane") == "support"
    plane = ("the plane through the centroid parallel to the table (support)" if support else
             "the principal plane")
    ax.set_xlabel(f"{'first in-plane' if support else 'first principal'} axis [m]")
    ax.set_ylabel(f"{'second in-plane' if support else 'second principal'} axis [m]")
    ax.set_title((f"{title}\n" if title else "") + f"outline in {plane}, strategy "
                 f"{result.strategy}", fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    fig.tight_layout()
    fig.canvas.draw()
    xy = ax.transData.transform(outline.plane_coords)
    height = fig.canvas.get_width_height()[1]
    _save(fig, path)
    plt.close(fig)
    return np.stack([xy[:, 0], height - xy[:, 1]], axis=1)


def _draw_jaws(ax, result, frame) -> None:
    """The best grasp's two pads at its contacts, in the plane: each a rectangle
    ``finger_width`` along the closing line (outside the contact) by ``finger_thickness``
    across it."""
    from matplotlib.patches import Polygon

    g, T = result.params.gripper, result.grasps.poses[0]
    to_plane = frame.axes[:2]
    x = to_plane @ T[:3, 0]
    x = x / max(float(np.linalg.norm(x)), LENGTH_TOL)
    y = np.array([-x[1], x[0]])
    for side, contact in zip((-1.0, 1.0), result.grasps.contacts[0]):
        p = to_plane @ (contact - frame.centroid)
        inner, outer = p, p + side * g.finger_width * x
        half = 0.5 * g.finger_thickness * y
        corners = np.array([inner - half, outer - half, outer + half, inner + half])
        ax.add_patch(Polygon(corners, closed=True, fc="#2ca02c", ec="k", alpha=0.45, lw=0.8,
                             zorder=6, label="the jaws of #1 at its contacts"
                             if side < 0 else None))


def _mark_camera(ax, result, frame, span: float) -> None:
    """An arrow from the centroid toward the camera (its in-plane part), and whether the camera
    is on the viewer's side of the figure."""
    v = np.asarray(result.params.viewpoint, dtype=float) - frame.centroid
    dist = float(np.linalg.norm(v))
    if dist < LENGTH_TOL:
        return
    u = frame.axes[:2] @ v / dist
    front = float(frame.axes[2] @ v) > 0
    side = "in front of the page" if front else "behind the page"
    label = f"toward the camera ({dist:.2f} m away, {side})"
    if np.linalg.norm(u) > 0.05:
        d = 0.35 * span * u / max(np.linalg.norm(u), LENGTH_TOL)
        ax.annotate("", xy=(d[0], d[1]), xytext=(0.0, 0.0), zorder=8,
                    arrowprops=dict(arrowstyle="->", color="#444444", lw=1.4))
        ax.plot([], [], "-", color="#444444", lw=1.4, label=label + ", in-plane part")
    else:
        ax.plot([], [], "o", mfc="none", color="#444444", label=label + ", along the normal")


OBJECT_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
                 "#bcbd22", "#7f7f7f", "#d62728"]


def plot_scene(path, sp, *, title: str = "") -> None:
    """A clutter frame seen from above (the support plane, or the camera's view without one):
    every object's points in its own colour, each object's best grasp drawn as its two jaws, and
    the execution order (1 = grasps[0], the scene's best) at each object's grasp."""
    plt = _plt()
    from ..perception.segmentation import support_plane

    support = support_plane(sp.plane)
    if support is not None:
        up = np.asarray(support[:3], dtype=float)
    else:
        up = -np.asarray(sp.objects[sp.target].centroid - sp.camera_position, dtype=float)
    up /= np.linalg.norm(up)
    ref = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    a = ref - (ref @ up) * up                     # the frame's x seen from above, and y
    a /= np.linalg.norm(a)
    b = np.cross(up, a)
    flat = lambda q: np.column_stack([q @ a, q @ b])  # noqa: E731
    fig, ax = plt.subplots(figsize=(7.0, 6.4), dpi=110)
    for k, o in enumerate(sp.objects):
        col = OBJECT_COLORS[k % len(OBJECT_COLORS)]
        uv = flat(o.points)
        ax.scatter(uv[:, 0], uv[:, 1], s=2, c=col, lw=0)
        cu = flat(o.centroid[None])[0]
        why = "" if o.result is not None else " (no grasp)" if o.planned else " (not planned)"
        top = uv[np.argmax(uv[:, 1])] if len(uv) else cu
        ax.annotate(f"object {k}{why}", (cu[0], top[1]), color=col, fontsize=8, xytext=(0, 6),
                    textcoords="offset points", ha="center", va="bottom")
    grasps, owners = sp.grasps, sp.grasp_objects
    seen = {}
    for r, k in enumerate(owners):          # each object's first (best) grasp: its turn
        seen.setdefault(int(k), r)
    best = [(k, grasps.contacts[r]) for k, r in sorted(seen.items(), key=lambda kv: kv[1])]
    # the objects whose grasps came after the scene's --top-k: their own best, by its score
    rest = [(k, o.result.grasps) for k, o in enumerate(sp.objects)
            if k not in seen and o.result is not None and len(o.result.grasps)]
    best += [(k, g.contacts[0]) for k, g in sorted(rest, key=lambda kg: -kg[1].scores[0])]
    for turn, (k, contacts) in enumerate(best):
        col = OBJECT_COLORS[k % len(OBJECT_COLORS)]
        c = flat(contacts)
        x = c[1] - c[0]
        x /= max(np.linalg.norm(x), LENGTH_TOL)
        y = np.array([-x[1], x[0]]) * 0.011
        for end, sign in ((c[0], -1.0), (c[1], 1.0)):     # a jaw: a bar across the closing line
            jaw = np.array([end - y + sign * 0.004 * x, end + y + sign * 0.004 * x])
            ax.plot(jaw[:, 0], jaw[:, 1], "-", color="black", lw=3)
        ax.plot(c[:, 0], c[:, 1], "--", color="black", lw=1)
        ax.annotate(f"{turn + 1}", c.mean(axis=0), fontsize=12, fontweight="bold", color="white",
                    ha="center", va="center",
                    bbox=dict(boxstyle="circle,pad=0.2", fc=col, ec="black", lw=1))
    ax.plot([], [], "-", color="black", lw=3, label="each object's best grasp: the jaws")
    ax.plot([], [], "o", color="#999999", ms=9, label="the order of execution (1 = grasps[0])")
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.15)
    ax.set_xlabel(f"{sp.frame} x, seen from above [m]" if abs(up[2]) > 0.9 else "[m]")
    ax.set_ylabel(f"{sp.frame} y [m]" if abs(up[2]) > 0.9 else "[m]")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2)
    ax.set_title(title or f"{len(sp.objects)} objects, their best grasps and the order of "
                          "execution", fontsize=9)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def plot_compare(path, result, k: int = 5) -> None:
    """The three strategies' top-k side by side, A, B and C as grouped bars (Figs. 11-13)."""
    plt = _plt()
    sc = result.params.scoring
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), dpi=110, sharey=True)
    for ax, strategy in zip(axes, ("angle", "centroid", "combined")):
        g = result.ranked(strategy, k)
        c = combined_score(g.score_angle, g.score_centroid, weight_angle=sc.weight_angle,
                           weight_centroid=sc.weight_centroid)
        x = np.arange(len(g))
        for off, vals, name, col in ((-0.27, g.score_angle, "A (angle)", "#4C72B0"),
                                     (0.0, g.score_centroid, "B (centroid)", "#DD8452"),
                                     (0.27, c, "C (combined)", "#55A868")):
            ax.bar(x + off, vals, width=0.26, label=name, color=col)
        ax.set_xticks(x, [f"#{r + 1}\n({i},{j})" for r, (i, j) in enumerate(g.indices)], fontsize=7)
        ax.set_title(f"strategy: {strategy}", fontsize=10)
        ax.set_ylim(0, 105)
    axes[0].set_ylabel("score (0-100)")
    axes[0].legend(fontsize=8, loc="lower left")
    fig.suptitle("top pairs of each strategy (the paper's Table 2)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def _save(fig, path) -> None:
    """Save a figure to ``path`` atomically (the format from its ending; PNG without one)."""
    import io
    from pathlib import Path

    from .._common import write_atomic

    buf = io.BytesIO()
    suffix = Path(path).suffix.lower().lstrip(".")
    fig.savefig(buf, format=suffix if suffix in fig.canvas.get_supported_filetypes() else "png")
    write_atomic(path, buf.getvalue())
