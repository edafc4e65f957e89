"""Replay single-view benchmark trials and compare the top grasp with the real object.

    python benchmarks/replay_trial.py GRIPPER OBJECT TRIAL [TRIAL ...] [--mode partial|complete|multiview]
                                      [--config FILE.toml] [--objects DIR] [--collision-parts vhacd|coacd]

For each trial of `normalgrasp sim --mode MODE --seed 0` (the same scene, view and grasp; default partial),
prints the top grasp (score, contact width, commanded opening, guessed contacts, approach and
closing axes in the world frame, the centre's height above the table) and how far the real
object reaches along the closing axis inside the pads' slab (the points of its scanned mesh
within half a pad of the grasp centre across and along the approach), in the grasp frame, mm:
a far side reaching beyond half the opening is one the open finger meets on its way in.
With ``--execute``, also executes the grasp as the benchmark does and lists the hand's contacts
with the object after closing (which geom: a pad, or a finger body behind it), and the outcome.
Reads the shared YCB objects (default ../shared/data/ycb); needs the `sim` extra.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

from normalgrasp.sim.params import COLLISION_PARTS, SimParams


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("gripper")
    parser.add_argument("object")
    parser.add_argument("trials", type=int, nargs="+")
    parser.add_argument("--mode", default="partial", choices=("partial", "complete", "multiview"))
    parser.add_argument("--config", default=None)
    parser.add_argument("--collision-parts", default="vhacd", choices=COLLISION_PARTS,
                        help="the objects' collision parts, as `normalgrasp sim --collision-parts` (default vhacd)")
    parser.add_argument("--execute", action="store_true", help="execute the grasp and list the contacts after closing")
    parser.add_argument("--objects", default=str(Path(__file__).resolve().parents[1].parent / "shared/data/ycb"))
    args = parser.parse_args(argv)
    import trimesh

    from normalgrasp.config import load_config
    from normalgrasp.errors import NormalGraspError
    from normalgrasp.sim.benchmark import load_assets
    from normalgrasp.sim.sensor import SensorParams
    from normalgrasp.sim.trial import detector_config, execute, place_and_sense, plan

    try:
        params = SimParams(collision_parts=args.collision_parts)
        assets = load_assets(args.objects, params=params)
        config = detector_config(args.mode, load_config(args.config, gripper=args.gripper))
    except NormalGraspError as exc:
        sys.exit(f"replay_trial: {exc}")
    names = [a.name for a in assets]
    if args.object not in names:
        sys.exit(f"replay_trial: object '{args.object}' is not in {args.objects}")
    i, g = names.index(args.object), config.gripper
    for t in args.trials:
        scene, object2world, _, cloud, rng = place_and_sense(assets[i], np.random.SeedSequence([0, i, t]), args.mode, config,
                                                         params, SensorParams())
        grasps = plan("normalgrasp", cloud, config, 1, rng)
        if not len(grasps.grasps2world):
            print(f"trial {t}: no grasp ({grasps.reason})")
            continue
        gripper2world = grasps.grasps2world[0]
        mesh = assets[i].render.copy()
        mesh.apply_transform(object2world)
        points_world, _ = trimesh.sample.sample_surface_even(mesh, 40000, seed=0)
        points_grasp = (points_world - gripper2world[:3, 3]) @ gripper2world[:3, :3]
        slab = (np.abs(points_grasp[:, 1]) < g.pad_width / 2) & (np.abs(points_grasp[:, 2]) < g.pad_height / 2)
        reach = (f"{1000 * points_grasp[slab, 0].min():.1f} .. {1000 * points_grasp[slab, 0].max():.1f}"
                 if slab.any() else "none")
        print(f"trial {t}: score {grasps.scores[0]:.3f}, width {1000 * grasps.widths[0]:.1f} mm, "
              f"opening {1000 * grasps.openings[0]:.1f} mm, guessed {bool(grasps.guessed_contacts[0])}, "
              f"approach {np.round(gripper2world[:3, 2], 2).tolist()}, closing {np.round(gripper2world[:3, 0], 2).tolist()}, "
              f"centre {1000 * gripper2world[2, 3]:.1f} mm up; the object inside the pads' slab: {reach} mm "
              f"(the open fingers' inner faces at +-{500 * grasps.openings[0]:.1f})")
        if args.execute:
            _execute(scene, gripper2world, float(grasps.openings[0]), execute)
    return 0


def _execute(scene, gripper2world, opening, execute) -> None:
    """Execute as the benchmark does; print the hand-object contacts once the fingers have closed."""
    import mujoco

    settled = scene.unstable  # called once, right after closing: list the contacts there

    def contacts_then_check():
        model, data = scene.model, scene.data
        for c in data.contact[:data.ncon]:
            names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in (c.geom1, c.geom2)]
            if any(n.startswith(("pad_", "finger_", "palm")) for n in names):
                print(f"    after closing: {names[0]} - {names[1]} at {np.round(1000 * c.pos, 1).tolist()} mm")
        return settled()

    scene.unstable = contacts_then_check
    outcome = execute(scene, gripper2world, opening).to_dict()
    print(f"    outcome: {outcome['reason'] or 'success'}, closed to {1000 * outcome['closed_opening']:.1f} mm")


if __name__ == "__main__":
    sys.exit(main())
