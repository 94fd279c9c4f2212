"""Draw docs/images/gripper.png: every [gripper] field on the hand it describes, to scale.

    python scripts/gripper_figure.py [PRESET] [OUT.png]
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from pairgrasp.config import CollisionParams, GripperParams  # noqa: E402
from pairgrasp.reach.gripper import gripper_boxes  # noqa: E402


def _dim(ax, a, b, text, off=(0, 0), color="k"):
    ax.annotate("", xy=a, xytext=b, arrowprops=dict(arrowstyle="<->", color=color, lw=0.9))
    ax.text((a[0] + b[0]) / 2 + off[0], (a[1] + b[1]) / 2 + off[1], text, fontsize=7.5,
            ha="center", va="center", color=color,
            bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.85))


def main(preset="robotiq-2f85", out="docs/images/gripper.png"):
    g = GripperParams(name=preset)
    tip_clear = CollisionParams().tip_clearance
    b = gripper_boxes(g) * 1000.0           # mm, gripper frame: x closing, y across, z approach
    fig, (front, side) = plt.subplots(1, 2, figsize=(10, 5.6), dpi=130)
    for ax, i, label in ((front, 0, "x: closing axis [mm]"), (side, 1, "y: across the pads [mm]")):
        for k, (lo, hi) in enumerate(b):
            ax.add_patch(Rectangle((lo[i], -hi[2]), hi[i] - lo[i], hi[2] - lo[2],
                                   fc="#9aa7b8" if k < 2 else "#4c5566", ec="k", lw=0.8))
        z_tip = g.tip_depth * 1000
        ax.axhline(-(z_tip + tip_clear * 1000), color="#c0392b", lw=0.8, ls=":")
        ax.plot([0], [0], "r+", ms=12, mew=1.5)
        ax.set_xlabel(label)
        ax.set_aspect("equal")
        ax.grid(alpha=0.25)
    front.set_ylabel("-z: against the approach [mm] (the grasp centre at 0)")
    o, fw, fl, td = (g.max_opening * 1e3, g.finger_width * 1e3, g.finger_length * 1e3,
                     g.tip_depth * 1e3)
    pd, ps, pw, ft = g.palm_depth * 1e3, g.palm_span * 1e3, g.palm_width * 1e3, g.finger_thickness * 1e3
    _dim(front, (-o / 2, -td - 8), (o / 2, -td - 8), f"max_opening {o:.0f}")
    _dim(front, (o / 2, 6), (o / 2 + fw, 6), f"finger_width {fw:.0f}", off=(0, 9))
    _dim(front, (o / 2 + fw + 6, -td), (o / 2 + fw + 6, fl - td), f"finger_length {fl:.0f}", off=(20, 0))
    _dim(front, (-o / 2 - fw - 6, 0), (-o / 2 - fw - 6, -td), f"tip_depth {td:.0f}", off=(-20, 0))
    _dim(front, (-ps / 2, fl - td + pd + 6), (ps / 2, fl - td + pd + 6), f"palm_span {ps:.0f}")
    _dim(front, (ps / 2 + 6, fl - td), (ps / 2 + 6, fl - td + pd), f"palm_depth {pd:.0f}", off=(18, 0))
    front.text(0, 4, "grasp centre\n(the pads' centres)", fontsize=7, ha="center", va="bottom",
               color="r")
    front.text(-o / 2 - fw, -(td + tip_clear * 1e3) - 4,
               f"tip_clearance {tip_clear * 1e3:.0f} mm: kept from the table", fontsize=7,
               color="#c0392b", va="top")
    _dim(side, (-ft / 2, -td - 8), (ft / 2, -td - 8), f"finger_thickness {ft:.0f}")
    _dim(side, (-pw / 2, fl - td + pd + 6), (pw / 2, fl - td + pd + 6), f"palm_width {pw:.0f}")
    for ax in (front, side):
        ax.invert_yaxis()
        ax.set_ylim(-(td + tip_clear * 1e3) - 25, fl - td + pd + 20)
    front.set_xlim(-ps / 2 - 30, ps / 2 + 45)
    side.set_xlim(-pw / 2 - 25, pw / 2 + 25)
    fig.suptitle(f"[gripper] fields of the {preset} preset, to scale: the fingers open, seen "
                 "along y (left) and along x (right)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(*sys.argv[1:])
