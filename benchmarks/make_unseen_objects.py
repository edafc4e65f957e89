"""Objects outside the shared YCB set, for `normalgrasp sim --objects DIR`: tools and handled
objects (issue 12, item 6) built from boxes and cylinders, in the shared set's folder layout.

    python benchmarks/make_unseen_objects.py /tmp/unseen
    normalgrasp sim --objects /tmp/unseen --mode partial --trials 10 --seed 0 --gripper thesis -o results/unseen

Each object is a few convex primitives. ``textured_vhacd.obj`` holds each primitive as one
``o`` part, so the collision parts are the shapes themselves (no V-HACD thickening), and
``nontextured.ply`` is their union as one mesh (the stable poses are its hull's). Sizes and
masses are those of everyday objects of the kind, rounded; the mass is spread evenly over the
parts' volume (MuJoCo's inertia is scaled to it), so a hammer's centre of mass lies nearer its
middle than a steel head would put it. Nothing here was tuned to the detector: the list was
written before any object was simulated. ``MANIFEST.csv`` gives ``name, mass_kg_approx``.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np


def _box(extents, centre):
    import trimesh

    return trimesh.creation.box(extents=extents, transform=_at(centre))


def _cyl(radius, length, centre, axis="z"):
    """A 24-sided cylinder of ``radius`` and ``length`` m along ``axis`` about ``centre``."""
    import trimesh

    T = _at(centre)
    if axis == "x":
        T[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]
    elif axis == "y":
        T[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    return trimesh.creation.cylinder(radius=radius, height=length, sections=24, transform=T)


def _at(centre):
    T = np.eye(4)
    T[:3, 3] = centre
    return T


def objects() -> dict:
    """``name -> (mass kg, [convex trimesh parts])``, object frame, metres."""
    return {
        # a 16 oz claw hammer: a 28 mm handle, 260 mm long, and a 110 mm head across its end
        "hammer": (0.57, [_cyl(0.014, 0.26, (0.13, 0, 0), "x"), _box((0.026, 0.11, 0.03), (0.273, 0, 0))]),
        # a screwdriver: a 32 mm handle, 100 mm long, and a 6 mm shaft of 120 mm
        "screwdriver": (0.12, [_cyl(0.016, 0.10, (0.05, 0, 0), "x"), _cyl(0.003, 0.12, (0.16, 0, 0), "x")]),
        # a wooden mallet: a 24 mm handle, 250 mm long, into a 70 mm head 120 mm long
        "mallet": (0.45, [_cyl(0.012, 0.25, (0.125, 0, 0), "x"), _cyl(0.035, 0.12, (0.285, 0, 0), "y")]),
        # a jug too wide for the hand (110 mm), with a loop handle 25 mm wide on its side
        "jug": (0.60, [_cyl(0.055, 0.20, (0, 0, 0.10)),
                       _box((0.018, 0.025, 0.12), (0.084, 0, 0.10)),
                       _box((0.035, 0.025, 0.018), (0.0625, 0, 0.151)),
                       _box((0.035, 0.025, 0.018), (0.0625, 0, 0.049))]),
        # an open-end wrench lying flat: a 22 x 8 mm bar, 200 mm long, 40 mm heads 10 mm thick
        "wrench": (0.20, [_box((0.20, 0.022, 0.008), (0, 0, 0)),
                          _cyl(0.02, 0.01, (-0.10, 0, 0)), _cyl(0.02, 0.01, (0.10, 0, 0))]),
        # a 1.5 kg dumbbell: a 26 mm bar, 160 mm long, and two 90 mm plates 35 mm thick
        "dumbbell": (1.5, [_cyl(0.013, 0.16, (0, 0, 0), "x"),
                           _cyl(0.045, 0.035, (-0.06, 0, 0), "x"), _cyl(0.045, 0.035, (0.06, 0, 0), "x")]),
        # a full 0.5 l bottle: a 66 mm body 180 mm tall, a shoulder and a 28 mm neck
        "bottle": (0.55, [_cyl(0.033, 0.18, (0, 0, 0.09)), _cyl(0.022, 0.03, (0, 0, 0.195)),
                          _cyl(0.014, 0.05, (0, 0, 0.235))]),
        # a kitchen spatula: a 20 x 8 mm handle, 180 mm long, and a 3 mm blade 80 x 60 mm
        "spatula": (0.08, [_box((0.18, 0.02, 0.008), (0, 0, 0)), _box((0.08, 0.06, 0.003), (0.13, 0, -0.0025))]),
        # a wooden L: two 40 x 40 mm beams, 120 and 80 mm long
        "angle_block": (0.35, [_box((0.12, 0.04, 0.04), (0, 0, 0)), _box((0.04, 0.08, 0.04), (0.04, 0.06, 0))]),
        # a flashlight: a 40 mm head, 50 mm long, on a 26 mm body 150 mm long
        "flashlight": (0.25, [_cyl(0.013, 0.15, (0.075, 0, 0), "x"), _cyl(0.02, 0.05, (0.175, 0, 0), "x")]),
    }


def write(out: Path) -> list:
    """Write every object's folder and ``MANIFEST.csv`` under ``out``; returns the names."""
    import trimesh

    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, (mass, parts) in objects().items():
        folder = out / name
        folder.mkdir(exist_ok=True)
        trimesh.util.concatenate(parts).export(folder / "nontextured.ply")
        lines = []
        offset = 1
        for i, part in enumerate(parts):
            lines.append(f"o convex_{i}")
            lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in part.vertices]
            lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in part.faces]
            offset += len(part.vertices)
        (folder / "textured_vhacd.obj").write_text("\n".join(lines) + "\n")
        rows.append({"name": name, "mass_kg_approx": f"{mass:.3f}"})
    with (out / "MANIFEST.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["name", "mass_kg_approx"])
        writer.writeheader()
        writer.writerows(rows)
    return [r["name"] for r in rows]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="folder to write the objects into (created)")
    args = parser.parse_args(argv)
    try:
        names = write(args.out)
    except ImportError:
        sys.exit("error: trimesh is missing: pip install 'normalgrasp[sim]'")
    print(f"{len(names)} objects in {args.out}: {', '.join(names)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
