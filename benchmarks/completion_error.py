"""How far completion's guessed surface lies from the real object, per shared YCB object.

    python benchmarks/completion_error.py [--objects ../shared/data/ycb] [--trials 10]
                                          [--config FILE] [--gripper thesis]
                                          [--collision-parts vhacd|coacd] [--only OBJ,OBJ]

For the benchmark's partial-mode trials (seed 0, the same scenes as `normalgrasp sim`), detect
on the sensed view and measure every point completion added against the object's collision
parts (what the hand meets): its signed distance, negative inside the object (the real surface
lies beyond the guess: a far pad planned there meets it on the way in), positive outside (a
phantom: the grasp is planned wider than needed). Prints per object, over its trials, the
median of the trials' median distances and the shares of points more than 3 mm inside and
outside. ``--config`` compares settings, e.g. ``[completion] edge_pixels = 0`` (the default is 2).
"""

import argparse
import sys

import numpy as np

from normalgrasp.sim.params import COLLISION_PARTS


def trial_errors(objects, name, index, trial, config_file, gripper, collision_parts="vhacd"):
    """``(median mm, share > 3 mm inside, share > 3 mm outside)`` of one trial's added points, or None."""
    import open3d as o3d

    from normalgrasp import completion
    from normalgrasp.config import load_config
    from normalgrasp.pipeline import detect
    from normalgrasp.sim.benchmark import load_assets
    from normalgrasp.sim.params import SimParams
    from normalgrasp.sim.scene import seen_surface
    from normalgrasp.sim.sensor import SensorParams, mesh_scene
    from normalgrasp.sim.trial import detector_config, place_and_sense

    added = []
    original = completion.complete

    def recording(*args, **kwargs):
        out = original(*args, **kwargs)
        added.append(out[0])
        return out

    patched = [m for m in list(sys.modules.values())
               if getattr(m, "__name__", "").startswith("normalgrasp") and getattr(m, "complete", None) is original]
    params = SimParams(collision_parts=collision_parts)
    asset = load_assets(objects, [name], params=params)[0]
    config = detector_config("partial", load_config(config_file, gripper=gripper))
    _, object2world, _, cloud, _ = place_and_sense(asset, np.random.SeedSequence([0, index, trial]), "partial", config,
                                                   params, SensorParams())
    for m in patched:
        m.complete = recording
    try:
        detect(cloud.points_camera, config=config, camera2world=cloud.camera2world)
    finally:
        for m in patched:
            m.complete = original
    if not added or not len(added[0]):
        return None
    q_world = added[0]
    surface = seen_surface(asset)
    distance = mesh_scene([surface], object2world[None]).compute_distance(
        o3d.core.Tensor(q_world.astype(np.float32))).numpy()
    q_object = (q_world - object2world[:3, 3]) @ object2world[:3, :3]
    inside = np.zeros(len(q_world), bool)
    for normals, offsets in surface.metadata.get("hulls", ()):
        inside |= np.max(q_object @ normals.T - offsets, axis=1) < 0
    signed = np.where(inside, -distance, distance)
    return 1000 * np.median(signed), np.mean(signed < -0.003), np.mean(signed > 0.003)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default="../shared/data/ycb")
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--config", help="detector configuration TOML")
    parser.add_argument("--gripper", default="thesis")
    parser.add_argument("--collision-parts", default="vhacd", choices=COLLISION_PARTS,
                        help="the objects' collision parts, as `normalgrasp sim --collision-parts` (default vhacd)")
    parser.add_argument("--only", help="comma-separated object names (default: every object)")
    args = parser.parse_args(argv)
    from normalgrasp.sim.scene import list_objects

    names = [p.name for p in list_objects(args.objects)]
    wanted = set(args.only.split(",")) if args.only else set(names)
    print("| object | trials | median distance mm (- inside) | share > 3 mm inside | share > 3 mm outside |")
    print("|---|---|---|---|---|")
    for index, name in enumerate(names):
        if name not in wanted:
            continue
        rows = [r for t in range(args.trials)
                if (r := trial_errors(args.objects, name, index, t, args.config, args.gripper, args.collision_parts))
                is not None]
        if not rows:
            print(f"| {name} | 0 | | | |")
            continue
        a = np.median(np.array(rows), axis=0)
        print(f"| {name} | {len(rows)} | {a[0]:+.1f} | {a[1]:.2f} | {a[2]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
