"""Clouds from ROS bags without a ROS install: ROS 2 bag folders, ``.mcap`` and ``.db3`` files, ROS 1
``.bag`` files, read by the pure-Python ``rosbags`` library (``pip install 'normalgrasp[ros]'``).

One message of one topic becomes a :class:`~normalgrasp.io.Cloud`:

* ``sensor_msgs/msg/PointCloud2``: fields x, y, z (FLOAT32 or FLOAT64), with rgb/rgba and
  normal_x/normal_y/normal_z when present; NaN points (organized clouds) are dropped;
* ``sensor_msgs/msg/Image`` depth (``16UC1``/``mono16`` in millimetres, ``32FC1`` in metres),
  with intrinsics from ``--intrinsics`` or else from the ``camera_info`` topic beside it
  (``/camera/depth/image_rect_raw`` -> ``/camera/depth/camera_info``), or the bag's only
  ``sensor_msgs/msg/CameraInfo`` topic.

The message's ``header.frame_id`` is reported: the points are in that frame, and so are the
grasps unless a ``camera2world`` maps them elsewhere. A bag is untrusted input: every size a
message announces is checked against its data and the limits of :mod:`normalgrasp.untrusted`
before an array is built, and anything the reader or the decoder refuses ends in one line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import untrusted
from .errors import InputError

SUFFIXES = (".bag", ".mcap", ".db3")
CLOUD = "sensor_msgs/msg/PointCloud2"
IMAGE = "sensor_msgs/msg/Image"
INFO = "sensor_msgs/msg/CameraInfo"
POINT_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}  # PointField datatypes
DEPTH_ENCODINGS = {"16UC1": ("u2", 0.001), "mono16": ("u2", 0.001), "32FC1": ("f4", 1.0)}  # dtype, metres per unit


@dataclass(frozen=True)
class BagMessage:
    """What :func:`read_bag` took from a bag.

    points_sensor : (n, 3) float, metres, in the frame ``frame_id`` (NaN rows kept)
    normals_sensor : (n, 3) float or None
    colors : (n, 3) float in [0, 1] or None
    """

    points_sensor: np.ndarray
    normals_sensor: "np.ndarray | None"
    colors: "np.ndarray | None"
    frame_id: str
    topic: str
    index: int
    count: int
    msgtype: str


def is_bag(path) -> bool:
    """True for a ROS 2 bag folder (with metadata.yaml) or a .bag, .mcap or .db3 file."""
    path = Path(path)
    return (path.is_dir() and (path / "metadata.yaml").is_file()) or path.suffix.lower() in SUFFIXES


def read_bag(path, topic: "str | None" = None, index: int = 0, intrinsics=None) -> BagMessage:
    """Message ``index`` (from 0) of ``topic`` (default: the bag's only PointCloud2 topic, else its
    only depth Image topic) as points in the message's frame."""
    from .errors import require

    require("rosbags", "ros")
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise InputError(f"bag '{path}' not found")
    if not isinstance(index, int) or index < 0:
        raise InputError(f"--index must be an integer >= 0, got {index!r}")
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
            topic = _choose_topic(path, topics, topic)
            msgtype = topics[topic]
            msg, count = _nth(reader, path, topic, index)
            if msgtype == CLOUD:
                points, normals, colors = _cloud_points(path, msg)
            else:
                points, normals, colors = _depth_points(path, msg, _intrinsics(reader, path, topic, topics, msg, intrinsics)), None, None
            frame_id = str(msg.header.frame_id)
    except InputError:
        raise
    except Exception as exc:  # anything the reader or the decoder raises on an untrusted bag
        detail = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise InputError(f"bag '{path}' could not be read ({detail})") from None
    return BagMessage(points, normals, colors, frame_id, topic, index, count, msgtype)


