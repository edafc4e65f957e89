"""Draw the documentation figures into docs/figures/.

    python docs/make_figures.py [gripper_frame] [table_mug]    (no name: both)

* gripper_frame.png: the thesis gripper (``GripperGeometry()``) from the front (x-z) and
  the side (y-z), its five boxes labelled, the gripper frame (origin between the pads,
  x closing, z approach) and the contact width and pre-grasp opening of an example grasp.
* table_mug.png: ``normalgrasp.detect`` on GPD's table_mug.pcd (from ../shared, skipped
  with a message when it is absent), drawn by :func:`normalgrasp.viz.render`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

import normalgrasp
from normalgrasp.config import DetectorConfig
from normalgrasp.gripper import GripperGeometry
from normalgrasp.io import load_cloud
from normalgrasp.viz import render

REPO = Path(__file__).resolve().parents[1]
FIGURES = REPO / "docs" / "figures"
TABLE_MUG = REPO.parent / "shared" / "data" / "real" / "gpd" / "table_mug.pcd"
EXAMPLE_WIDTH_M = 0.06  # contact width of the example grasp in gripper_frame.png
MM = 1000.0
BOX_STYLE = {"palm": ("#b8c4d6", "palm"), "finger_left": ("#d9dee6", "finger_left"),
             "finger_right": ("#d9dee6", "finger_right"), "pad_left": ("#f2b45a", "pad_left"),
             "pad_right": ("#f2b45a", "pad_right")}


def gripper_frame_figure(path: Path) -> None:
    """Front (x-z) and side (y-z) drawings of ``GripperGeometry()`` at the opening of an
    example grasp of contact width ``EXAMPLE_WIDTH_M``, in millimetres."""
    gripper = GripperGeometry()
    clearance = DetectorConfig().contacts.pregrasp_clearance
    opening = min(EXAMPLE_WIDTH_M + 2 * clearance, gripper.max_opening)
    boxes = gripper.boxes(opening)
    fig = Figure(figsize=(13, 7.2), dpi=110, facecolor="white")
    FigureCanvasAgg(fig)
    front, side = fig.subplots(1, 2, gridspec_kw={"width_ratios": [2.3, 1]})
    for ax, (h, h_name), title in ((front, (0, "x"), "front view (x-z), y into the page"),
                                   (side, (1, "y"), "side view (y-z), x out of the page")):
        for name, (centre, size) in boxes.items():
            if ax is side and name.endswith("_right"):
                continue  # behind its left twin in the side view
            colour, label = BOX_STYLE[name]
            lo = (centre - 0.5 * size) * MM
            ax.add_patch(Rectangle((lo[h], lo[2]), size[h] * MM, size[2] * MM, facecolor=colour, edgecolor="0.25", lw=1.2))
            x, z, ha, rotation = centre[h] * MM, centre[2] * MM, "center", 0
            if name.startswith("pad") and ax is front:  # too thin for a label inside: beside it, outward
                side_sign = 1 if name.endswith("right") else -1
                x, z, ha = x + side_sign * (0.5 * size[h] * MM + 2.5), z + 3, "left" if side_sign > 0 else "right"
            elif name.startswith("pad"):  # below the frame's axes
                z -= 0.3 * size[2] * MM
            elif name.startswith("finger"):
                rotation = 90
            if ax is side:
                label = label.replace("_left", "s")
            ax.text(x, z, label, ha=ha, va="center", fontsize=9, rotation=rotation)
        _axes_arrows(ax, h_name)
        ax.set_title(title, fontsize=12)
        ax.set_aspect("equal")
        ax.set_xlabel(f"{h_name} (mm)")
        ax.set_ylabel("z (mm)")
        ax.grid(True, color="0.92", zorder=-1)

    pad_top = gripper.fingertip_z * MM
    half_w, half_o = 0.5 * EXAMPLE_WIDTH_M * MM, 0.5 * opening * MM
    # the example object between the pads, its two contacts, and the two spans below it
    front.add_patch(Rectangle((-half_w, -22), 2 * half_w, 36, facecolor="#ececec", edgecolor="0.55", lw=0.8, zorder=0))
    front.text(0, -17, "object", ha="center", fontsize=9, color="0.4")
    for sign in (-1, 1):
        front.plot(sign * half_w, 0, "o", color="k", ms=5, zorder=5)
        front.text(sign * half_w, -3, "contact", ha="center", va="top", fontsize=8.5)
    _span(front, -half_w, half_w, -32, f"contact width w = {EXAMPLE_WIDTH_M * MM:.0f} mm")
    _span(front, -half_o, half_o, -46, f"opening {opening * MM:.0f} mm = w + 2 x {clearance * MM:.0f} mm")
    front.set_xlim(-0.5 * gripper.palm_size[0] * MM - 8, 0.5 * gripper.palm_size[0] * MM + 8)
    palm_bottom = (gripper.palm_front_z - gripper.palm_size[2]) * MM
    for ax in (front, side):
        ax.set_ylim(palm_bottom - 8, pad_top + 25)
    side.set_xlim(-0.5 * gripper.palm_size[1] * MM - 25, 0.5 * gripper.palm_size[1] * MM + 25)
    fig.suptitle(f"normalgrasp gripper frame, thesis gripper (max opening {gripper.max_opening * MM:.0f} mm): "
                 "origin between the pads, x closing, z approach (palm to fingertips), y = z \u00d7 x", fontsize=12)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    fig.savefig(path)


def _axes_arrows(ax, horizontal: str) -> None:
    """The frame's origin, its ``horizontal`` axis ("x" red or "y" green) and z (blue), 25 mm long."""
    colour = {"x": "#d62728", "y": "#2ca02c"}[horizontal]
    label = {"x": "x (closing)", "y": "y"}[horizontal]
    ax.annotate("", xy=(25, 0), xytext=(0, 0), arrowprops={"arrowstyle": "-|>", "color": colour, "lw": 2.2}, zorder=6)
    ax.annotate("", xy=(0, 25), xytext=(0, 0), arrowprops={"arrowstyle": "-|>", "color": "#1f77b4", "lw": 2.2}, zorder=6)
    ax.text(12.5, 1.5, label, color=colour, fontsize=10, ha="center", va="bottom", fontweight="bold")
    ax.text(1.5, 26, "z (approach)", color="#1f77b4", fontsize=10, fontweight="bold")
    ax.plot(0, 0, "o", color="k", ms=6, zorder=7)
    ax.text(-2, 2, "origin", fontsize=8.5, ha="right", va="bottom")


