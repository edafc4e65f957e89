"""Diagonal pinches in the top k of a low box: the default pool against a larger one.

    python benchmarks/low_box_pool.py              # this tree
    PYTHONPATH=OTHER/src python benchmarks/low_box_pool.py   # another tree

The 50 x 50 x 12 mm box of `tests/test_quality.py`, seen from (-0.35, -0.2, 0.55) m, grasped
from above (within 20 degrees of straight down), with and without the guessed sides. For the
default detector and for one whose pool is larger (every candidate checked for collision, 200
robustness candidates, no spreading, top 30), prints each returned grasp's width (mm) and score:
a width more than 6 mm from 50 closes diagonally across two corners (docs/method.md, Known
limits: a pad across a corner averages two faces).
"""

import numpy as np

from normalgrasp import detect, scenes
from normalgrasp.config import DetectorConfig

SIZE = (0.05, 0.05, 0.012)


def view():
    import open3d as o3d

    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.01).translate((-0.4, -0.4, -0.01))
    camera2world = scenes.look_at((-0.35, -0.2, 0.55), [0, 0, 0.05])
    points = scenes.render_depth([scenes.box_mesh(SIZE), table], camera2world, noise_at_1m=0.001, rng=0)
    return points, camera2world


def main() -> int:
    points, camera2world = view()
    for walls in (False, True):
        for pool in ("default", "large"):
            cone = {"approach_axis": (0.0, 0.0, -1.0), "approach_cone": 0.35, "exhaustive": pool == "large"}
            extra = {"robustness": {"candidates": 200}, "ranking": {"top_k": 30, "spread_radius": 0.0}} if pool == "large" else {}
            config = DetectorConfig().replace(collision=cone, completion={"edge_pixels": 0.0, "walls": walls}, **extra)
            result = detect(points, camera2world=camera2world, config=config)
            diagonal = np.abs(result.widths - SIZE[0]) >= 0.006
            grasps = ", ".join(f"{1000 * w:.1f}{'*' if d else ''} ({s:.3f})"
                               for w, s, d in zip(result.widths, result.scores, diagonal))
            print(f"guessed sides {'on ' if walls else 'off'}, {pool} pool: {len(result)} grasps, {diagonal.sum()} diagonal (*): "
                  f"{grasps}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
