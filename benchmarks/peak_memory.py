"""Peak memory of ``normalgrasp detect`` against the cloud size: the figures behind
``normalgrasp.untrusted.MEMORY_BASE`` and ``MEMORY_PER_POINT`` (the memory bound of README).

    python benchmarks/peak_memory.py 1e6 5e6 2e7        # clouds of 1, 5 and 20 million points

Each cloud is normalgrasp's synthetic tabletop (``scenes.tabletop``, ~240k points) repeated with
0.5 mm of jitter up to the size asked, saved as float32 .npy in a temporary folder (20 million
points: 240 MB), and detected on by ``python -m normalgrasp detect`` in a child process, whose
peak resident memory (``getrusage``) is printed beside the model's estimate.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from normalgrasp import scenes
from normalgrasp.untrusted import memory_needed


def dense_tabletop(n: int, folder: Path) -> tuple[Path, Path]:
    points, camera2world = scenes.tabletop(seed=0)
    rng = np.random.default_rng(0)
    copies = [points + rng.normal(0, 0.0005, points.shape) for _ in range(-(-n // len(points)))]
    cloud, pose = folder / f"tabletop_{n}.npy", folder / "camera2world.txt"
    np.save(cloud, np.concatenate(copies)[:n].astype(np.float32))
    np.savetxt(pose, camera2world)
    return cloud, pose


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sizes", nargs="+", type=float, help="cloud sizes, points")
    args = parser.parse_args(argv)
    print("| points | peak RSS | estimate (0.3 GB + 160 B a point) | wall | grasps |\n|---|---|---|---|---|")
    for size in map(int, args.sizes):
        with tempfile.TemporaryDirectory(prefix="ng-memory-") as tmp:
            cloud, pose = dense_tabletop(size, Path(tmp))
            before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
            start = time.perf_counter()
            proc = subprocess.run([sys.executable, "-m", "normalgrasp", "detect", str(cloud), "--camera-pose", str(pose),
                                   "-o", str(Path(tmp) / "g.json"), "--max-points", str(max(size, 1)), "--quiet"],
                                  capture_output=True, text=True)
            seconds = time.perf_counter() - start
            peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB, the largest child so far
            if peak <= before and before:
                print(f"(the {size}-point run peaked below an earlier one; run sizes in increasing order)", file=sys.stderr)
            grasps = proc.stderr.strip() or "ok"
            print(f"| {size:,} | {peak * 1024 / 1e9:.2f} GB | {memory_needed(size) / 1e9:.2f} GB | {seconds:.0f} s | "
                  f"{grasps if proc.returncode else 'found'} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
