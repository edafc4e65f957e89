"""Is a failure the detector's or the simulation's? Execute the detector's top grasp on one
object's complete-cloud trials at several finger force limits.

    python benchmarks/grip_force_check.py 040_large_marker --trials 3 --forces 70 20

A grasp that lifts the object at 20 N but is an empty close at 70 N is a grasp of the right
place and width that the simulation spoils: the stiff soft contacts squeeze a light object
out from between the pads. Prints one line per trial and force.
"""

import argparse
import sys

import numpy as np

from normalgrasp.config import load_config
from normalgrasp.pipeline import detect
from normalgrasp.sim.benchmark import load_assets
from normalgrasp.sim.params import SimParams
from normalgrasp.sim.scene import list_objects
from normalgrasp.sim.sensor import SensorParams
from normalgrasp.sim.trial import detector_config, execute, place_and_sense


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("object", help="object folder name, e.g. 040_large_marker")
    parser.add_argument("--objects", default="../shared/data/ycb")
    parser.add_argument("--mode", default="complete", choices=("partial", "complete"))
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--forces", type=float, nargs="+", default=[70.0, 20.0], help="finger force limits, N")
    parser.add_argument("--gripper", default=None)
    args = parser.parse_args(argv)
    names = [p.name for p in list_objects(args.objects)]
    if args.object not in names:
        sys.exit(f"object '{args.object}' is not in {args.objects}")
    asset = load_assets(args.objects, [args.object])[0]
    index = names.index(args.object)  # the benchmark's object index: the same scenes as `normalgrasp sim`
    config = detector_config(args.mode, load_config(None, gripper=args.gripper))
    for t in range(args.trials):
        for force in args.forces:
            params = SimParams(finger_force=force)
            scene, _, _, cloud, _ = place_and_sense(asset, np.random.SeedSequence([0, index, t]), args.mode, config,
                                                    params, SensorParams())
            result = detect(cloud.points_camera, cloud.normals_camera, config=config, camera2world=cloud.camera2world,
                            viewpoint_world=cloud.camera2world[:3, 3] if cloud.normals_camera is None else None)
            if not len(result):
                print(f"trial {t} {force:5.1f} N: no grasp ({result.reason})")
                continue
            out = execute(scene, result.grasps2world[0], float(result.openings[0]))
            print(f"trial {t} {force:5.1f} N: {'lifted' if out.success else out.reason}, closed at "
                  f"{1000 * out.opening:.1f} mm, lift {1000 * out.lift:.0f} mm (width {1000 * result.widths[0]:.1f} mm)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
