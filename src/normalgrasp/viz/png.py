"""A still PNG of a :class:`~.scene.Scene`, rendered without a display (matplotlib Agg).

The camera looks at the grasps from the sensor's side, in the view frame of
:func:`~.scene.world2view` (z up along the table normal). Points within the framed volume
are drawn, then the grippers as shaded boxes coloured by their band, far ones first.
"""

from __future__ import annotations

import io

import numpy as np

from ..errors import InputError, require
from ..io import write_atomic
from ..ranking import BANDS
from .scene import (BOX_FACES, BOX_NAMES, Scene, box_corners, height_colors, point_spacing, subsample, view_direction,
                    world2view)

MAX_POINTS = 40_000
POINT_SLABS = 12
BOX_ALPHA = {"palm": 0.25}  # the palms of several grasps would hide the object
FRAME_MARGIN = 1.6
MIN_HALF_EXTENT_M = 0.06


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
    from matplotlib.patches import Patch
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    dpi = 100
    fig = Figure(figsize=(size_px[0] / dpi, size_px[1] / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 0.94), projection="3d")
    to_view = world2view(scene)
    R, t = to_view[:3, :3], to_view[:3, 3]
    azimuth, elevation = view_direction(scene, to_view)
    eye_side = _unit([np.cos(np.radians(elevation)) * np.cos(np.radians(azimuth)),
                      np.cos(np.radians(elevation)) * np.sin(np.radians(azimuth)), np.sin(np.radians(elevation))])
    light = _unit(eye_side + np.array([0.0, 0.0, 0.6]))

    corners = box_corners(scene.gripper, scene.grasps2world, scene.openings) @ R.T + t  # (k, 5, 8, 3)
    lo, hi = _frame(scene, corners, R, t)
    if scene.points_world is not None and len(scene.points_world):
        xyz = scene.points_world @ R.T + t
        inside = np.flatnonzero(np.all((xyz >= lo) & (xyz <= hi), axis=1))
        inside = inside[subsample(len(inside), max_points)]
        rgb = np.asarray(scene.colors)[inside] if scene.colors is not None else height_colors(xyz[inside, 2])
        if len(inside):
            _scatter_in_slabs(ax, xyz[inside], rgb, eye_side,
                              dot_px=np.clip(point_spacing(xyz[inside]) * 0.8 * size_px[0] / np.max(hi - lo), 1.5, 6.0),
                              dpi=dpi)

    for i in range(len(corners)):
        base = np.array(scene.band_colors[i])
        for name, box in zip(BOX_NAMES, corners[i]):
            faces, shades = _faces(box, light, eye_side, lo, hi)
            if not faces:
                continue
            colors = np.clip(base[None, :] * shades[:, None], 0, 1)
            ax.add_collection3d(Poly3DCollection(faces, facecolors=colors, edgecolors=(0.1, 0.1, 0.1, 0.5),
                                                 linewidths=0.4, alpha=BOX_ALPHA.get(name, 1.0)))

    ax.set_xlim(lo[0], hi[0]); ax.set_ylim(lo[1], hi[1]); ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)
    ax.view_init(elev=elevation, azim=azimuth)
    ax.set_axis_off()
    n = len(scene.scores)
    title = f"{scene.title}: {n} grasp{'s' if n != 1 else ''}" if n else f"{scene.title}: no grasp ({scene.reason})"
    fig.suptitle(title, fontsize=14, y=0.98)
    present = set(scene.bands)
    handles = [Patch(facecolor=rgb, edgecolor="0.2", label=f"{name} ({sum(b == name for b in scene.bands)})")
               for _, name, rgb in BANDS if name in present]
    if handles:
        fig.legend(handles=handles, loc="lower left", frameon=False, fontsize=11)
    fig.text(0.99, 0.01, f"frame: {(hi - lo)[0] * 100:.0f} x {(hi - lo)[1] * 100:.0f} x {(hi - lo)[2] * 100:.0f} cm",
             ha="right", va="bottom", fontsize=9, color="0.4")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, facecolor="white")
    return buf.getvalue()


def _scatter_in_slabs(ax, xyz_view: np.ndarray, rgb: np.ndarray, eye_side: np.ndarray, dot_px: float, dpi: int) -> None:
    """Scatter ``xyz_view (n, 3)`` (m) with colours ``rgb (n, 3)`` as dots ``dot_px`` wide, in
    depth slabs along ``eye_side`` (3,), so that matplotlib's per-collection depth sort can put
    grippers between them."""
    depth = xyz_view @ eye_side
    slab = np.digitize(depth, np.linspace(depth.min(), depth.max(), POINT_SLABS + 1)[1:-1])
    for s in range(POINT_SLABS):
        m = slab == s
        if m.any():
            ax.scatter(*xyz_view[m].T, c=rgb[m], s=(dot_px * 72 / dpi) ** 2, marker="o", linewidths=0, depthshade=False)


def _frame(scene: Scene, corners_view: np.ndarray, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper (3,) corners of the framed volume in the view frame, metres: the
    extent of the grippers' fingers and pads (else the cloud's 2-98 percentiles), with a
    margin, at least 12 cm wide. ``corners_view`` : (k, 5, 8, 3), :data:`BOX_NAMES` order."""
    if corners_view.size:
        pts = corners_view[:, 1:].reshape(-1, 3)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
    elif scene.points_world is not None and len(scene.points_world):
        lo, hi = np.percentile(scene.points_world @ R.T + t, [2, 98], axis=0)
    else:
        lo, hi = -np.full(3, MIN_HALF_EXTENT_M), np.full(3, MIN_HALF_EXTENT_M)
    centre = 0.5 * (lo + hi)
    half = np.maximum(0.5 * (hi - lo) * FRAME_MARGIN, MIN_HALF_EXTENT_M)
    return centre - half, centre + half


def _faces(corners: np.ndarray, light: np.ndarray, eye_side: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """The faces of a box ``corners (8, 3)`` that face ``eye_side`` (3,), clipped to the volume
    ``lo``-``hi`` ((3,) each, m), and their Lambert shades in [0.35, 1] under ``light`` (3,);
    all in the view frame. Returns (list of (m, 3) polygons, (f,) shades)."""
    faces, shades = [], []
    for face in BOX_FACES:
        quad = corners[list(face)]
        normal = _unit(np.cross(quad[1] - quad[0], quad[2] - quad[0]))
        if normal @ eye_side < -0.05:
            continue
        polygon = _clip(quad, lo, hi)
        if len(polygon) >= 3:
            faces.append(polygon)
            shades.append(0.35 + 0.65 * max(0.0, float(normal @ light)))
    return faces, np.array(shades)


def _clip(polygon: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A convex ``polygon (m, 3)`` cut to the box ``lo``-``hi`` (Sutherland-Hodgman), ``(m', 3)``."""
    for axis in range(3):
        for bound, sign in ((lo[axis], 1.0), (hi[axis], -1.0)):
            if len(polygon) == 0:
                return polygon
            inside = sign * (polygon[:, axis] - bound) >= 0
            out = []
            for i in range(len(polygon)):
                a, b = polygon[i], polygon[(i + 1) % len(polygon)]
                if inside[i]:
                    out.append(a)
                if inside[i] != inside[(i + 1) % len(polygon)]:
                    t = (bound - a[axis]) / (b[axis] - a[axis])
                    out.append(a + t * (b - a))
            polygon = np.array(out).reshape(-1, 3)
    return polygon


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)
