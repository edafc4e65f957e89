"""--format moveit: moveit_msgs/Grasp messages that ROS 2's serializer accepts, with poses of the
end-effector's parent link."""

import json

import numpy as np
import pytest

from normalgrasp import detect, load_config
from normalgrasp.errors import ConfigError
from normalgrasp.frames import matrix_from_quaternion_wxyz
from normalgrasp.gripper import gripper_from_toml, load_gripper
from normalgrasp.moveit import grasp_messages, tcp_offset_matrix, write_moveit
from normalgrasp.scenes import box_on_table

# moveit_msgs (BSD-3-Clause), msg/GripperTranslation.msg and msg/Grasp.msg, without their comments
GRIPPER_TRANSLATION_MSG = """
geometry_msgs/Vector3Stamped direction
float32 desired_distance
float32 min_distance
"""
GRASP_MSG = """
string id
trajectory_msgs/JointTrajectory pre_grasp_posture
trajectory_msgs/JointTrajectory grasp_posture
geometry_msgs/PoseStamped grasp_pose
float64 grasp_quality
GripperTranslation pre_grasp_approach
GripperTranslation post_grasp_retreat
GripperTranslation post_place_retreat
float32 max_contact_force
string[] allowed_touch_objects
"""


VIEW = (0.5, 0.0, 0.6)  # the camera position of the world-frame box scene


@pytest.fixture(scope="module")
def franka_result():
    points, normals = box_on_table(size=(0.05, 0.06, 0.10))
    return detect(points, normals, config=load_config(gripper="franka"), viewpoint_world=VIEW)


def typestore():
    rosbags = pytest.importorskip("rosbags", reason="rosbags is not installed: pip install 'normalgrasp[ros]'")
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    del rosbags
    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    types.update(get_types_from_msg(GRIPPER_TRANSLATION_MSG, "moveit_msgs/msg/GripperTranslation"))
    types.update(get_types_from_msg(GRASP_MSG, "moveit_msgs/msg/Grasp"))
    store.register(types)
    return store


def to_message(store, msgtype, value):
    """A rosbags message of ``msgtype`` from a dict holding exactly its fields, each of the right kind."""
    from rosbags.typesys.store import Nodetype

    fields = store.fielddefs[msgtype][1]
    assert set(value) == {name for name, _ in fields}, f"{msgtype}: fields {sorted(value)}"

    def convert(desc, v):
        kind, detail = desc
        if kind == Nodetype.NAME:
            return to_message(store, detail, v)
        if kind == Nodetype.BASE:
            if detail[0] == "string":
                assert isinstance(v, str)
                return v
            assert isinstance(v, (int, float)) and not isinstance(v, bool)
            return float(v) if detail[0].startswith("float") else int(v)
        sub = detail[0]
        assert isinstance(v, list)
        if sub[0] == Nodetype.BASE and sub[1][0] != "string":
            return np.array(v, dtype=sub[1][0])
        return [convert(sub, x) for x in v]

    return store.types[msgtype](**{name: convert(desc, value[name]) for name, desc in fields})


def to_dict(msg):
    out = {}
    for name in msg.__dataclass_fields__:
        if name == "__msgtype__":
            continue
        v = getattr(msg, name)
        if hasattr(v, "__dataclass_fields__"):
            v = to_dict(v)
        elif isinstance(v, np.ndarray):
            v = v.tolist()
        elif isinstance(v, list):
            v = [to_dict(x) if hasattr(x, "__dataclass_fields__") else x for x in v]
        out[name] = v
    return out


def test_every_grasp_round_trips_through_cdr(franka_result, tmp_path):
    store = typestore()
    assert len(franka_result) >= 3
    path = tmp_path / "grasps.json"
    write_moveit(franka_result, path, frame_id="panda_link0")
    messages = json.loads(path.read_text())
    assert len(messages) == len(franka_result)
    for message in messages:
        cdr = store.serialize_cdr(to_message(store, "moveit_msgs/msg/Grasp", message), "moveit_msgs/msg/Grasp")
        back = to_dict(store.deserialize_cdr(cdr, "moveit_msgs/msg/Grasp"))
        _close(back, message)


def _close(a, b):
    """Equal dicts up to float32 rounding (desired_distance, min_distance are float32)."""
    if isinstance(b, dict):
        assert set(a) == set(b)
        for k in b:
            _close(a[k], b[k])
    elif isinstance(b, list):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _close(x, y)
    elif isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-6, abs=1e-9)
    else:
        assert a == b


def test_yaml_and_json_hold_the_same_messages(franka_result, tmp_path):
    yaml = pytest.importorskip("yaml", reason="PyYAML is not installed: pip install 'normalgrasp[ros]'")
    write_moveit(franka_result, tmp_path / "g.yaml")
    write_moveit(franka_result, tmp_path / "g.json")
    assert yaml.safe_load((tmp_path / "g.yaml").read_text()) == json.loads((tmp_path / "g.json").read_text())


