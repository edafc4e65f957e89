"""Grasps as ``moveit_msgs/msg/Grasp`` messages, written as YAML or JSON with the message's field names.

Each grasp of a :class:`~normalgrasp.pipeline.GraspResult` becomes one message (a plain dict, as
``ros2 topic echo`` prints one and ``rosidl_runtime_py.set_message_fields`` reads one):

* ``grasp_pose``: the pose of the end-effector's parent link, ``gripper2world @ inv(tcp_offset)``
  (the gripper's ``tcp_offset``, :mod:`normalgrasp.gripper`), in ``frame_id``;
* ``pre_grasp_posture`` / ``grasp_posture``: the gripper's ``finger_joints`` at the grasp's
  ``opening`` / at its ``width`` (the contacts; a position-controlled hand that should squeeze
  needs a map that reaches below the width), through ``finger_joint_map``;
* ``pre_grasp_approach``: along the approach axis (in ``frame_id``), ``desired_distance`` the
  detector's collision-checked ``approach_distance``, ``min_distance`` half of it;
  ``post_grasp_retreat``: the same distances back along ``-approach``; ``post_place_retreat``
  is left empty (the place location gives its own);
* ``grasp_quality``: the calibrated ``confidence`` (the simulated benchmark's success rate for
  grasps like this one, :mod:`normalgrasp.confidence`); ``id``: ``grasp_<rank>``.

Quaternions are ``(x, y, z, w)`` here, as geometry_msgs has them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .errors import InputError
from .frames import invert_transform, quaternion_wxyz_from_matrix

SUFFIXES = (".yaml", ".yml", ".json")
POSTURE_SECONDS = 0.5  # time_from_start of each posture's one point, as in MoveIt's pick-and-place tutorial
MIN_DISTANCE_FRACTION = 0.5  # min_distance of the approach and the retreat, as a fraction of desired_distance


def tcp_offset_matrix(offset) -> np.ndarray:
    """The 4x4 ``gripper2link`` of a ``tcp_offset`` ``[x, y, z, roll, pitch, yaw]`` (URDF: fixed axes x, y, z)."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", offset[3:]).as_matrix()
    T[:3, 3] = offset[:3]
    return T


def _header(frame_id: str) -> dict:
    return {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame_id}


def _posture(joints, positions) -> dict:
    seconds, fraction = divmod(POSTURE_SECONDS, 1.0)
    point = {"positions": [float(p) for p in positions], "velocities": [], "accelerations": [], "effort": [],
             "time_from_start": {"sec": int(seconds), "nanosec": int(round(fraction * 1e9))}}
    return {"header": _header(""), "joint_names": list(joints), "points": [point] if joints else []}


def _translation(frame_id: str, direction, distance: float) -> dict:
    return {"direction": {"header": _header(frame_id), "vector": dict(zip("xyz", (float(v) for v in direction)))},
            "desired_distance": float(distance), "min_distance": float(MIN_DISTANCE_FRACTION * distance)}


def grasp_messages(result, frame_id: str = "world") -> list:
    """One ``moveit_msgs/msg/Grasp`` dict per grasp of ``result``, best first; poses in ``frame_id``
    (the frame of ``result.grasps2world``: the camera's unless a camera2world was given)."""
    g = result.config.gripper
    link2gripper = invert_transform(tcp_offset_matrix(g.tcp_offset))
    links2world = result.grasps2world @ link2gripper if len(result) else np.zeros((0, 4, 4))
    quats = quaternion_wxyz_from_matrix(links2world[:, :3, :3]) if len(result) else np.zeros((0, 4))
    distance = result.config.collision.approach_distance
    pre, grip = g.joint_positions(result.openings), g.joint_positions(result.widths)
    confidences = result.confidences
    empty = _translation("", (0.0, 0.0, 0.0), 0.0)
    messages = []
    for r in range(len(result)):
        approach = result.grasps2world[r, :3, 2]
        w, x, y, z = quats[r]
        messages.append({
            "id": f"grasp_{r + 1}",
            "pre_grasp_posture": _posture(g.finger_joints, pre[r]),
            "grasp_posture": _posture(g.finger_joints, grip[r]),
            "grasp_pose": {"header": _header(frame_id), "pose": {
                "position": dict(zip("xyz", (float(v) for v in links2world[r, :3, 3]))),
                "orientation": {"x": float(x), "y": float(y), "z": float(z), "w": float(w)}}},
            "grasp_quality": float(confidences[r]),
            "pre_grasp_approach": _translation(frame_id, approach, distance),
            "post_grasp_retreat": _translation(frame_id, -approach, distance),
            "post_place_retreat": empty,
            "max_contact_force": 0.0,
            "allowed_touch_objects": [],
        })
    return messages


def write_moveit(result, path, frame_id: str = "world") -> None:
    """Write :func:`grasp_messages` as a YAML (``.yaml``, ``.yml``; needs PyYAML) or JSON (``.json``)
    list, atomically."""
    from .io import write_atomic

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(f"output '{path}': --format moveit writes {', '.join(SUFFIXES)}, not '{suffix or 'no suffix'}'")
    messages = grasp_messages(result, frame_id)
    if suffix == ".json":
        text = json.dumps(messages, indent=1, allow_nan=False) + "\n"
    else:
        from .errors import require

        yaml = require("yaml", "ros")
        text = yaml.safe_dump(messages, sort_keys=False, default_flow_style=None)
    write_atomic(path, lambda f: f.write(text.encode()))