def _span(ax, x0: float, x1: float, z: float, text: str) -> None:
    """A dimension line from ``x0`` to ``x1`` (mm) at height ``z`` (mm) with ``text`` above it."""
    ax.annotate("", xy=(x0, z), xytext=(x1, z), arrowprops={"arrowstyle": "<|-|>", "color": "0.15", "lw": 1.0})
    for x in (x0, x1):
        ax.plot([x, x], [z - 3, z + 2], color="0.4", lw=0.7)
    ax.text(0.5 * (x0 + x1), z + 1.5, text, ha="center", va="bottom", fontsize=9)


def table_mug_figure(path: Path) -> bool:
    """Detect grasps on GPD's table_mug.pcd and draw them; False when the file is absent."""
    if not TABLE_MUG.is_file():
        print(f"skipping {path.name}: {TABLE_MUG} not found", file=sys.stderr)
        return False
    cloud = load_cloud(TABLE_MUG)
    result = normalgrasp.detect(cloud)
    render(result, cloud, png=path)
    return True


FIGURE_MAKERS = {"gripper_frame": gripper_frame_figure, "table_mug": table_mug_figure}  # name -> maker(path), False if skipped


def main(argv: "list[str] | None" = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description="Draw the documentation figures into docs/figures/.")
    parser.add_argument("figures", nargs="*", metavar="FIGURE",
                        help=f"figures to draw, of {', '.join(FIGURE_MAKERS)} (default: all)")
    names = parser.parse_args(argv).figures or list(FIGURE_MAKERS)
    unknown = [name for name in names if name not in FIGURE_MAKERS]
    if unknown:
        parser.error(f"unknown figure '{unknown[0]}' (known: {', '.join(FIGURE_MAKERS)})")
    FIGURES.mkdir(parents=True, exist_ok=True)
    for name in names:
        path = FIGURES / f"{name}.png"
        if FIGURE_MAKERS[name](path) is not False:
            print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
