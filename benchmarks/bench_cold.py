"""Cold processes: what a new user waits for, as whole processes, against importing the libraries.

    python benchmarks/bench_cold.py                    # the GPD mug capture, 3 runs of each warm figure
    python benchmarks/bench_cold.py --cloud scene.pcd --repeat 5

Each figure is the wall time of a fresh ``python`` process, with numba's cache in a new empty
folder (``NUMBA_CACHE_DIR``), as on a fresh install:

* ``import``: ``python -c "import numpy, scipy, open3d"``, the yardstick (median of ``--repeat``);
* ``first detect, empty cache``: ``normalgrasp detect`` compiling every kernel it runs (one run);
* ``later detect``: ``normalgrasp detect`` again, the kernels loaded from that cache (median);
* ``warmup, empty cache``: ``normalgrasp warmup`` (what ``scripts/setup.sh`` runs) in another new
  cache folder, then ``first detect after warmup`` in it (median).

The load average before and after is printed: on a shared machine every figure grows with it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import normalgrasp

SRC = Path(normalgrasp.__file__).resolve().parents[1]


def wall(command, cache: str) -> float:
    env = {**os.environ, "PYTHONPATH": str(SRC), "NUMBA_CACHE_DIR": cache}
    t0 = time.perf_counter()
    run = subprocess.run(command, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if run.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({run.returncode}): {run.stderr.strip()[-500:]}")
    return seconds


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cloud", type=Path,
                   default=Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "gpd" / "table_mug.pcd")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    if not args.cloud.is_file():
        raise SystemExit(f"cloud '{args.cloud}' not found (give --cloud)")
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())} ({os.cpu_count()} cores)")
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "grasps.json")
        detect = [py, "-m", "normalgrasp", "detect", str(args.cloud), "-o", out, "--quiet"]
        cold, warmed = str(Path(tmp) / "cache-detect"), str(Path(tmp) / "cache-warmup")
        imports = float(np.median([wall([py, "-c", "import numpy, scipy, open3d"], cold) for _ in range(args.repeat)]))
        figures = {"import numpy, scipy, open3d": imports}
        figures["first detect, empty cache"] = wall(detect, cold)
        figures["later detect"] = float(np.median([wall(detect, cold) for _ in range(args.repeat)]))
        figures["warmup, empty cache"] = wall([py, "-m", "normalgrasp", "warmup", "--quiet"], warmed)
        figures["first detect after warmup"] = float(np.median([wall(detect, warmed) for _ in range(args.repeat)]))
    for name, seconds in figures.items():
        print(f"{name:<30} {seconds:7.2f} s  {seconds / imports:5.1f}x the import")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