def load_bag(path, topic=None, index: int = 0, units: str = "m", camera2world=None, intrinsics=None,
             viewpoint_world=None):
    """``(Cloud, BagMessage)``: :func:`read_bag`'s message in the world frame (``camera2world``
    maps the message's frame into it; without one the world is the message's frame, and
    ``viewpoint_world`` the camera's position in it: see :func:`normalgrasp.io.make_cloud`)."""
    from .io import make_cloud

    message = read_bag(path, topic, index, intrinsics)
    source = f"{path}:{message.topic}[{message.index}] (frame_id '{message.frame_id}')"
    scale = units if message.msgtype == CLOUD else "m"  # depth images are decoded to metres
    cloud = make_cloud(message.points_sensor, message.normals_sensor, message.colors, camera2world, scale, source,
                       viewpoint_world)
    return cloud, message


def _choose_topic(path: Path, topics: dict, topic) -> str:
    listing = ", ".join(f"{t} ({m.rsplit('/', 1)[-1]})" for t, m in sorted(topics.items())) or "none"
    if topic is None:
        clouds = [t for t, m in topics.items() if m == CLOUD] or [t for t, m in topics.items() if m == IMAGE]
        if len(clouds) != 1:
            raise InputError(f"bag '{path}' holds {len(clouds) or 'no'} PointCloud2 or Image topics; choose one with "
                             f"--topic (topics: {listing})")
        return clouds[0]
    if topic not in topics:
        raise InputError(f"bag '{path}' has no topic '{topic}' (topics: {listing})")
    if topics[topic] not in (CLOUD, IMAGE):
        raise InputError(f"bag '{path}': topic '{topic}' is {topics[topic]}; normalgrasp reads {CLOUD} and {IMAGE} (depth)")
    return topic


def _nth(reader, path: Path, topic: str, index: int):
    """Message ``index`` of ``topic``, deserialized, and the topic's message count."""
    connections = [c for c in reader.connections if c.topic == topic]
    count = sum(c.msgcount for c in connections)
    if index >= count:
        raise InputError(f"bag '{path}' holds {count} messages on '{topic}'; --index must be in [0, {count - 1}]"
                         if count else f"bag '{path}' holds no message on '{topic}'")
    for n, (connection, _, raw) in enumerate(reader.messages(connections=connections)):
        if n == index:
            if len(raw) > untrusted.MAX_BYTES:
                raise InputError(f"bag '{path}': message {index} on '{topic}' is {len(raw) / 2**30:.1f} GiB, more than "
                                 f"the limit of {untrusted.MAX_BYTES / 2**30:g} GiB ({untrusted.LIMIT_HINT})")
            return reader.deserialize(raw, connection.msgtype), count
    raise InputError(f"bag '{path}': message {index} on '{topic}' is missing (the bag holds fewer than its index says)")


