"""``normalgrasp sim``: run the simulated grasp benchmark.

    normalgrasp sim --objects DIR --trials 10 --mode partial|complete|multiview --seed N -o results/
                    [--planner random] [--attempts k] [--workers 2] [--engine local|ray [--address ADDR]]
                    [--only NAME,...]
                    [--gripper thesis|short|...] [--config thesis|FILE.toml] [--contact-rule strict|tolerant]
                    [--surface collision|render] [--contacts stiff|soft] [--pose-noise MM DEG]
    normalgrasp sim --mode clutter --scenes 10 --seed N -o results_clutter/
                    [--layout scattered|pile|packed] [--objects-per-scene K]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ..errors import ConfigError, InputError, require
from .params import COLLISION_PARTS, CONTACT_RULES, GRIP_SURFACES, LAYOUTS, SimParams
from .sensor import SURFACES, SensorParams

DEFAULT_OBJECTS = Path("..") / "shared" / "data" / "ycb"
HAND_CONTACTS = {"stiff": {}, "soft": {"hand_solref": (0.02, 1.0), "timestep": 0.002}}


def add_arguments(parser) -> None:
    parser.add_argument("--objects", default=str(DEFAULT_OBJECTS),
                        help=f"folder of object folders with nontextured.ply and textured_vhacd.obj (default {DEFAULT_OBJECTS})")
    parser.add_argument("--trials", type=int, default=10, help="random placements per object, single-object modes (default 10)")
    parser.add_argument("--mode", choices=("partial", "complete", "multiview", "clutter"), default="partial",
                        help="partial: one depth view; complete: the whole object surface; multiview: three views "
                             "fused by a TSDF; clutter: piles of objects cleared one grasp at a time (default partial)")
    parser.add_argument("--scenes", type=int, default=10, help="clutter mode: number of piles (default 10)")
    parser.add_argument("--layout", choices=LAYOUTS, default=LAYOUTS[0],
                        help="clutter mode: scattered, 3-5 objects at stable poses with non-overlapping footprints and "
                             "the capped end rule (default, sessions 1-8); pile or packed, VGN's clutter-removal scenes "
                             "of 5 objects (dropped into a box that is then removed, or placed standing without contact) "
                             "and VGN's end rule (clear, no grasp, or 2 failed grasps in a row)")
    parser.add_argument("--objects-per-scene", type=int, default=None, metavar="K",
                        help="clutter mode: K objects per scene (default 3-5 for scattered, 5 for pile and packed)")
    parser.add_argument("--seed", type=int, default=0, help="seed of placements, cameras and noise (default 0)")
    parser.add_argument("-o", "--output", default="results", help="output folder (default results/)")
    parser.add_argument("--planner", choices=("normalgrasp", "random"), default="normalgrasp",
                        help="normalgrasp (the detector) or random (baseline)")
    parser.add_argument("--attempts", type=int, default=1, help="execute the top k grasps in turn (default 1)")
    parser.add_argument("--workers", type=int, default=2, help="parallel trial processes (default 2)")
    parser.add_argument("--engine", choices=("local", "ray"), default="local",
                        help="local: each trial in a forked process on this machine (default); ray: trials on "
                             "--workers Ray actors, pip install 'normalgrasp[ray]'")
    parser.add_argument("--address", default=None, help="Ray cluster address (ray engine; default: start a local one)")
    parser.add_argument("--only", default=None, help="comma-separated object folder names to run (default all)")
    parser.add_argument("--gripper", default=None, help="gripper preset or TOML file (default thesis)")
    parser.add_argument("--config", default=None,
                        help="detector configuration: the preset 'thesis' or a TOML file (as for 'normalgrasp detect')")
    parser.add_argument("--contact-rule", choices=CONTACT_RULES, default=SimParams.contact_rule,
                        help="strict: any hand contact with the object or the table before the fingers close fails "
                             f"the trial as a collision on approach (default); tolerant: only a penetration deeper than "
                             f"{1000 * SimParams.collision_tolerance:g} mm does")
    parser.add_argument("--grip-surface", choices=GRIP_SURFACES, default=SimParams.grip_surface,
                        help="pads: a close counts, and a lift holds, only with both pads on the object (default); "
                             "fingers: each finger's pad or the finger body behind it will do")
    parser.add_argument("--collision-parts", choices=COLLISION_PARTS, default=SimParams.collision_parts,
                        help="the objects' convex collision parts: vhacd, the shipped textured_vhacd.obj (default); "
                             "coacd, a CoACD decomposition of the scanned mesh, which keeps thin walls thin, for "
                             "objects whose shipped parts fill more than 1.5 times their volume (minutes per "
                             "object, once: cached)")
    parser.add_argument("--pose-noise", type=float, nargs=2, metavar=("MM", "DEG"), default=(0.0, 0.0),
                        help="execution error: every executed grasp is moved by a Gaussian error of MM (standard "
                             "deviation per axis, mm) and turned by one of DEG (per axis, degrees), as by a real "
                             "arm's calibration error (default 0 0: exact)")
    parser.add_argument("--surface", choices=SURFACES, default=SensorParams.surface,
                        help="what the virtual camera sees: collision, the convex parts the physics collides with "
                             "(default); render, the scanned mesh, which the parts enclose 1-5 mm out")
    parser.add_argument("--contacts", choices=tuple(HAND_CONTACTS), default="stiff",
                        help="stiff: hand contacts with the 0.004 s time constant of MuJoCo Menagerie's Robotiq 2F-85 "
                             "pads at a 1 ms step (default); soft: MuJoCo's default 0.02 s at 2 ms (sessions 1-5), "
                             "under which 70 N pads sink through a 2 cm cylinder and squeeze it out")


def run(args) -> int:
    if args.engine == "local" and args.workers > 1:
        import os

        from ..engines import THREAD_VARIABLES, cpu_count

        # the forked trials share the cores: each gets its share of OpenMP's and BLAS's threads,
        # set before Open3D and NumPy start their pools (idle OpenMP threads spin and starve the
        # other trial), as Ray does for its actors; the grasps are the same. Numba's pool is left
        # alone: numba refuses a changed NUMBA_NUM_THREADS once its threads run in this process.
        for name in THREAD_VARIABLES:
            if name != "NUMBA_NUM_THREADS":
                os.environ.setdefault(name, str(max(1, cpu_count() // args.workers)))
    require("mujoco", "sim")
    require("trimesh", "sim")
    from ..config import load_config
    from .benchmark import run_benchmark

    if args.address is not None and args.engine != "ray":
        raise ConfigError("--address is for the ray engine: add --engine ray")
    if args.engine == "ray":
        require("ray", "ray")
    objects = Path(args.objects)
    if not objects.is_dir():
        raise InputError(f"objects directory '{objects}' not found (resolved {objects.resolve()}); pass --objects DIR")
    config = load_config(args.config, gripper=args.gripper)
    quiet = args.quiet
    live = not quiet and sys.stderr.isatty()  # progress only where someone watches

    def progress(done, total, record):
        if live:
            if args.mode == "clutter":
                state = f"scene {record['scene']}: {len(record['cleared'])}/{len(record['present'])} cleared"
            else:
                state = f"{record['object']} trial {record['trial']}: {'ok' if record['success'] else record['reason']}"
            sys.stderr.write(f"\r\033[K[{done:>4}/{total}] {state}")
            sys.stderr.flush()
            if done == total:
                sys.stderr.write("\n")

    only = [n.strip() for n in args.only.split(",") if n.strip()] if args.only else None
    if args.mode == "clutter":
        return _clutter(args, objects, only, config, progress)
    results = run_benchmark(objects, args.trials, args.mode, args.seed, args.output, args.planner, args.workers,
                            args.attempts, only, params=_params(args), sensor=SensorParams(surface=args.surface),
                            config=config, progress=progress, engine=args.engine, address=args.address)
    if not quiet:
        s = results["summary"]
        print(f"{s['successes']}/{s['trials']} successful ({100 * s['rate']:.0f}%) in {results['meta']['seconds']:.0f} s "
              f"-> {Path(args.output) / 'report.md'}")
    return 0


def _params(args):
    mm, deg = args.pose_noise
    if not (0 <= mm <= 50 and 0 <= deg <= 30):
        raise InputError(f"--pose-noise must be 0-50 mm and 0-30 degrees, got {mm:g} {deg:g}")
    return SimParams(contact_rule=args.contact_rule, grip_surface=args.grip_surface,
                     collision_parts=args.collision_parts, pose_noise=mm / 1000,
                     angle_noise=math.radians(deg), **HAND_CONTACTS[args.contacts])


def _clutter(args, objects, only, config, progress) -> int:
    from .clutter import ClutterParams, run_clutter

    if args.attempts != 1:
        raise ConfigError("--attempts is for the single-object modes; clutter mode executes the top grasp of every view")
    if any(args.pose_noise):
        raise ConfigError("--pose-noise is for the single-object modes, not clutter")
    k = args.objects_per_scene
    if k is not None and k < 1:
        raise InputError(f"--objects-per-scene must be >= 1, got {k}")
    clutter = ClutterParams(layout=args.layout, objects=None if k is None else (k, k))
    results = run_clutter(objects, args.scenes, args.seed, args.output, args.planner, args.workers, only,
                          params=_params(args), sensor=SensorParams(surface=args.surface), clutter=clutter,
                          config=config, progress=progress, engine=args.engine, address=args.address)
    if not args.quiet:
        s = results["summary"]
        print(f"{s['cleared']}/{s['objects']} objects cleared ({100 * s['clearance_rate']:.0f}%), "
              f"{s['successes']}/{s['grasps']} grasps successful ({100 * s['grasp_success_rate']:.0f}%; "
              f"{s['successes']}/{s['attempts']} views, {100 * s['success_rate']:.0f}%) in "
              f"{results['meta']['seconds']:.0f} s -> {Path(args.output) / 'report.md'}")
    return 0
