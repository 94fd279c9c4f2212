"""Pictures (a leaf: nothing in the core imports it). Matplotlib with the Agg backend, so no
display is ever needed."""
from __future__ import annotations

import numpy as np

from .gripper import box_corners, gripper_boxes


def _plt():
    try:
        import matplotlib
    except ImportError:  # pragma: no cover
        from .errors import PairgraspError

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
_EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]


def draw_camera_view(path, depth: np.ndarray, rgb: np.ndarray | None, T_world_camera, intrinsics,
                     grasps, gripper, *, title: str = "", max_grasps: int = 5) -> None:
    """The camera's depth (and colour) image with the grasps drawn on it: the open gripper's
    boxes as wireframes (best grasp thick), the contacts as dots."""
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
                for a, b in _EDGES:
                    ax.plot(uv[[a, b], 0], uv[[a, b], 1], color=color, lw=2.0 if k == 0 else 0.8)
            c = project(grasps.contacts[k], T_world_camera, intrinsics)
            ax.plot(c[:, 0], c[:, 1], "o", color=color, ms=5 if k == 0 else 3)
        ax.set_xlim(0, img.shape[1])
        ax.set_ylim(img.shape[0], 0)
        ax.set_title(name, fontsize=9)
        ax.axis("off")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
