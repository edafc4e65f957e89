"""The command line: ``normalgrasp detect | demo | fuse | batch | view | sim | serve | warmup``.

Every error a user can cause ends in one line on stderr and a non-zero exit code
(``--debug`` shows the traceback); a run's outputs are written together or not at all
(:func:`normalgrasp.io.output_set`), also when Ctrl-C (exit 130) or SIGTERM (exit 143) ends it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .errors import NormalGraspError

EXIT_NO_GRASP = 5
EXIT_SIGNAL = 128  # + the signal's number, as a shell reports it: 130 for SIGINT (Ctrl-C), 143 for SIGTERM
SUFFIXES = {"json": (".json",), "graspnet": (".npy",), "moveit": (".yaml", ".yml", ".json")}  # what each --format writes


class Progress:
    """Stage names with elapsed time on stderr, only when stderr is a terminal and not --quiet."""

    def __init__(self, enabled: bool):
        self.enabled = enabled and sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def __call__(self, name: str) -> None:
        if self.enabled:
            sys.stderr.write(f"\r\033[K[{time.perf_counter() - self.t0:6.2f} s] {name} done")
            sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()


def _add_detect(sub):
    p = sub.add_parser("detect", help="detect grasps on a point cloud or depth image",
                       description="Detect ranked parallel-jaw grasps on INPUT and write them to a file.")
    p.add_argument("input", help="cloud file: .ply .pcd .xyz .txt .npy .npz, a depth .png/.npy with --intrinsics, "
                                 "or a ROS bag (.bag, .mcap, .db3, a ROS 2 bag folder) with --topic")
    p.add_argument("-o", "--output", default=None,
                   help="output file (default: grasps.json; grasps.npy with --format graspnet, grasps.yaml with --format moveit)")
    p.add_argument("--format", choices=tuple(SUFFIXES), default="json",
                   help="json (normalgrasp schema), graspnet (GraspNet-1Billion GraspGroup .npy) or moveit "
                        "(moveit_msgs/Grasp messages, .yaml or .json)")
    p.add_argument("--topic", default=None, help="ROS bag input: the PointCloud2 or depth Image topic (default: the bag's only one)")
    p.add_argument("--index", type=int, default=None, help="ROS bag input: which message of the topic, from 0 (default 0)")
    p.add_argument("--frame-id", default=None,
                   help="--format moveit: the frame of the poses (default: the bag message's frame_id without --camera-pose, else world)")
    add_detector_arguments(p)
    p.add_argument("--html", default=None, help="also write an interactive 3D view (self-contained HTML)")
    p.add_argument("--png", default=None, help="also write a still image of the result")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout instead of a table")
    _add_max_points(p)
    p.set_defaults(run=run_detect)


def add_detector_arguments(p) -> None:
    """The options of ``detect`` that say how to read a cloud file and what to detect on it:
    shared by ``detect`` and ``batch`` (see :func:`detector_config`)."""
    p.add_argument("--gripper", default=None, help="preset (thesis, short, franka, robotiq-2f85) or a TOML file; default thesis")
    p.add_argument("--top", type=int, default=None, help="number of grasps to keep (default 10)")
    p.add_argument("--config", default=None, help="TOML file with per-stage parameters")
    p.add_argument("--camera-pose", default=None, help="4x4 camera2world transform (.npy, .json or text)")
    p.add_argument("--viewpoint", type=float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="the camera position, for a single view given in the world frame (default: the origin, "
                        "or the --camera-pose origin)")
    p.add_argument("--intrinsics", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"), default=None,
                   help="pinhole intrinsics in pixels, for depth images")
    p.add_argument("--units", choices=("m", "mm"), default="m", help="units of the input coordinates, of the camera pose's translation and of --viewpoint (default m)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    p.add_argument("--samples", type=int, default=None, help="number of sampled surface points, by farthest-point sampling (default: one every 2 mm of the objects, [sampling] spacing)")
    p.add_argument("--approach-cone", type=float, nargs=4, metavar=("AX", "AY", "AZ", "DEG"), default=None,
                   help="keep grasps whose approach direction is within DEG degrees of (AX, AY, AZ), world frame")
    p.add_argument("--per-object", action="store_true", help="keep --top grasps for each object on the table")
    p.add_argument("--no-table", action="store_true", help="the cloud has no supporting plane (object-only cloud)")
    p.add_argument("--complete", action="store_true", help="the cloud is complete (fused): orient normals outward")


def _add_max_points(p):
    from .untrusted import MAX_POINTS, MEMORY_BASE, MEMORY_PER_POINT, memory_needed

    p.add_argument("--max-points", type=int, default=None, metavar="N",
                   help=f"refuse inputs of more than N points or depth pixels (default {MAX_POINTS:,}; detect needs "
                        f"about {MEMORY_BASE / 1e9:g} GB + {MEMORY_PER_POINT} bytes a point: "
                        f"{memory_needed(MAX_POINTS) / 1e9:.1f} GB at the default)")


def detector_config(args):
    """The :class:`DetectorConfig` of the options of :func:`add_detector_arguments`: ``--config``
    with the flags given on top of it (the flags not given leave the file's values)."""
    from .config import load_config

    if args.top is not None and args.top < 1:
        raise _usage(f"--top must be >= 1, got {args.top}")
    overrides = {}  # only the flags given: the rest stays as --config has it
    ranking = {**({"top_k": args.top} if args.top is not None else {}), **({"per_object": True} if args.per_object else {})}
    if ranking:
        overrides["ranking"] = ranking
    if args.samples is not None:
        overrides["sampling"] = {"samples": args.samples}
    if args.approach_cone is not None:
        import math

        *axis, degrees = args.approach_cone
        overrides["collision"] = {"approach_axis": tuple(axis), "approach_cone": math.radians(degrees)}
    if args.no_table:
        overrides["preprocess"] = {"table": False}
    if args.complete:
        overrides["normals"] = {"orientation": "outward"}
    return load_config(args.config, gripper=args.gripper, seed=args.seed, **overrides)


def check_pose_or_viewpoint(args) -> None:
    if args.viewpoint is not None and args.camera_pose is not None:
        raise _usage("give --camera-pose (a camera-frame cloud) or --viewpoint (a world-frame cloud), not both")


def run_detect(args) -> int:
    from .errors import InputError
    from .io import check_outputs, json_text, load_camera_pose, output_set, write_graspnet, write_json
    from .pipeline import detect
    from .untrusted import point_limit

    if args.top is not None and args.top < 1:
        raise _usage(f"--top must be >= 1, got {args.top}")
    check_pose_or_viewpoint(args)
    output = args.output or f"grasps{SUFFIXES[args.format][0]}"
    suffix = Path(output).suffix.lower()
    if (suffix or args.format == "moveit") and suffix not in SUFFIXES[args.format]:
        formats = ", ".join(f"{k} {' '.join(v)}" for k, v in SUFFIXES.items())
        raise InputError(f"output '{output}': --format {args.format} writes a {' or '.join(SUFFIXES[args.format])} file, "
                         f"not {suffix or 'one without a suffix'} (formats: {formats})")
    if args.index is not None and args.index < 0:
        raise _usage(f"--index must be >= 0, got {args.index}")
    if args.frame_id is not None and args.format != "moveit":
        raise _usage(f"--frame-id names the frame of --format moveit's poses; --format {args.format} has none")
    check_outputs((output, args.html, args.png), (args.input, args.camera_pose, args.config, args.gripper))
    config = detector_config(args)
    _import_open3d()
    camera2world = load_camera_pose(args.camera_pose) if args.camera_pose else None
    progress = Progress(not args.quiet)
    t0 = time.perf_counter()
    with point_limit(_max_points(args)):
        cloud, frame_id = _load_input(args, camera2world)
    load_seconds = time.perf_counter() - t0
    result = detect(cloud, config=config, progress=progress)
    result.report[0]["seconds"] = round(result.report[0]["seconds"] + load_seconds, 6)
    progress.close()
    for warning in result.warnings:  # even with --quiet: wrong input never passes silently
        print(f"normalgrasp: warning: {warning}", file=sys.stderr)
    with output_set():  # the grasps file and the views: all of them or none
        if args.format == "graspnet":
            write_graspnet(result, output)
        elif args.format == "moveit":
            from .moveit import write_moveit

            write_moveit(result, output, args.frame_id or (frame_id if camera2world is None else None) or "world")
        else:
            write_json(result, output)
        if args.html or args.png:
            from .viz import render

            render(result, cloud, html=args.html, png=args.png)
    if args.json:
        print(json_text(result), end="")
    elif not args.quiet:
        if frame_id is not None:
            print(f"input frame_id '{frame_id}': the grasps are in "
                  + ("that frame" if camera2world is None else "the world frame of --camera-pose"))
        print(result.table())
        print(f"{len(result)} grasps in {result.seconds:.2f} s -> {output}")
    if not len(result):
        print(f"normalgrasp: no grasp found: {result.reason}", file=sys.stderr)
        return EXIT_NO_GRASP
    return 0


def _load_input(args, camera2world):
    """``(Cloud, frame_id)``: a ROS bag message (frame_id from its header) or a cloud file (frame_id None)."""
    from .io import load_cloud
    from .rosbag import is_bag, load_bag

    if is_bag(args.input):
        cloud, message = load_bag(args.input, args.topic, args.index or 0, args.units, camera2world, args.intrinsics,
                                  args.viewpoint)
        return cloud, message.frame_id
    if args.topic is not None or args.index is not None:
        raise _usage(f"--topic and --index are for ROS bag inputs (.bag, .mcap, .db3 or a ROS 2 bag folder), "
                     f"not '{args.input}'")
    cloud = load_cloud(args.input, units=args.units, camera2world=camera2world, intrinsics=args.intrinsics,
                       viewpoint_world=args.viewpoint)
    return cloud, None


def _import_open3d() -> None:
    """Import Open3D with Ctrl-C and SIGTERM held back (about a second): its module init turns an
    exception raised in it into "ImportError: initialization failed" and, at exit, prints a page
    of its allocations; a signal then takes effect once the import is done."""
    from .io import signals_deferred

    with signals_deferred():
        import open3d  # noqa: F401


def _add_demo(sub):
    p = sub.add_parser("demo", help="generate a synthetic tabletop scene and detect grasps on it",
                       description="Render a synthetic tabletop (a box, a can and a small box on a table, ~240k points, "
                                   "depth noise) from a virtual camera, save it, and run detect on it.")
    p.add_argument("-o", "--output", default="demo", help="output folder (default: demo/)")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.set_defaults(run=run_demo)


def run_demo(args) -> int:
    import numpy as np

    from .io import write_atomic
    from .scenes import tabletop

    if args.seed < 0:
        raise _usage(f"--seed must be an integer >= 0, got {args.seed}")
    out = Path(args.output)
    points_camera, camera2world = tabletop(seed=args.seed)
    cloud_path, pose_path = out / "tabletop.npy", out / "camera2world.txt"
    write_atomic(cloud_path, lambda f: np.save(f, points_camera.astype(np.float32)))
    write_atomic(pose_path, lambda f: np.savetxt(f, camera2world))
    if not args.quiet:
        print(f"scene: {len(points_camera)} points -> {cloud_path}, camera pose -> {pose_path}")
    detect_args = build_parser().parse_args([
        "detect", str(cloud_path), "--camera-pose", str(pose_path), "-o", str(out / "grasps.json"),
        "--seed", str(args.seed), *(["--quiet"] if args.quiet else []), *_viz_outputs(out)])
    return run_detect(detect_args)


def _viz_outputs(out: Path) -> list:
    from .errors import optional

    if optional("matplotlib") is None:
        return []
    return ["--html", str(out / "view.html"), "--png", str(out / "view.png")]


def _add_fuse(sub):
    p = sub.add_parser("fuse", help="fuse several depth frames into one complete cloud (TSDF)",
                       description="Integrate depth frames with their camera poses into one cloud (PLY with normals), "
                                   "for 'normalgrasp detect fused.ply --complete'.")
    p.add_argument("frames", nargs="+", help="depth images: 16-bit .png (mm), float .npy (m), or .npy/.npz dicts with depth")
    p.add_argument("--poses", nargs="+", required=True, help="one camera2world file per frame (.npy, .json or text)")
    p.add_argument("--intrinsics", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"), default=None,
                   help="pinhole intrinsics in pixels (unless the frame files carry them)")
    p.add_argument("--voxel", type=float, default=0.002, help="TSDF voxel size, m (default 0.002)")
    p.add_argument("-o", "--output", default="fused.ply", help="output PLY (default fused.ply)")
    _add_max_points(p)
    p.set_defaults(run=run_fuse)


def run_fuse(args) -> int:
    import numpy as np

    from .fusion import VOXEL_RANGE, Frame, fuse
    from .io import check_output, load_camera_pose, read_depth, write_atomic
    from .untrusted import point_limit

    check_output(args.output, args.frames + args.poses)
    if len(args.poses) != len(args.frames):
        raise _usage(f"--poses needs one pose per frame: {len(args.frames)} frames, {len(args.poses)} poses")
    if not VOXEL_RANGE[0] <= args.voxel <= VOXEL_RANGE[1]:  # before the frames are read
        raise _usage(f"--voxel must be in [{VOXEL_RANGE[0]}, {VOXEL_RANGE[1]}] m, got {args.voxel}")
    _import_open3d()
    frames = []
    with point_limit(_max_points(args)):
        for depth_path, pose_path in zip(args.frames, args.poses):
            depth, intrinsics = read_depth(depth_path, args.intrinsics)
            frames.append(Frame(depth, intrinsics, load_camera_pose(pose_path)))
    points, normals = fuse(frames, voxel=args.voxel)

    def write(f):
        header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n"
                  "property float x\nproperty float y\nproperty float z\n"
                  "property float nx\nproperty float ny\nproperty float nz\nend_header\n")
        f.write(header.encode())
        f.write(np.concatenate([points, normals], axis=1).astype("<f4").tobytes())

    write_atomic(args.output, write)
    if not args.quiet:
        print(f"{len(frames)} frames -> {len(points)} points -> {args.output}")
    return 0


