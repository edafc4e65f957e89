"""Views of a detection: a self-contained interactive HTML page and a still PNG.

>>> from normalgrasp.viz import render
>>> render(result, cloud, html="view.html", png="view.png")   # doctest: +SKIP

Importing this package loads NumPy only; matplotlib loads when a PNG is drawn.
"""

from __future__ import annotations

from .html import write_html
from .png import write_png
from .scene import Scene, load_grasps_json, scene_from_dict, scene_from_result

__all__ = ["render", "Scene", "scene_from_result", "scene_from_dict", "load_grasps_json", "write_html", "write_png"]


def render(result, cloud=None, html=None, png=None) -> None:
    """Write views of ``result`` (a ``GraspResult``) drawn over ``cloud`` (a ``Cloud`` in the same
    world frame, optional): an interactive page to ``html`` and/or a still image to ``png``
    (paths, or None to skip)."""
    scene = scene_from_result(result, cloud)
    if html is not None:
        write_html(scene, html)
    if png is not None:
        write_png(scene, png)
