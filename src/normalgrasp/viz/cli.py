"""``normalgrasp view grasps.json [--cloud INPUT] [-o view.html] [--png view.png]``."""

from __future__ import annotations


def add_arguments(parser) -> None:
    """Register the arguments of ``normalgrasp view`` on ``parser`` (an argparse parser)."""
    parser.add_argument("grasps", help="grasps.json written by 'normalgrasp detect'")
    parser.add_argument("--cloud", default=None, help="the cloud the grasps were detected on (drawn under them)")
    parser.add_argument("--camera-pose", default=None,
                        help="4x4 camera2world transform of --cloud, as given to detect (.npy, .json or text)")
    parser.add_argument("--units", choices=("m", "mm"), default="m", help="units of --cloud (default m)")
    parser.add_argument("-o", "--output", default="view.html", help="interactive HTML page (default: view.html)")
    parser.add_argument("--png", default=None, help="also write a still image")


def run(args) -> int:
    """Write the views of ``args.grasps``; user errors raise :class:`~normalgrasp.errors.InputError`."""
    from ..io import check_outputs, load_camera_pose, load_cloud, output_set
    from . import scene_from_dict, load_grasps_json, write_html, write_png

    check_outputs((args.output, args.png), (args.grasps, args.cloud, args.camera_pose))
    data = load_grasps_json(args.grasps)
    cloud = None
    if args.cloud is not None:
        camera2world = load_camera_pose(args.camera_pose) if args.camera_pose else None
        cloud = load_cloud(args.cloud, units=args.units, camera2world=camera2world)
    scene = scene_from_dict(data, cloud, source=str(args.grasps))
    written = [args.output]
    with output_set():  # the page and the image: both or neither
        write_html(scene, args.output)
        if args.png is not None:
            write_png(scene, args.png)
            written.append(args.png)
    if not args.quiet:
        print(f"{len(scene.scores)} grasps -> {', '.join(written)}")
    return 0