def _add_batch(sub):
    import importlib

    batch = importlib.import_module(".batch", __package__)  # loaded by name, as the plugins are: it takes detect's options from here

    p = sub.add_parser("batch", help="label many inputs: a result file each, a summary, resumable",
                       description="Detect grasps on many inputs (files, folders, globs, .csv manifests) with the "
                                   "options of 'detect': one result file per input in OUTPUT, a summary table, a "
                                   "progress bar. A rerun skips the inputs already done. Exit code 0 when every input "
                                   f"gave a result, {batch.EXIT_FAILED} + n (n at most 100) when n inputs failed.")
    batch.add_arguments(p)
    p.set_defaults(run=batch.run)


def _add_warmup(sub):
    p = sub.add_parser("warmup", help="compile the numba kernels once, into numba's cache (scripts/setup.sh runs it)",
                       description="Run every compiled kernel once on synthetic scenes, so that the first detect "
                                   "after installing loads them from numba's cache instead of compiling them.")
    p.set_defaults(run=run_warmup)


def run_warmup(args) -> int:
    from .warmup import warmup

    report = warmup()
    if not args.quiet:
        print(f"kernels compiled and cached in {report['seconds']:.1f} s")
    return 0


def _add_plugin(sub, name: str, module: str, extra: str, help_text: str):
    """A subcommand whose implementation lives in an optional subpackage with
    ``add_arguments(parser)`` and ``run(args) -> int``."""
    import importlib

    p = sub.add_parser(name, help=help_text, description=help_text)
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:  # reported when the subcommand runs, so the others still work
        p.add_argument("rest", nargs=argparse.REMAINDER)
        p.set_defaults(run=lambda args, error=exc: _plugin_failed(name, extra, error))
        return
    mod.add_arguments(p)
    p.set_defaults(run=mod.run)


