"""How often the segmentation stage splits a single object: simulated single-object YCB views.

    python benchmarks/segmentation_check.py [--trials 3]

For each of the shared YCB objects, ``--trials`` random placements are sensed as in the
benchmark's partial mode and detected with the default configuration; prints the DBSCAN
clusters and the objects after segmentation per view, with the points above the table that no
object kept (``+N``: background, e.g. a part whose seen points do not reach within
``preprocess.max_base_height`` of the table and touch no object), and how many views were
split, by DBSCAN or by segmentation; then the same for the real captures in
``../shared/data/real``. ``--objects DIR`` takes another folder of objects
(``benchmarks/make_unseen_objects.py``). Needs the ``sim`` extra and ``../shared/data``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from normalgrasp import detect, load_cloud
from normalgrasp.config import DetectorConfig
from normalgrasp.errors import NormalGraspError
from normalgrasp.io import make_cloud
from normalgrasp.sim.params import SimParams
from normalgrasp.sim.scene import list_objects, load_object, read_masses
from normalgrasp.sim.sensor import SensorParams
from normalgrasp.sim.trial import place_and_sense

YCB = Path(__file__).resolve().parents[2] / "shared" / "data" / "ycb"
REAL = YCB.parent / "real"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--objects", default=str(YCB))
    args = ap.parse_args(argv)
    config = DetectorConfig()
    masses = read_masses(args.objects)
    views = split = apart = 0
    for index, folder in enumerate(list_objects(args.objects)):
        obj = load_object(folder, SimParams(), masses)
        row = []
        for trial in range(args.trials):
            seed = np.random.SeedSequence([0, index, trial])
            _, _, camera2world, cloud, _ = place_and_sense(obj, seed, "partial", config, SimParams(), SensorParams())
            result = detect(make_cloud(cloud.points_camera, camera2world=camera2world), config=config)
            seg = next(s for s in result.report if s["stage"] == "segmentation")
            pre = next(s for s in result.report if s["stage"] == "preprocess")
            background = pre["above_table"] - pre["outliers"] - pre["object_points"]
            row.append(f"{seg['clusters']}->{seg['objects']}" + (f"+{background}" if background else ""))
            views += 1
            split += seg["objects"] > seg["clusters"]
            apart += seg["clusters"] > 1
        print(f"{obj.name:<22} clusters->objects: {' '.join(row)}", flush=True)
    print(f"{split} of {views} single-object views split by segmentation, {apart} into several DBSCAN clusters")
    for path in sorted(p for p in REAL.rglob("*") if p.suffix in (".pcd", ".npy")):
        try:
            result = detect(load_cloud(path), config=config)
        except NormalGraspError as exc:
            print(f"{path.relative_to(REAL)}: {exc}")
            continue
        seg = next((s for s in result.report if s["stage"] == "segmentation"), None)
        if seg is not None:
            print(f"{str(path.relative_to(REAL)):<45} clusters->objects: {seg['clusters']}->{seg['objects']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
