"""How far the real object reaches past a single view's guessed far contact.

    python benchmarks/far_side_error.py [--gripper thesis] [--trials 10] [--json out.json]

For every partial-mode trial of the benchmark (seed 0, the same scenes as `normalgrasp sim`),
detect on the sensed view and take the top grasp. Over the far pad's footprint and the last 4 cm
of its approach, cast rays along the closing axis at the object's collision parts: ``far_err`` is
how far the object reaches beyond the grasp's far contact (the pad plans to stop there), and
``clearance`` how far the open pad stays outside it (negative: the pad meets the object on its
way in). Prints the spread of ``far_err`` for grasps whose far contact is guessed by completion
and for seen ones. Grasps on the bowl, mug and plate are left out: a ray from outside does not
measure a rim pinch.
"""

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

CONCAVE = ("024_bowl", "025_mug", "029_plate")


def one(job):
    import open3d as o3d

    from normalgrasp.config import load_config
    from normalgrasp.pipeline import detect
    from normalgrasp.sim.benchmark import load_assets
    from normalgrasp.sim.params import SimParams
    from normalgrasp.sim.scene import seen_surface
    from normalgrasp.sim.sensor import SensorParams, mesh_scene
    from normalgrasp.sim.trial import detector_config, place_and_sense

    objects, name, index, trial, gripper = job
    asset = load_assets(objects, [name])[0]
    config = detector_config("partial", load_config(None, gripper=gripper))
    _, object2world, _, cloud, _ = place_and_sense(asset, np.random.SeedSequence([0, index, trial]), "partial", config,
                                                   SimParams(), SensorParams())
    result = detect(cloud.points_camera, config=config, camera2world=cloud.camera2world)
    if not len(result):
        return None
    g = config.gripper
    pose, width, opening = result.grasps2world[0], float(result.widths[0]), float(result.openings[0])
    parts = mesh_scene([seen_surface(asset)], object2world[None])
    centre, x, y, z = pose[:3, 3], pose[:3, 0], pose[:3, 1], pose[:3, 2]
    rays = [np.r_[centre + dz * z + dy * y + 0.2 * x, -x]
            for dz in np.linspace(-0.04 - 0.5 * g.pad_height, 0.5 * g.pad_height, 12)
            for dy in np.linspace(-0.5 * g.pad_width, 0.5 * g.pad_width, 3)]
    hits = parts.cast_rays(o3d.core.Tensor(np.array(rays, dtype=np.float32)))["t_hit"].numpy()
    hits = hits[np.isfinite(hits)]
    if not len(hits):
        return None
    reach = float(0.2 - hits.min())  # the object's farthest point along +x in the pad's path
    return {"object": name, "trial": trial, "guessed": bool(result.guessed_contacts[0]),
            "far_err": reach - 0.5 * width, "clearance": 0.5 * opening - reach, "room": 0.5 * (opening - width)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default="../shared/data/ycb")
    parser.add_argument("--gripper", default=None)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--json", help="write every grasp's figures here")
    args = parser.parse_args(argv)
    from normalgrasp.sim.scene import list_objects

    names = [p.name for p in list_objects(args.objects)]
    jobs = [(args.objects, n, i, t, args.gripper) for i, n in enumerate(names) for t in range(args.trials)]
    with ProcessPoolExecutor(2) as pool:
        rows = [r for r in pool.map(one, jobs) if r is not None]
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    print("| far contact | grasps | far_err median mm | p75 | p90 | pad meets the object on the way in |")
    print("|---|---|---|---|---|---|")
    for label, guessed in (("guessed", True), ("seen", False)):
        sel = [r for r in rows if r["guessed"] is guessed and r["object"] not in CONCAVE]
        if not sel:
            continue
        err = 1000 * np.array([r["far_err"] for r in sel])
        hit = sum(r["clearance"] < 0 for r in sel)
        print(f"| {label} | {len(sel)} | {np.median(err):.1f} | {np.percentile(err, 75):.1f} | "
              f"{np.percentile(err, 90):.1f} | {hit} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