def test_grasp_pose_is_the_parent_link_and_postures_follow_the_map(franka_result):
    g = franka_result.config.gripper
    messages = grasp_messages(franka_result, "panda_link0")
    for r, m in enumerate(messages):
        pose = m["grasp_pose"]["pose"]
        q = pose["orientation"]
        link2world = np.eye(4)
        link2world[:3, :3] = matrix_from_quaternion_wxyz([q["w"], q["x"], q["y"], q["z"]])
        link2world[:3, 3] = [pose["position"][a] for a in "xyz"]
        gripper2world = franka_result.grasps2world[r]
        # the grasp centre is 0.1034 m along the link's z, and the fingers close along the hand's y,
        # which is the link's axes turned -45 degrees about z (franka_description)
        np.testing.assert_allclose(link2world[:3, 3] + 0.1034 * link2world[:3, 2], gripper2world[:3, 3], atol=1e-9)
        c, s = np.cos(-np.pi / 4), np.sin(-np.pi / 4)
        hand_y = link2world[:3, :3] @ np.array([-s, c, 0.0])
        np.testing.assert_allclose(hand_y, gripper2world[:3, 0], atol=1e-9)
        np.testing.assert_allclose(link2world[:3, 2], gripper2world[:3, 2], atol=1e-9)
        assert m["grasp_pose"]["header"]["frame_id"] == "panda_link0"
        assert m["pre_grasp_posture"]["joint_names"] == ["panda_finger_joint1", "panda_finger_joint2"]
        np.testing.assert_allclose(m["pre_grasp_posture"]["points"][0]["positions"], [franka_result.openings[r] / 2] * 2)
        np.testing.assert_allclose(m["grasp_posture"]["points"][0]["positions"], [franka_result.widths[r] / 2] * 2)
        approach = m["pre_grasp_approach"]
        np.testing.assert_allclose([approach["direction"]["vector"][a] for a in "xyz"], gripper2world[:3, 2])
        assert approach["desired_distance"] == franka_result.config.collision.approach_distance
        retreat = m["post_grasp_retreat"]["direction"]["vector"]
        np.testing.assert_allclose([retreat[a] for a in "xyz"], -gripper2world[:3, 2])
        assert m["grasp_quality"] == pytest.approx(franka_result.confidences[r])
        assert m["id"] == f"grasp_{r + 1}"
    assert g.tcp_offset[2] == 0.1034


def test_tcp_offset_matrix_is_urdf_rpy():
    T = tcp_offset_matrix([0.1, 0.2, 0.3, 0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(T[:3, 0], [0, 1, 0], atol=1e-12)  # yaw turns x onto y
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.2, 0.3])
    T = tcp_offset_matrix([0, 0, 0, np.pi / 2, 0.0, np.pi / 2])  # roll first, then yaw, about fixed axes
    np.testing.assert_allclose(T[:3, 1], [0, 0, 1], atol=1e-12)


def test_presets_carry_their_joints_and_the_others_none():
    assert load_gripper("robotiq-2f85").finger_joints == ("robotiq_85_left_knuckle_joint",)
    np.testing.assert_allclose(load_gripper("robotiq-2f85").joint_positions([0.085, 0.0]), [[0.0], [0.8]])
    for name in ("thesis", "short"):
        g = load_gripper(name)
        assert g.finger_joints == () and g.tcp_offset == (0.0,) * 6


GEOMETRY = """
name = "mine"
max_opening = 0.08
pad_width = 0.02
pad_height = 0.02
finger_thickness = 0.008
finger_depth = 0.02
finger_length = 0.04
palm_size = [0.15, 0.07, 0.09]
"""


@pytest.mark.parametrize("extra, message", [
    ('tcp_offset = [0, 0, 0.1]', "six numbers"),
    ('finger_joints = ["a"]', "give both or neither"),
    ('finger_joints = ["a"]\nfinger_joint_map = [[0.0, 0.0], [0.05, 0.02]]', "at least max_opening"),
    ('finger_joints = ["a", "b"]\nfinger_joint_map = [[0.0, 0.0], [0.08, 0.02]]', "rows [opening, a, b] of 3 numbers"),
    ('finger_joints = ["a", "a"]\nfinger_joint_map = [[0.0, 0.0, 0.0], [0.08, 0.02, 0.02]]', "distinct joint names"),
])
def test_robot_fields_are_checked(extra, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        gripper_from_toml(GEOMETRY + extra, "mine.toml")


def test_robot_fields_are_optional_and_geometry_fields_are_not():
    assert gripper_from_toml(GEOMETRY, "mine.toml").finger_joints == ()
    with pytest.raises(ConfigError, match="fields missing: finger_length"):
        gripper_from_toml(GEOMETRY.replace("finger_length = 0.04\n", ""), "mine.toml")


def test_cli_moveit_format(tmp_path):
    from normalgrasp.cli import main

    points, normals = box_on_table(size=(0.05, 0.06, 0.10))
    cloud = tmp_path / "box.npy"
    np.save(cloud, np.concatenate([points, normals], axis=1))
    out = tmp_path / "grasps.json"
    assert main(["detect", str(cloud), "--gripper", "franka", "--format", "moveit", "-o", str(out), "--quiet",
                 "--viewpoint", *map(str, VIEW)]) == 0
    messages = json.loads(out.read_text())
    assert len(messages) == 10
    assert {m["grasp_pose"]["header"]["frame_id"] for m in messages} == {"world"}
    assert messages[0]["pre_grasp_posture"]["joint_names"] == ["panda_finger_joint1", "panda_finger_joint2"]
    assert main(["detect", str(cloud), "--format", "moveit", "-o", str(tmp_path / "g.npy"), "--quiet"]) == 2
    assert not (tmp_path / "g.npy").exists()
