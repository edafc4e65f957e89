"""Outcomes of executed grasps by how far the object's centre lies along the closing axis.

    python benchmarks/slip_levers.py RUN [RUN ...] [--objects DIR]

RUN is the output folder of `normalgrasp sim --mode partial|complete|multiview` (its
results.json). For the first executed grasp of every trial, gravity's torque about the grasp
centre is split in two: about the closing axis (the twist that ``holding`` weighs: the pads'
torsional friction resists it) and about the level axis across it (the object hangs beyond one
pad: only a couple of the two pads' vertical friction forces, ``contact width`` apart, and
their pressure across the patches resist it). The second's lever is printed against the
outcome, alone and over the contact width. The object's centre is its scanned mesh's
bounding-box centre (as the simulation's `centre_world`), in the trial's settled pose.
Reads the shared YCB meshes (default ../shared/data/ycb); needs the `sim` extra (trimesh).
"""

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

UP_WORLD = np.array([0.0, 0.0, 1.0])  # the benchmark's table is level at z = 0


def levers(grasp2world: np.ndarray, centre_world: np.ndarray):
    """(twist, across) levers (m) of gravity about the grasp centre: about its closing axis and
    about the level axis across it."""
    arm = np.cross(centre_world - grasp2world[:3, 3], UP_WORLD)  # torque per unit weight, N m / N
    twist = abs(arm @ grasp2world[:3, 0])
    return twist, float(np.sqrt(max(0.0, arm @ arm - twist ** 2)))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="output folders of normalgrasp sim (results.json)")
    parser.add_argument("--objects", default=str(Path(__file__).resolve().parents[1].parent / "shared/data/ycb"))
    args = parser.parse_args(argv)
    import trimesh

    bounds, rows = {}, []
    for run in args.runs:
        path = Path(run) / "results.json"
        try:
            results = json.loads(path.read_text())
            trials = results["trials"]
        except (OSError, ValueError, KeyError) as exc:
            sys.exit(f"{path}: not a results.json of normalgrasp sim ({exc})")
        for t in trials:
            if not t.get("attempts"):
                continue
            name = t["object"]
            if name not in bounds:
                mesh = Path(args.objects) / name / "nontextured.ply"
                if not mesh.is_file():
                    sys.exit(f"{mesh}: not found; pass --objects DIR")
                bounds[name] = trimesh.load(mesh, process=False).bounds
            object2world = np.asarray(t["object2world"], float)
            centre = object2world[:3, :3] @ bounds[name].mean(axis=0) + object2world[:3, 3]
            first = t["attempts"][0]
            _, across = levers(np.asarray(first["grasp2world"], float), centre)
            rows.append((name, first["reason"] or "lift", across, across / max(first["width"], 1e-6)))

    def show(label, selected):
        outcomes = Counter(r[1] for r in selected)
        failed = Counter(r[0] for r in selected if r[1] != "lift")
        print(f"{label:24s} {len(selected):4d} grasps, {outcomes.get('lift', 0):4d} lift; "
              f"{dict(outcomes.most_common())}; failing: {dict(failed.most_common(4))}")

    print("lever across the closing axis, mm")
    for lo, hi in ((0, 10), (10, 20), (20, 40), (40, 80), (80, 1e9)):
        show(f"  {lo}-{hi if hi < 1e9 else ''}", [r for r in rows if lo <= 1000 * r[2] < hi])
    print("the same lever over the contact width")
    for lo, hi in ((0, 1), (1, 3), (3, 1e9)):
        show(f"  {lo}-{hi if hi < 1e9 else ''}", [r for r in rows if lo <= r[3] < hi])
    lifts = Counter(r[0] for r in rows if r[3] >= 1 and r[1] == "lift")
    print(f"lifts with the lever over the width >= 1: {dict(lifts.most_common())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