def _plugin_failed(name: str, extra: str, error: ImportError) -> int:
    """A missing package of the extra is named with its pip command; any other ImportError is a
    bug and is raised as it is."""
    from .errors import MissingExtraError, missing_package

    package = missing_package(error)
    if package is None:
        raise error
    raise MissingExtraError(f"'normalgrasp {name}' needs the optional package '{package}': pip install 'normalgrasp[{extra}]'")


def _max_points(args) -> "int | None":
    if args.max_points is not None and args.max_points < 1:
        raise _usage(f"--max-points must be >= 1, got {args.max_points}")
    return args.max_points


def _usage(message: str) -> NormalGraspError:
    from .errors import ConfigError

    return ConfigError(message)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error, and the exit code of the flags' own checks (configuration)."""

    def error(self, message):
        from .errors import ConfigError

        self.exit(ConfigError.exit_code, f"normalgrasp: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(prog="normalgrasp", description="Analytical 6-DOF grasp detection from point clouds.")
    parser.add_argument("--version", action="version", version=f"normalgrasp {__version__}")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--quiet", action="store_true", help="print nothing but errors and warnings")
    common.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=lambda **kw: _Parser(parents=[common], **kw))
    _add_detect(sub)
    _add_demo(sub)
    _add_fuse(sub)
    _add_batch(sub)
    _add_plugin(sub, "view", "normalgrasp.viz.cli", "viz", "view grasps.json as an interactive HTML page or a PNG")
    _add_plugin(sub, "sim", "normalgrasp.sim.cli", "sim", "execute grasps in MuJoCo and measure success")
    _add_plugin(sub, "serve", "normalgrasp.serve", "serve", "serve grasp detection over HTTP (FastAPI), warm, for a robot")
    _add_warmup(sub)
    return parser