def _cloud_points(path: Path, msg):
    """Points, normals and colours of a PointCloud2, its layout checked against its data."""
    where = f"bag '{path}': PointCloud2"
    width, height, step, row_step = int(msg.width), int(msg.height), int(msg.point_step), int(msg.row_step)
    data = np.asarray(msg.data, dtype=np.uint8)
    n = width * height
    untrusted.check_size(path, n, n * max(step, 24))
    if n == 0:
        raise InputError(f"{where} is empty ({width} x {height} points)")
    fields = {}
    for f in msg.fields:
        kind = POINT_TYPES.get(int(f.datatype))
        if kind is None:
            raise InputError(f"{where} field '{f.name}' has datatype {f.datatype}; PointField knows 1-8")
        size = np.dtype(kind).itemsize * max(int(f.count), 1)
        if int(f.offset) + size > step:
            raise InputError(f"{where} field '{f.name}' (offset {f.offset}, {size} bytes) does not fit in a point of "
                             f"point_step {step} bytes")
        fields[str(f.name)] = (kind, int(f.offset), int(f.count))
    if not {"x", "y", "z"} <= set(fields) or any(fields[a][0] not in ("f4", "f8") or fields[a][2] != 1 for a in "xyz"):
        raise InputError(f"{where} needs float fields x, y, z (got {' '.join(fields) or 'none'})")
    if row_step < width * step or len(data) < (height - 1) * row_step + width * step:
        raise InputError(f"{where} is truncated: {width} x {height} points of {step} bytes (row_step {row_step}) need "
                         f"{(height - 1) * row_step + width * step} bytes, the message holds {len(data)}")
    order = ">" if msg.is_bigendian else "<"
    rows = np.lib.stride_tricks.as_strided(data, (height, width * step), (row_step, 1))
    table = np.ascontiguousarray(rows).reshape(n, step)

    def column(name):
        kind, offset, _ = fields[name]
        return table[:, offset:offset + np.dtype(kind).itemsize].copy().view(order + kind)[:, 0].astype(float)

    points = np.stack([column(a) for a in "xyz"], axis=1)
    normals = None
    if all(a in fields for a in ("normal_x", "normal_y", "normal_z")):
        normals = np.stack([column(a) for a in ("normal_x", "normal_y", "normal_z")], axis=1)
    colors = None
    for name in ("rgb", "rgba"):
        if name in fields and np.dtype(fields[name][0]).itemsize == 4:
            offset = fields[name][1]
            packed = table[:, offset:offset + 4].copy().view(order + "u4")[:, 0]
            colors = np.stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255], axis=1) / 255.0
    return points, normals, colors


def _depth_points(path: Path, msg, intrinsics) -> np.ndarray:
    """Camera-frame points of a depth Image, its size checked against its data."""
    from .io import points_from_depth

    where = f"bag '{path}': depth Image"
    encoding = str(msg.encoding)
    if encoding not in DEPTH_ENCODINGS:
        raise InputError(f"{where} has encoding '{encoding}'; depth images are {', '.join(DEPTH_ENCODINGS)}")
    kind, scale = DEPTH_ENCODINGS[encoding]
    width, height, step = int(msg.width), int(msg.height), int(msg.step)
    bpp = np.dtype(kind).itemsize
    untrusted.check_size(path, width * height, width * height * 8)
    data = np.asarray(msg.data, dtype=np.uint8)
    if width == 0 or height == 0:
        raise InputError(f"{where} is empty ({width} x {height} pixels)")
    if step < width * bpp or len(data) < height * step:
        raise InputError(f"{where} is truncated: {width} x {height} pixels of {bpp} bytes (step {step}) need "
                         f"{height * step} bytes, the message holds {len(data)}")
    rows = data[:height * step].reshape(height, step)[:, :width * bpp]
    depth = np.ascontiguousarray(rows).view((">" if msg.is_bigendian else "<") + kind).astype(float) * scale
    return points_from_depth(depth, intrinsics)


def _intrinsics(reader, path: Path, topic: str, topics: dict, image, given):
    """``given``, else K of the first CameraInfo beside ``topic`` (or the bag's only one), checked
    against the image's size."""
    if given is not None:
        return given
    sibling = topic.rsplit("/", 1)[0] + "/camera_info"
    infos = [t for t, m in topics.items() if m == INFO]
    info_topic = sibling if sibling in infos else (infos[0] if len(infos) == 1 else None)
    if info_topic is None:
        raise InputError(f"bag '{path}': the depth image '{topic}' needs intrinsics: pass --intrinsics FX FY CX CY, or "
                         f"record a CameraInfo topic beside it ({sibling}; CameraInfo topics: {', '.join(infos) or 'none'})")
    info, _ = _nth(reader, path, info_topic, 0)
    if (int(info.width), int(info.height)) != (int(image.width), int(image.height)):
        raise InputError(f"bag '{path}': CameraInfo '{info_topic}' is for {info.width} x {info.height} images, the depth "
                         f"image is {image.width} x {image.height}")
    K = getattr(info, "k", None)
    K = getattr(info, "K", None) if K is None else K  # ROS 1 names it K
    return np.asarray(K, dtype=float).reshape(3, 3)
