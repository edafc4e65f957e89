"""ROS bags in: a PointCloud2 or a depth Image + CameraInfo written with rosbags gives the grasps
the library gives on the same points; a broken or misnamed message ends in one line."""

import json

import numpy as np
import pytest

from normalgrasp import detect
from normalgrasp.cli import main
from normalgrasp.io import points_from_depth
from normalgrasp.scenes import box_mesh, look_at, render_depth_image

pytest.importorskip("rosbags", reason="rosbags is not installed: pip install 'normalgrasp[ros]'")
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types
WIDTH, HEIGHT, F = 320, 240, 262.5
INTRINSICS = (F, F, WIDTH / 2, HEIGHT / 2)


@pytest.fixture(scope="module")
def scene():
    """A depth image (m) of a box on a table, and the camera2world it was seen from."""
    import open3d as o3d

    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.02)
    table.translate((-0.4, -0.4, -0.02))
    camera2world = look_at((-0.45, 0.05, 0.5), (0.0, 0.0, 0.05))
    depth = render_depth_image([table, box_mesh((0.05, 0.07, 0.12), yaw=0.3)], camera2world, WIDTH, HEIGHT, F, F, rng=0)
    return depth.astype(np.float32), camera2world


def header(frame_id="camera_depth_optical_frame"):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id=frame_id)


