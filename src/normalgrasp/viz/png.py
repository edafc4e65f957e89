"""A still PNG of a :class:`~.scene.Scene`, rendered without a display (matplotlib Agg).

Hands are drawn as GPD and graspnetAPI draw them: a slim line drawing of the two fingers at
the grasp's opening, the palm bar and the wrist (:func:`~.scene.hand_outline_segments`), in
the colour of the grasp's band and numbered by its rank, the best one thick. The camera is
orthographic and looks from the sensor's side (:func:`~.scene.view_direction`) in the view
frame of :func:`~.scene.world2view` (z up along the table normal). Points are painted far to
near, the object's by height and the table's small and grey (:func:`~.scene.point_colors`);
where points lie in front of a hand, that part of it is dashed and faded.
"""

from __future__ import annotations

import io

import numpy as np

from ..errors import InputError, require
from ..io import write_atomic
from ..ranking import BANDS
from .scene import (TABLE_BAND_M, TABLE_GREY, Scene, above_table, hand_outline_segments, height_colors, point_colors,
                    point_spacing, subsample, table_z, view_direction, world2view)

MAX_POINTS = 40_000
DPI = 100
PICTURE = (0.0, 0.0, 0.75, 0.9)  # (left, bottom, width, height) of the picture, figure fraction; the legend: right
FRAME_MARGIN = 0.15  # the framed volume and the picture reach this fraction of their extent past the hands and object
MIN_HALF_EXTENT_M = 0.06
LINE_PT = (3.4, 1.6)  # line width (points) of the best hand and of the others
OTHER_ALPHA = 0.85
HIDDEN_ALPHA = 0.55
HIDDEN_WIDTH = 0.7  # of the visible line's width
HIDDEN_DASHES = (0, (2.0, 2.5))  # dash, gap in line widths
HALO_PT = 2.0  # the white edge around a hand's visible lines, points
HIDDEN_SPACINGS = 2.0  # a hand is hidden where points lie more than this many point spacings in front of it
HIDDEN_RUN = 7  # (odd) a part of a hand is hidden where most of the nearest this many samples along it are
DOT_PX = (1.5, 7.0)  # smallest and largest dot of an object point, pixels
TABLE_DOT = 0.6  # a table point's dot, as a fraction of an object point's
TABLE_SHARE = 0.25  # the table's points are at most this fraction of the points drawn
LABEL_OFFSET_PX = 14.0  # a rank label sits this far past the end of its hand's wrist
LABEL_MIN_GAP_PX = 20.0
SCALE_BARS_M = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)


def write_png(scene: Scene, path, size_px: tuple = (1200, 900), max_points: int = MAX_POINTS) -> None:
    """Write a still image of ``scene`` to ``path`` (atomically).

    size_px : (width, height) in pixels; max_points : points drawn at most.
    """
    if len(size_px) != 2 or min(size_px) < 100:
        raise InputError(f"size_px must be (width, height) of at least 100 pixels, got {size_px!r}")
    data = png_bytes(scene, size_px, max_points)
    write_atomic(path, lambda f: f.write(data))


