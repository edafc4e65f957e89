"""How high above the table the executed top grasps planned their fingers, and what became of them.

    python benchmarks/tip_heights.py RESULTS_DIR [RESULTS_DIR ...]

Each RESULTS_DIR is a `normalgrasp sim` output of a single-object mode (its results.json). For
every trial's first executed grasp, the lowest corner of either finger's box (the hand without
clearance margins, at the grasp's `opening`, as planned: `grasp2world`) above the table (the
simulator's plane z = 0), binned; per bin, how many grasps, how many touched the table before
closing (the strict contact rule's "hits the table"), how many lifted. The gripper is the run's
(`meta.detector.gripper`). Under `--pose-noise MM DEG` this is where an arm's error along the
approach puts the fingertips on the table (docs/method.md departure 35).
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from normalgrasp.collision import CollisionParams, lowest_corners
from normalgrasp.errors import ConfigError
from normalgrasp.gripper import Hand, gripper_from_dict
from normalgrasp.preprocess import Plane

BINS_MM = (0.0, 3.5, 4.5, 5.5, 7.5, 10.0, np.inf)
TABLE = Plane(np.array([0.0, 0.0, 1.0]), 0.0)  # the simulator's table top


def lowest_finger_corner(grasp2world: np.ndarray, gripper, opening: float) -> float:
    """Height (m) above z = 0 of the lowest corner of the two finger boxes at ``opening``."""
    centres, halves = Hand(gripper).open(np.array([opening]), CollisionParams())
    return float(lowest_corners(grasp2world[None], centres, halves, TABLE)[0, 1:].min())  # boxes: palm, fingers


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", nargs="+", type=Path)
    args = parser.parse_args(argv)
    for path in args.results:
        file = path / "results.json" if path.is_dir() else path
        try:
            run = json.loads(file.read_text())
            gripper = gripper_from_dict(run["meta"]["detector"]["gripper"], f"{file}: meta.detector.gripper")
            trials = run["trials"]
        except (OSError, ValueError, KeyError, TypeError, ConfigError) as exc:
            print(f"tip_heights: {file}: not a single-object results.json ({exc})", file=sys.stderr)
            return 2
        rows = []
        for trial in trials:
            if not trial.get("attempts"):
                continue
            first = trial["attempts"][0]
            height = lowest_finger_corner(np.array(first["grasp2world"]), gripper, first["opening"])
            rows.append((1000 * height, "hits the table" in (first.get("detail") or ""), bool(first["success"])))
        table = np.array(rows, dtype=float).reshape(-1, 3)
        print(f"{file} ({gripper.name}, {len(table)} executed top grasps)")
        print("| lowest finger corner above the table, mm | grasps | touched the table | lifted |")
        print("|---|---|---|---|")
        for lo, hi in zip(BINS_MM[:-1], BINS_MM[1:]):
            inside = (table[:, 0] >= lo) & (table[:, 0] < hi)
            label = f"{lo:g}-{hi:g}" if np.isfinite(hi) else f">= {lo:g}"
            print(f"| {label} | {int(inside.sum())} | {int(table[inside, 1].sum())} | {int(table[inside, 2].sum())} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
