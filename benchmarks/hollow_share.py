"""How much of each object's single view faces its own vertical axis: the inside of a wall.

    python benchmarks/hollow_share.py [--objects ../shared/data/ycb] [--trials 4] [--real ../shared/data/real]

Completion takes an object for one seen from inside (a cup, a mug, a bowl) where at least
``completion.HOLLOW_SHARE`` (5 %) of its seen points face its axis (:func:`normalgrasp.completion.faces_axis`:
steeper than 45 degrees, their level part within 60 degrees of the direction to the axis); fewer
are noisy normals. Prints that share for every object of the real captures `benchmarks/bench_detect.py`
uses and of the benchmark's partial views (seed 0, trials 0..N-1, the scenes of `normalgrasp sim`).
"""

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CAPTURES = ("gpd/table_mug.pcd", "pcl/table_scene_mug_stereo_textured.pcd", "pcl/milk_cartoon_all_small_clorox.pcd",
            "6dof_graspnet/blue_mug.npy", "6dof_graspnet/cheezit.npy", "6dof_graspnet/mustard.npy",
            "6dof_graspnet/sugar.npy")


def shares(detect_call) -> list:
    """The share of seen points facing the axis, per object completion saw, in one detection."""
    from normalgrasp import completion

    seen, original = [], completion.faces_axis

    def recording(points_world, normals_world, axis_world, up):
        out = original(points_world, normals_world, axis_world, up)
        seen.append(float(out.mean()) if len(out) else 0.0)
        return out

    completion.faces_axis = recording
    try:
        detect_call()
    finally:
        completion.faces_axis = original
    return seen


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", default=str(ROOT.parent / "shared/data/ycb"))
    parser.add_argument("--real", default=str(ROOT.parent / "shared/data/real"))
    parser.add_argument("--trials", type=int, default=4)
    args = parser.parse_args(argv)
    from normalgrasp import detect
    from normalgrasp.config import load_config
    from normalgrasp.errors import NormalGraspError
    from normalgrasp.io import load_cloud
    from normalgrasp.sim.benchmark import load_assets
    from normalgrasp.sim.params import SimParams
    from normalgrasp.sim.scene import list_objects
    from normalgrasp.sim.sensor import SensorParams
    from normalgrasp.sim.trial import detector_config, place_and_sense

    try:
        for name in CAPTURES:
            path = Path(args.real) / name
            if path.exists():
                found = shares(lambda: detect(load_cloud(path)))
                print(f"{name}: " + " ".join(f"{100 * s:.1f}%" for s in found))
        params = SimParams(collision_parts="coacd")  # parts that keep the bowl's and the plate's walls
        config = detector_config("partial", load_config(None))
        for index, folder in enumerate(list_objects(args.objects)):
            asset = load_assets(args.objects, [folder.name], params=params)[0]
            row = []
            for t in range(args.trials):
                _, _, _, cloud, _ = place_and_sense(asset, np.random.SeedSequence([0, index, t]), "partial", config,
                                                    params, SensorParams())
                found = shares(lambda: detect(cloud.points_camera, config=config, camera2world=cloud.camera2world))
                row.append(max(found, default=0.0))
            print(f"{folder.name}: " + " ".join(f"{100 * s:.1f}%" for s in row))
    except NormalGraspError as exc:
        sys.exit(f"hollow_share: {exc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