def png_bytes(scene: Scene, size_px: tuple = (1200, 900), max_points: int = MAX_POINTS) -> bytes:
    """The PNG image of ``scene`` as bytes; see :func:`write_png`."""
    require("matplotlib", "viz")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    to_view = world2view(scene)
    R, t = to_view[:3, :3], to_view[:3, 3]
    azimuth, elevation = view_direction(scene, to_view)
    view2screen = screen_axes(azimuth, elevation)
    z_table = table_z(scene, to_view)
    hands_view = hand_outline_segments(scene.gripper, scene.grasps2world, scene.openings) @ R.T + t  # (k, 4, 2, 3)
    xyz_view, rgb, is_object = _framed_points(scene, R, t, hands_view, z_table, max_points)
    hands = hands_view @ view2screen.T  # screen coordinates, m: right, up, towards the eye
    points = xyz_view @ view2screen.T

    fig = Figure(figsize=(size_px[0] / DPI, size_px[1] / DPI), dpi=DPI, facecolor="white")
    FigureCanvasAgg(fig)
    ax = fig.add_axes(PICTURE)
    picture_px = np.array([size_px[0] * PICTURE[2], size_px[1] * PICTURE[3]])
    lo, hi = _screen_limits(hands, points[is_object] if is_object.any() else points, picture_px)
    m_per_px = (hi[0] - lo[0]) / picture_px[0]
    spacing = point_spacing(xyz_view[is_object] if is_object.sum() >= 2 else xyz_view)
    dot_px = float(np.clip(spacing / m_per_px, *DOT_PX))
    order = np.argsort(points[:, 2], kind="stable")  # far to near
    ax.scatter(points[order, 0], points[order, 1], c=rgb[order], marker="o", linewidths=0, zorder=1,
               s=(np.where(is_object[order], 1.0, TABLE_DOT) * dot_px * 72 / DPI) ** 2)
    hidden = _occlusion(points, dot_px * m_per_px, HIDDEN_SPACINGS * spacing)
    _draw_hands(ax, hands, scene.band_colors, hidden, step_m=0.5 * dot_px * m_per_px)
    _rank_labels(ax, hands, scene.band_colors, m_per_px)
    ax.set_xlim(lo[0], hi[0]); ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_axis_off()
    _scale_bar(ax, lo, hi)

    n = len(scene.scores)
    title = f"{scene.title}: {n} grasp{'s' if n != 1 else ''}" if n else f"{scene.title}: no grasp ({scene.reason})"
    fig.text(0.5, 0.975, title, ha="center", va="top", fontsize=15)
    degrees = f"{elevation:.0f}\N{DEGREE SIGN}"
    tilt = f"{degrees} above the table" if z_table is not None else f"at {degrees} elevation"
    seen = f"Seen from the sensor's side, {tilt}." if scene.camera_position_world is not None else f"Seen {tilt}."
    hands_key = ("Each hand: its two fingers at the grasp's opening, the palm bar and the wrist; "
                 "the number is its rank. ")
    fig.text(0.5, 0.935, (hands_key if n else "") + seen, ha="center", va="top", fontsize=10.5, color="0.3")
    _legend(fig, scene, has_object=bool(is_object.any()), has_table=bool((~is_object).any()))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, facecolor="white")
    return buf.getvalue()


def screen_axes(azimuth: float, elevation: float) -> np.ndarray:
    """(3, 3) rotation from the view frame to the screen of an orthographic camera at
    ``azimuth``, ``elevation`` (degrees, about and above the view frame's z): rows are the
    screen's right, its up and the direction towards the eye, so a point's third screen
    coordinate grows towards the viewer."""
    a, e = np.radians(azimuth), np.radians(elevation)
    towards_eye = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    right = np.array([-np.sin(a), np.cos(a), 0.0])
    return np.stack([right, np.cross(towards_eye, right), towards_eye])


def _framed_points(scene: Scene, R: np.ndarray, t: np.ndarray, hands_view: np.ndarray, z_table: "float | None",
                   max_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points drawn: at most ``max_points`` (of them at most :data:`TABLE_SHARE` the
    table's) of those in the framed volume, the extent of the hands (``hands_view``
    (k, 4, 2, 3)) and of the object's points within their reach (else of the object) with a
    margin, down to the table. Returns (m, 3) view-frame positions (m), (m, 3) RGB in [0, 1],
    and (m,) bool: is the object's."""
    if scene.points_world is None or not len(scene.points_world):
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=bool)
    xyz = scene.points_world @ R.T + t
    above = above_table(xyz, z_table)
    object_xyz = xyz[above] if above.any() else xyz
    if hands_view.size:
        reach = hands_view.reshape(-1, 3)
        reach_m = np.max(np.linalg.norm(reach, axis=1))  # from the view frame's origin, the grasps' centre
        near = object_xyz[np.linalg.norm(object_xyz, axis=1) < reach_m]
        extent = np.vstack([reach, np.percentile(near, [1, 99], axis=0)]) if len(near) else reach
    else:
        extent = np.percentile(object_xyz, [2, 98], axis=0)
    centre = 0.5 * (extent.min(axis=0) + extent.max(axis=0))
    half = np.maximum(0.5 * np.ptp(extent, axis=0) * (1 + 2 * FRAME_MARGIN), MIN_HALF_EXTENT_M)
    lo, hi = centre - half, centre + half
    if z_table is not None:
        lo[2] = min(lo[2], z_table - TABLE_BAND_M)
    inside = np.all((xyz >= lo) & (xyz <= hi), axis=1)
    table = np.flatnonzero(inside & ~above)
    table = table[subsample(len(table), int(TABLE_SHARE * max_points))]
    objects = np.flatnonzero(inside & above)
    inside = np.sort(np.concatenate([objects[subsample(len(objects), max_points - len(table))], table]))
    colors = None if scene.colors is None else np.asarray(scene.colors)[inside]
    rgb, is_object = point_colors(xyz[inside], colors, z_table)
    return xyz[inside], rgb, is_object


