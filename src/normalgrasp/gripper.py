"""The parallel-jaw gripper model of thesis section 3.3.2: five oriented boxes.

All lengths are metres, in the gripper frame of :mod:`normalgrasp.frames`
(origin between the pads, x closing, z approach). For an opening ``o``:

==============  ==========================================  ===========================
box             centre (x, y, z)                            size (x, y, z)
==============  ==========================================  ===========================
pad_left        (-(o + t)/2, 0, 0)                           (t, pad_width, pad_height)
pad_right       (+(o + t)/2, 0, 0)                           (t, pad_width, pad_height)
finger_left     (-(o + t)/2, 0, -(pad_height + L)/2)         (t, finger_depth, L)
finger_right    (+(o + t)/2, 0, -(pad_height + L)/2)         (t, finger_depth, L)
palm            (0, 0, -(pad_height/2 + L + palm_z/2))       palm_size
==============  ==========================================  ===========================

with ``t = finger_thickness`` and ``L = finger_length``. The pads are the fingertips;
the finger bodies join them to the palm.

Three optional fields tell a robot how to execute a grasp (:mod:`normalgrasp.moveit`); a
gripper file may leave them out, and only the MoveIt export reads them:

* ``tcp_offset = [x, y, z, roll, pitch, yaw]`` (metres, radians; URDF's fixed-axis
  roll-pitch-yaw): the pose of normalgrasp's grasp frame in the frame of the end-effector's
  parent link (the flange link MoveIt calls ``parent_link``), so that
  ``link2world = gripper2world @ inv(tcp_offset)``. Default: all zeros (the grasp frame itself).
* ``finger_joints = ["joint", ...]``: the hand's joint names for the pre-grasp and grasp
  postures. Default: none (postures without joints).
* ``finger_joint_map = [[width, q1, q2, ...], ...]``: the joint positions at each opening
  between the pads (m), one row per opening, widths increasing from 0 to at least
  ``max_opening``; positions in between are interpolated linearly. Needed with ``finger_joints``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import ConfigError

PRESETS = ("thesis", "short", "franka", "robotiq-2f85")
OPTIONAL = ("tcp_offset", "finger_joints", "finger_joint_map")  # fields a gripper file may leave out


@dataclass(frozen=True)
class GripperGeometry:
    """Dimensions of a parallel-jaw gripper, metres.

    Parameters
    ----------
    max_opening : float
        Largest distance between the pads' inner faces.
    pad_width, pad_height : float
        Size of a pad's contact face along y (across the finger) and z (along the approach).
    finger_thickness : float
        Thickness of a finger (pad and body) along the closing axis x.
    finger_depth : float
        Size of a finger body along y.
    finger_length : float
        Length of a finger body along z, from the pad back to the palm.
    palm_size : (3,) float
        Size of the palm box along x, y, z.
    tcp_offset : (6,) float
        Pose of the grasp frame in the end-effector parent link: x, y, z (m), roll, pitch, yaw (rad).
    finger_joints : tuple of str
        The hand's joint names; empty for none.
    finger_joint_map : ((m, 1 + len(finger_joints)) float
        Rows of (opening between the pads in m, joint positions); see the module docstring.
    """

    name: str = "thesis"
    max_opening: float = 0.10
    pad_width: float = 0.0175
    pad_height: float = 0.0175
    finger_thickness: float = 0.0075
    finger_depth: float = 0.0175
    finger_length: float = 0.0475
    palm_size: tuple = (0.21, 0.04, 0.08)
    tcp_offset: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    finger_joints: "tuple[str, ...]" = ()
    finger_joint_map: "tuple[tuple[float, ...], ...]" = ()

    def __post_init__(self):
        palm = tuple(float(v) for v in np.ravel(self.palm_size))
        object.__setattr__(self, "palm_size", palm)
        for field in dataclasses.fields(self):
            if field.name in ("name", "palm_size") + OPTIONAL:
                continue
            value = getattr(self, field.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"gripper field '{field.name}' must be a positive number of metres, got {value!r}")
            if value > 1.0:
                raise ConfigError(f"gripper field '{field.name}' = {value} m is over 1 m; lengths are in metres")
        if len(palm) != 3 or not all(math.isfinite(v) and 0 < v <= 1.0 for v in palm):
            raise ConfigError(f"gripper field 'palm_size' must be three positive lengths in metres, got {self.palm_size!r}")
        if palm[0] < self.max_opening + 2 * self.finger_thickness:
            raise ConfigError(
                f"gripper field 'palm_size' x = {palm[0]} m must span the open fingers "
                f"(max_opening + 2 finger_thickness = {self.max_opening + 2 * self.finger_thickness:.4f} m)"
            )
        self._check_robot_fields()

    def _check_robot_fields(self):
        """tcp_offset, finger_joints and finger_joint_map: types, lengths, a map that spans the stroke."""
        offset = self.tcp_offset
        if not isinstance(offset, (list, tuple)) or len(offset) != 6 or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in offset):
            raise ConfigError(f"gripper field 'tcp_offset' must be six numbers [x, y, z, roll, pitch, yaw] (m, rad), "
                              f"got {offset!r}")
        if max(abs(v) for v in offset[:3]) > 1.0:
            raise ConfigError(f"gripper field 'tcp_offset' translation {list(offset[:3])} is over 1 m; lengths are in metres")
        object.__setattr__(self, "tcp_offset", tuple(float(v) for v in offset))
        joints = self.finger_joints
        if not isinstance(joints, (list, tuple)) or not all(isinstance(j, str) and j.strip() for j in joints) \
                or len(set(joints)) != len(joints):
            raise ConfigError(f"gripper field 'finger_joints' must be a list of distinct joint names, got {joints!r}")
        object.__setattr__(self, "finger_joints", tuple(joints))
        rows = self.finger_joint_map
        if not joints and not rows:
            object.__setattr__(self, "finger_joint_map", ())
            return
        if not joints or not rows:
            raise ConfigError("gripper fields 'finger_joints' and 'finger_joint_map' go together: give both or neither")
        width = 1 + len(joints)
        if not isinstance(rows, (list, tuple)) or len(rows) < 2 or not all(
                isinstance(r, (list, tuple)) and len(r) == width and all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in r)
                for r in rows):
            raise ConfigError(f"gripper field 'finger_joint_map' must be at least two rows [opening, "
                              f"{', '.join(joints)}] of {width} numbers, got {rows!r}")
        table = tuple(tuple(float(v) for v in r) for r in rows)
        openings = [r[0] for r in table]
        if any(b <= a for a, b in zip(openings, openings[1:])) or openings[0] > 0 or openings[-1] < self.max_opening:
            raise ConfigError(f"gripper field 'finger_joint_map': the openings {openings} must increase from 0 to at "
                              f"least max_opening = {self.max_opening} m")
        object.__setattr__(self, "finger_joint_map", table)

    def joint_positions(self, openings) -> np.ndarray:
        """``(k, len(finger_joints))`` joint positions at ``openings (k,)`` m, from ``finger_joint_map``."""
        openings = np.atleast_1d(np.asarray(openings, dtype=float))
        if not self.finger_joints:
            return np.zeros((len(openings), 0))
        table = np.array(self.finger_joint_map)
        return np.stack([np.interp(openings, table[:, 0], table[:, 1 + j]) for j in range(len(self.finger_joints))],
                        axis=1)

    @property
    def fingertip_z(self) -> float:
        """z of the fingertips in the gripper frame (the pads' front edge)."""
        return 0.5 * self.pad_height

    @property
    def palm_front_z(self) -> float:
        """z of the palm's front face in the gripper frame."""
        return -(0.5 * self.pad_height + self.finger_length)

    def boxes(self, opening: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The five boxes at ``opening`` as ``name -> (centre (3,), size (3,))`` in the gripper frame."""
        t, L, ph = self.finger_thickness, self.finger_length, self.pad_height
        xo = 0.5 * (opening + t)
        zf = -0.5 * (ph + L)
        palm = np.array(self.palm_size)
        return {
            "palm": (np.array([0.0, 0.0, self.palm_front_z - 0.5 * palm[2]]), palm),
            "finger_left": (np.array([-xo, 0.0, zf]), np.array([t, self.finger_depth, L])),
            "finger_right": (np.array([xo, 0.0, zf]), np.array([t, self.finger_depth, L])),
            "pad_left": (np.array([-xo, 0.0, 0.0]), np.array([t, self.pad_width, ph])),
            "pad_right": (np.array([xo, 0.0, 0.0]), np.array([t, self.pad_width, ph])),
        }

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for name in ("palm_size", "tcp_offset", "finger_joints"):
            d[name] = list(d[name])
        d["finger_joint_map"] = [list(row) for row in self.finger_joint_map]
        return d


def load_gripper(spec: "str | Path | GripperGeometry | None" = None) -> GripperGeometry:
    """A gripper from a preset name (``thesis``, ``short``, ``franka``, ``robotiq-2f85``) or a TOML file.

    The TOML file holds every field of :class:`GripperGeometry` at top level (metres); the
    optional ones (:data:`OPTIONAL`) may be left out.
    """
    if spec is None:
        spec = "thesis"
    if isinstance(spec, GripperGeometry):
        return spec
    spec = str(spec)
    if spec in PRESETS:
        text = resources.files("normalgrasp").joinpath(f"grippers/{spec}.toml").read_text()
        return gripper_from_toml(text, spec)
    path = Path(spec)
    if not path.is_file():
        raise ConfigError(f"gripper '{spec}' is neither a preset ({', '.join(PRESETS)}) nor a readable TOML file")
    from .config import read_toml_text

    return gripper_from_toml(read_toml_text(path), str(path))


def gripper_from_toml(text: str, source: str) -> GripperGeometry:
    """Parse a gripper TOML text (the fields at top level or in a ``[gripper]`` table)."""
    from .config import parse_toml

    data = parse_toml(text, source)
    return gripper_from_dict(data.get("gripper", data), f"gripper '{source}'")


def gripper_from_dict(data: dict, where: str) -> GripperGeometry:
    """A gripper from every field of :class:`GripperGeometry` (the :data:`OPTIONAL` ones may be
    left out: they take their documented defaults); unknown or missing fields and values of the
    wrong type are refused by name (in a message starting with ``where``), so no geometry field
    silently takes the thesis gripper's value."""
    from .config import checked

    values = checked(GripperGeometry, data, where)
    missing = [f.name for f in dataclasses.fields(GripperGeometry) if f.name not in values and f.name not in OPTIONAL]
    if missing:
        raise ConfigError(f"{where}: fields missing: {', '.join(missing)} (a gripper gives every field)")
    return GripperGeometry(**values)