def main(argv=None) -> int:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``) and return its exit code.

    SIGINT and SIGTERM raise :class:`~normalgrasp.errors.Interrupted` while it runs. As the
    program (``argv`` None: the console script, ``python -m normalgrasp``) it ignores them once it
    returns, as the run is over and the process only exits; called with ``argv``, it puts back
    the handlers it found."""
    import signal
    import threading

    from .errors import SIGNALLED, Interrupted, check_interrupted, interrupt_handler

    args = None
    main_thread = threading.current_thread() is threading.main_thread()  # where Python runs signal handlers
    SIGNALLED.clear()
    signals = (signal.SIGINT, signal.SIGTERM)
    handler = interrupt_handler()
    previous = {s: signal.signal(s, handler) for s in signals} if main_thread else {}
    unraisable = sys.unraisablehook
    sys.unraisablehook = lambda u: None if isinstance(u.exc_value, Interrupted) else unraisable(u)  # noted anyway
    try:
        args = build_parser().parse_args(argv)
        code = int(args.run(args) or 0)
        check_interrupted()
        return code
    except BaseException as exc:
        if SIGNALLED and not isinstance(exc, SystemExit):  # also what a library made of the interrupt (an ImportError)
            signum = SIGNALLED[0]
            verb = "terminated" if signum == signal.SIGTERM else "interrupted"
            print(f"normalgrasp: {verb} ({signal.Signals(signum).name})", file=sys.stderr)
            return EXIT_SIGNAL + signum
        if isinstance(exc, KeyboardInterrupt):  # SIGINT under a handler that is not ours
            print("normalgrasp: interrupted (SIGINT)", file=sys.stderr)
            return EXIT_SIGNAL + signal.SIGINT
        if not isinstance(exc, (NormalGraspError, OSError, MemoryError)) or getattr(args, "debug", False):
            raise
        print(f"normalgrasp: error: {exc}", file=sys.stderr)
        return exc.exit_code if isinstance(exc, NormalGraspError) else 1
    finally:
        sys.unraisablehook = unraisable
        for signum, handler in previous.items():
            signal.signal(signum, signal.SIG_IGN if argv is None else signal.SIG_DFL if handler is None else handler)