def _screen_limits(hands: np.ndarray, objects: np.ndarray, picture_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper (2,) corners (m) on the screen of the picture: the hands (k, 4, 2, 3) and
    the object's points (n, 3), screen coordinates, with a margin, scaled alike on both axes to
    fill ``picture_px`` (2,) pixels."""
    extent = [hands.reshape(-1, 3)[:, :2]]
    if len(objects):
        extent.append(np.percentile(objects[:, :2], [1, 99], axis=0))
    extent = np.vstack(extent)
    if not len(extent):
        extent = np.zeros((1, 2))
    centre = 0.5 * (extent.min(axis=0) + extent.max(axis=0))
    half = 0.5 * np.ptp(extent, axis=0) * (1 + 2 * FRAME_MARGIN)
    aspect = picture_px[0] / picture_px[1]
    half_x = max(half[0], half[1] * aspect, MIN_HALF_EXTENT_M)
    half = np.array([half_x, half_x / aspect])
    return centre - half, centre + half


def _occlusion(points: np.ndarray, cell_m: float, tolerance_m: float):
    """A test of which screen positions (m, 3) lie behind the drawn ``points`` (n, 3), screen
    coordinates (m): a depth buffer of the nearest point in each ``cell_m`` square, and a point
    is hidden when that one is more than ``tolerance_m`` nearer. Returns a function of (m, 3)
    positions giving (m,) bool."""
    if not len(points):
        return lambda positions: np.zeros(len(positions), dtype=bool)
    origin = points[:, :2].min(axis=0)
    cells = np.floor((points[:, :2] - origin) / cell_m).astype(int)
    nearest = np.full(cells.max(axis=0) + 1, -np.inf)
    np.maximum.at(nearest, (cells[:, 0], cells[:, 1]), points[:, 2])

    def hidden(positions: np.ndarray) -> np.ndarray:
        c = np.floor((positions[:, :2] - origin) / cell_m).astype(int)
        inside = np.all((c >= 0) & (c < nearest.shape), axis=1)
        front = np.full(len(positions), -np.inf)
        front[inside] = nearest[c[inside, 0], c[inside, 1]]
        return front > positions[:, 2] + tolerance_m

    return hidden


def _draw_hands(ax, hands: np.ndarray, colors: np.ndarray, hidden, step_m: float) -> None:
    """Draw ``hands`` (k, s, 2, 3), screen coordinates (m), best first, in ``colors`` (k, 3):
    each segment cut every ``step_m`` (m) into parts that ``hidden`` tells apart, the visible
    ones solid with a white edge, the hidden ones dashed and faded; the best hand on top."""
    from matplotlib import patheffects

    for rank in range(len(hands), 0, -1):
        parts = {False: [], True: []}  # hidden? -> [(2, 2) screen segments]
        for a, b in hands[rank - 1]:
            n = max(2, int(np.ceil(np.linalg.norm(b[:2] - a[:2]) / step_m)))
            behind = hidden(a + ((np.arange(n) + 0.5) / n)[:, None] * (b - a))
            behind = np.convolve(behind, np.ones(HIDDEN_RUN) / HIDDEN_RUN, mode="same") > 0.5  # no flicker
            bounds = np.concatenate([[0], np.flatnonzero(np.diff(behind)) + 1, [n]])
            for i0, i1 in zip(bounds[:-1], bounds[1:]):
                parts[bool(behind[i0])].append(np.stack([a + i0 / n * (b - a), a + i1 / n * (b - a)])[:, :2])
        width, alpha = (LINE_PT[0], 1.0) if rank == 1 else (LINE_PT[1], OTHER_ALPHA)
        for is_hidden, segments in parts.items():
            if not segments:
                continue
            xy = np.concatenate([np.vstack([s, [np.nan, np.nan]]) for s in segments])
            if is_hidden:
                ax.plot(xy[:, 0], xy[:, 1], color=colors[rank - 1], lw=HIDDEN_WIDTH * width, alpha=HIDDEN_ALPHA,
                        ls=HIDDEN_DASHES, zorder=2)
            else:
                halo = [patheffects.Stroke(linewidth=width + 2 * HALO_PT, foreground="white"), patheffects.Normal()]
                ax.plot(xy[:, 0], xy[:, 1], color=colors[rank - 1], lw=width, alpha=alpha, solid_capstyle="round",
                        solid_joinstyle="round", path_effects=halo, zorder=4 if rank == 1 else 3)


def _rank_labels(ax, hands: np.ndarray, colors: np.ndarray, m_per_px: float) -> None:
    """Each hand's rank just past the end of its wrist (the last of ``hands`` (k, s, 2, 3)
    segments, screen coordinates, m), framed in its band colour ``colors`` (k, 3); a label that
    would sit on an earlier one moves further out."""
    placed = []
    for rank, (hand, color) in enumerate(zip(hands, colors), start=1):
        start, end = hand[-1, 0, :2], hand[-1, 1, :2]
        length = np.linalg.norm(end - start)
        seen_end_on = length <= LABEL_OFFSET_PX * m_per_px
        outward = np.array([0.0, 1.0]) if seen_end_on else (end - start) / length
        at = end + outward * LABEL_OFFSET_PX * m_per_px
        for _ in range(4):
            if all(np.linalg.norm(at - p) >= LABEL_MIN_GAP_PX * m_per_px for p in placed):
                break
            at = at + outward * LABEL_MIN_GAP_PX * m_per_px
        placed.append(at)
        ax.text(at[0], at[1], str(rank), ha="center", va="center", fontsize=13 if rank == 1 else 10.5,
                fontweight="bold" if rank == 1 else "normal", color="0.1", zorder=6 if rank == 1 else 5,
                bbox={"boxstyle": "round,pad=0.18", "facecolor": "white", "edgecolor": color,
                      "linewidth": 2.0 if rank == 1 else 1.2})


def _scale_bar(ax, lo: np.ndarray, hi: np.ndarray) -> None:
    """A bar of a round length (at most a fifth of the picture's width) in its lower right corner;
    the camera is orthographic, so it holds at every depth. ``lo``, ``hi`` : (2,) picture corners, m."""
    width = hi[0] - lo[0]
    length = max([b for b in SCALE_BARS_M if b <= 0.2 * width], default=SCALE_BARS_M[0])
    x1, y = hi[0] - 0.03 * width, lo[1] + 0.03 * width
    ax.plot([x1 - length, x1], [y, y], color="0.15", lw=3, solid_capstyle="butt", zorder=7)
    ax.text(x1 - 0.5 * length, y + 0.01 * width, f"{length * 100:g} cm", ha="center", va="bottom", fontsize=10,
            color="0.15", zorder=7)


def _legend(fig, scene: Scene, has_object: bool, has_table: bool) -> None:
    """The key right of the picture: the bands present (with counts), the line styles, the points."""
    from matplotlib.lines import Line2D

    handles = []
    bands = scene.bands
    for i, (low, name, rgb) in enumerate(BANDS):
        if name in bands:
            bound = f"> {low:.2f}" if np.isfinite(low) else f"\N{LESS-THAN OR EQUAL TO} {BANDS[i - 1][0]:.2f}"
            label = f"{name}: score {bound} ({bands.count(name)})"
            handles.append(Line2D([], [], color=rgb, lw=LINE_PT[0], label=label))
    n = len(bands)
    if n:
        handles.append(Line2D([], [], color="0.3", lw=LINE_PT[0], label="rank 1: thick, solid"))
    if n > 1:
        handles.append(Line2D([], [], color="0.3", lw=LINE_PT[1], alpha=OTHER_ALPHA, label=f"ranks 2-{n}: thin"))
    if n and has_object:
        handles.append(Line2D([], [], color="0.3", lw=HIDDEN_WIDTH * LINE_PT[0], alpha=HIDDEN_ALPHA, ls=HIDDEN_DASHES,
                              label="dashed: behind the points"))
    if has_object:
        swatch = height_colors(np.linspace(0, 1, 5))[3] if scene.colors is None else "0.4"
        label = "object" + (", by height" if scene.colors is None else "")
        handles.append(Line2D([], [], ls="none", marker="o", ms=8, mfc=swatch, mec="none", label=label))
    if has_table:
        handles.append(Line2D([], [], ls="none", marker="o", ms=5, mfc=TABLE_GREY, mec="none", label="table"))
    if handles:
        fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(PICTURE[2], PICTURE[1] + PICTURE[3] - 0.02),
                   frameon=False, fontsize=10.5, handlelength=2.6, labelspacing=0.9)