def cloud_message(depth):
    """An organized PointCloud2 (x y z float32, a packed rgb, 4 bytes of padding), NaN where the
    depth image has no return, as a depth camera driver publishes it."""
    v, u = np.mgrid[:HEIGHT, :WIDTH]
    z = np.where(depth > 0, depth, np.nan).astype(np.float32)
    table = np.zeros((HEIGHT, WIDTH), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4"), ("pad", "<u4")])
    table["x"], table["y"], table["z"] = (u - WIDTH / 2) * z / F, (v - HEIGHT / 2) * z / F, z
    table["rgb"] = 0x804020
    field = T["sensor_msgs/msg/PointField"]
    fields = [field(name=n, offset=o, datatype=d, count=1) for n, o, d in (("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("rgb", 12, 6))]
    return T["sensor_msgs/msg/PointCloud2"](
        header=header(), height=HEIGHT, width=WIDTH, fields=fields, is_bigendian=False, point_step=20,
        row_step=20 * WIDTH, data=np.frombuffer(table.tobytes(), np.uint8), is_dense=False)


def image_message(depth):
    mm = np.round(depth * 1000).astype("<u2")
    return T["sensor_msgs/msg/Image"](header=header(), height=HEIGHT, width=WIDTH, encoding="16UC1", is_bigendian=0,
                                      step=2 * WIDTH, data=np.frombuffer(mm.tobytes(), np.uint8))


def info_message(width=WIDTH):
    fx, fy, cx, cy = INTRINSICS
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return T["sensor_msgs/msg/CameraInfo"](
        header=header(), height=HEIGHT, width=width, distortion_model="plumb_bob", d=np.zeros(5),
        k=np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1.0]), r=np.eye(3).ravel(), p=np.zeros(12), binning_x=0, binning_y=0,
        roi=roi)


def write_bag(path, messages, storage=StoragePlugin.SQLITE3):
    """A ROS 2 bag at ``path`` with ``messages``: a list of (topic, message), one timestamp each."""
    with Writer(path, version=9, storage_plugin=storage) as writer:
        connections = {}
        for n, (topic, msg) in enumerate(messages):
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=STORE)
            writer.write(connections[topic], (n + 1) * 10**8, STORE.serialize_cdr(msg, msg.__msgtype__))
    return path


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_pointcloud2_from_a_bag_gives_the_library_grasps(scene, tmp_path, storage):
    depth, camera2world = scene
    empty = cloud_message(np.zeros_like(depth))
    bag = write_bag(tmp_path / "run", [("/camera/depth/points", empty), ("/camera/depth/points", cloud_message(depth))],
                    storage)
    pose = tmp_path / "camera2world.txt"
    np.savetxt(pose, camera2world)
    out = tmp_path / "g.json"
    assert main(["detect", str(bag), "--topic", "/camera/depth/points", "--index", "1", "--camera-pose", str(pose),
                 "-o", str(out), "--quiet"]) == 0
    data = json.loads(out.read_text())
    assert data["meta"]["input"].endswith(":/camera/depth/points[1] (frame_id 'camera_depth_optical_frame')")
    expected = detect(points_from_depth(depth.astype(float), INTRINSICS).astype(np.float32), camera2world=camera2world)
    assert len(expected) >= 5
    np.testing.assert_allclose([g["pose"] for g in data["grasps"]], expected.grasps2world, atol=1e-8)


def test_a_cloud_already_in_base_link_with_its_viewpoint(scene, tmp_path):
    """What a ROS pipeline that transforms to the robot's frame records: the grasps of the
    camera-frame cloud with its camera pose."""
    depth, camera2world = scene
    msg = cloud_message(depth)
    table = np.frombuffer(msg.data.tobytes(), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4"), ("pad", "<u4")]).copy()
    xyz = np.stack([table["x"], table["y"], table["z"]], axis=1).astype(float)
    world = xyz @ camera2world[:3, :3].T + camera2world[:3, 3]
    table["x"], table["y"], table["z"] = world.T
    msg.data, msg.header.frame_id = np.frombuffer(table.tobytes(), np.uint8), "base_link"
    bag = write_bag(tmp_path / "run", [("/points", msg)])
    out = tmp_path / "g.json"
    assert main(["detect", str(bag), "--viewpoint", *map(str, camera2world[:3, 3]), "-o", str(out), "--quiet"]) == 0
    expected = detect(points_from_depth(depth.astype(float), INTRINSICS).astype(np.float32), camera2world=camera2world)
    np.testing.assert_allclose([g["pose"] for g in json.loads(out.read_text())["grasps"]], expected.grasps2world,
                               atol=2e-6)  # the world-frame points were rounded to float32


def test_depth_image_with_camera_info_gives_the_library_grasps(scene, tmp_path, capsys):
    depth, camera2world = scene
    bag = write_bag(tmp_path / "run", [("/camera/depth/camera_info", info_message()),
                                       ("/camera/depth/image_rect_raw", image_message(depth))])
    out = tmp_path / "g.json"
    assert main(["detect", str(bag), "-o", str(out)]) == 0  # the bag's only image topic, K from camera_info beside it
    assert "input frame_id 'camera_depth_optical_frame': the grasps are in that frame" in capsys.readouterr().out
    mm = np.round(depth * 1000).astype(np.uint16) * 0.001
    expected = detect(points_from_depth(mm, INTRINSICS))
    np.testing.assert_allclose([g["pose"] for g in json.loads(out.read_text())["grasps"]], expected.grasps2world,
                               atol=1e-8)


def test_moveit_poses_default_to_the_message_frame(scene, tmp_path):
    depth, _ = scene
    bag = write_bag(tmp_path / "run", [("/points", cloud_message(depth))], StoragePlugin.MCAP) / "run.mcap"
    out = tmp_path / "g.json"
    assert main(["detect", str(bag), "--format", "moveit", "-o", str(out), "--quiet"]) == 0  # a bare .mcap file
    frames = {m["grasp_pose"]["header"]["frame_id"] for m in json.loads(out.read_text())}
    assert frames == {"camera_depth_optical_frame"}


def bad_cloud(depth, **changes):
    msg = cloud_message(depth)
    for k, v in changes.items():
        setattr(msg, k, v)
    return msg


@pytest.mark.parametrize("args, make, message", [
    (["--topic", "/nope"], lambda d: [("/points", cloud_message(d))], "has no topic '/nope' (topics: /points (PointCloud2))"),
    (["--index", "3"], lambda d: [("/points", cloud_message(d))], "holds 1 messages on '/points'; --index must be in [0, 0]"),
    ([], lambda d: [("/a", cloud_message(d)), ("/b", cloud_message(d))], "holds 2 PointCloud2 or Image topics; choose one"),
    ([], lambda d: [("/points", bad_cloud(d, data=cloud_message(d).data[:1000]))], "is truncated"),
    ([], lambda d: [("/points", bad_cloud(d, point_step=8))], "does not fit in a point of point_step 8 bytes"),
    ([], lambda d: [("/points", bad_cloud(d, width=10**5, height=10**4))], "more than the limit"),
    ([], lambda d: [("/image", image_message(d))], "needs intrinsics: pass --intrinsics"),
    ([], lambda d: [("/camera_info", info_message(width=64)), ("/image", image_message(d))], "is for 64 x 240 images"),
    (["--topic", "/camera_info"], lambda d: [("/camera_info", info_message())], "normalgrasp reads"),
])
def test_bad_bags_end_in_one_line(scene, tmp_path, capsys, args, make, message):
    depth, _ = scene
    bag = write_bag(tmp_path / "run", make(depth))
    assert main(["detect", str(bag), "-o", str(tmp_path / "g.json"), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "g.json").exists()


def test_a_corrupt_bag_file_ends_in_one_line(tmp_path, capsys):
    bag = tmp_path / "run.mcap"
    bag.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    assert main(["detect", str(bag), "-o", str(tmp_path / "g.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"normalgrasp: error: bag '{bag}' could not be read") and err.count("\n") == 1, err


@pytest.mark.parametrize("args, message", [(["--topic", "/points"], "--topic and --index are for ROS bag inputs"),
                                           (["--index", "0"], "--topic and --index are for ROS bag inputs"),
                                           (["--frame-id", "base"], "--frame-id names the frame of --format moveit")])
def test_bag_and_moveit_options_are_refused_where_they_mean_nothing(tmp_path, capsys, args, message):
    cloud = tmp_path / "c.npy"
    np.save(cloud, np.zeros((20, 3)))
    assert main(["detect", str(cloud), *args]) == 3
    assert message in capsys.readouterr().err
