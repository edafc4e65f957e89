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

:class:`Hand` is the one model of the hand built from these numbers: the five boxes, the
volumes the collision test checks (the fingers swept from the opening in to the contacts, the
palm extended back along the approach, both grown by the clearance margins), the line drawing
the pictures show, and :func:`box_corners`. Collision, the viewers and the simulated hand and
random planner all take their boxes from it.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .configfile import checked, parse_toml, read_toml_text
from .errors import ConfigError

PRESETS = ("thesis", "short", "franka", "robotiq-2f85")
OPTIONAL = ("tcp_offset", "finger_joints", "finger_joint_map")  # fields a gripper file may leave out
BOX_NAMES = ("palm", "finger_left", "finger_right", "pad_left", "pad_right")
CHECKED_NAMES = ("palm", "finger_left", "finger_right")  # the volumes of Hand.checked
CORNER_SIGNS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))  # (8, 3): x slowest, z fastest
OUTLINE_SEGMENTS = ("finger_left", "finger_right", "palm_bar", "wrist")
WRIST_FRACTION = 0.5  # the wrist stem of the outline is this fraction of the palm's depth (z) long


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

    @property
    def hand(self) -> "Hand":
        """The :class:`Hand` of this gripper: its boxes and checked volumes."""
        return Hand(self)

    def boxes(self, opening: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The five boxes at ``opening`` (:meth:`Hand.boxes`)."""
        return self.hand.boxes(opening)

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
    return gripper_from_toml(read_toml_text(path), str(path))


def gripper_from_toml(text: str, source: str) -> GripperGeometry:
    """Parse a gripper TOML text (the fields at top level or in a ``[gripper]`` table)."""
    data = parse_toml(text, source)
    return gripper_from_dict(data.get("gripper", data), f"gripper '{source}'")


def gripper_from_dict(data: dict, where: str) -> GripperGeometry:
    """A gripper from every field of :class:`GripperGeometry` (the :data:`OPTIONAL` ones may be
    left out: they take their documented defaults); unknown or missing fields and values of the
    wrong type are refused by name (in a message starting with ``where``), so no geometry field
    silently takes the thesis gripper's value."""
    values = checked(GripperGeometry, data, where)
    missing = [f.name for f in dataclasses.fields(GripperGeometry) if f.name not in values and f.name not in OPTIONAL]
    if missing:
        raise ConfigError(f"{where}: fields missing: {', '.join(missing)} (a gripper gives every field)")
    return GripperGeometry(**values)


def box_corners(centres: np.ndarray, halves: np.ndarray) -> np.ndarray:
    """The 8 corners ``(..., 8, 3)`` of boxes of ``centres (..., 3)`` and half sizes ``halves
    (..., 3)``, in the boxes' own frame: corner ``i`` has the signs of :data:`CORNER_SIGNS` ``[i]``."""
    return np.asarray(centres)[..., None, :] + CORNER_SIGNS * np.asarray(halves)[..., None, :]


@dataclass(frozen=True)
class Hand:
    """The hand of ``gripper`` as boxes in the gripper frame (metres; x closing, z approach,
    origin between the pads at the pads' centre).

    ``params`` below is the collision stage's :class:`~normalgrasp.collision.CollisionParams`
    (its ``approach_distance``, ``sweep_tolerance``, margins and ``plane_clearance``).
    """

    gripper: GripperGeometry

    def boxes(self, opening: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The five boxes at ``opening`` as ``name -> (centre (3,), size (3,))``, in
        :data:`BOX_NAMES` order (see the module docstring)."""
        g = self.gripper
        t, L, ph = g.finger_thickness, g.finger_length, g.pad_height
        xo = 0.5 * (opening + t)
        zf = -0.5 * (ph + L)
        palm = np.array(g.palm_size)
        return {
            "palm": (np.array([0.0, 0.0, g.palm_front_z - 0.5 * palm[2]]), palm),
            "finger_left": (np.array([-xo, 0.0, zf]), np.array([t, g.finger_depth, L])),
            "finger_right": (np.array([xo, 0.0, zf]), np.array([t, g.finger_depth, L])),
            "pad_left": (np.array([-xo, 0.0, 0.0]), np.array([t, g.pad_width, ph])),
            "pad_right": (np.array([xo, 0.0, 0.0]), np.array([t, g.pad_width, ph])),
        }

    def corners(self, openings: np.ndarray) -> np.ndarray:
        """``(k, 5, 8, 3)`` corners of the five boxes (:data:`BOX_NAMES` order) at each of ``openings (k,)``."""
        out = np.zeros((len(openings), len(BOX_NAMES), 8, 3))
        for i, opening in enumerate(openings):
            boxes = self.boxes(float(opening))
            out[i] = box_corners(np.stack([boxes[n][0] for n in BOX_NAMES]), 0.5 * np.stack([boxes[n][1] for n in BOX_NAMES]))
        return out

    def checked(self, widths: np.ndarray, openings: np.ndarray, params, margins: bool = True, offsets=None):
        """Centres and half sizes ``(n, 3, 3)`` of the volumes the collision test checks
        (:data:`CHECKED_NAMES`) for contacts ``widths (n,)`` apart and the fingers opened to
        ``openings (n,)``, the contacts' midpoint ``offsets (n,)`` (m, default 0) short of the grasp
        centre along the closing axis (the centre lies that far towards the right pad,
        :func:`~normalgrasp.contacts.centre_offset`): the palm extended back along the approach by ``approach_distance``, and
        each finger (body and pad) swept from its open position in to ``sweep_tolerance`` short
        of its contact, from the fingertips back to the palm. ``margins``: grown by the clearance
        margins, the palm by ``palm_margin`` all round, the fingers by ``finger_margin`` beside (y)
        and ahead of them (z, the fingertips) and by ``pad_back_margin`` behind the pads (outward
        x), their inner faces staying at the contacts; ``margins=False``: the hand itself."""
        g = self.gripper
        n = len(widths)
        t, ph = g.finger_thickness, g.pad_height
        palm = np.asarray(g.palm_size)
        front = g.palm_front_z
        centres = np.zeros((n, 3, 3))
        halves = np.zeros((n, 3, 3))
        palm_depth = palm[2] + params.approach_distance
        centres[:, 0] = [0.0, 0.0, front - 0.5 * palm_depth]
        halves[:, 0] = [0.5 * palm[0], 0.5 * palm[1], 0.5 * palm_depth]
        outer = 0.5 * openings + t
        offsets = np.zeros(n) if offsets is None else np.asarray(offsets, dtype=float)
        finger_z = 0.5 * (0.5 * ph + front)
        for box, sign in ((1, -1.0), (2, 1.0)):  # left, right: the contact lies 0.5 w - sign offset from the centre
            inner = 0.5 * widths - sign * offsets + params.sweep_tolerance
            centres[:, box] = np.stack([sign * 0.5 * (outer + inner), np.zeros(n), np.full(n, finger_z)], axis=1)
            halves[:, box] = np.stack([0.5 * (outer - inner), np.full(n, 0.5 * max(g.finger_depth, g.pad_width)),
                                       np.full(n, 0.5 * (0.5 * ph - front))], axis=1)
        if margins:
            palm_margin, finger, back = params.palm_margin, params.finger_margin, params.pad_back_margin
            halves[:, 0] += palm_margin
            halves[:, 1:, 0] += 0.5 * back
            halves[:, 1:, 1] += finger
            halves[:, 1:, 2] += 0.5 * finger
            centres[:, 1, 0] -= 0.5 * back
            centres[:, 2, 0] += 0.5 * back
            centres[:, 1:, 2] += 0.5 * finger
        return centres, halves

    def open(self, openings: np.ndarray, params):
        """Centres and half sizes ``(n, 3, 3)`` of the hand on its way in: the checked volumes
        without margins with both fingers held open at ``openings (n,)``."""
        openings = np.asarray(openings, dtype=float)
        return self.checked(openings - 2 * params.sweep_tolerance, openings, params, margins=False)

    @staticmethod
    def plane_clearances(params) -> np.ndarray:
        """``(3,)`` how far (m) above the table plane each volume of :meth:`checked` must stay:
        the palm its margin (at least ``plane_clearance``), the fingers ``plane_clearance``."""
        return np.array([max(params.plane_clearance, params.palm_margin), params.plane_clearance, params.plane_clearance])

    def outline(self, openings: np.ndarray) -> np.ndarray:
        """The hand as a line drawing at each of ``openings (k,)``, as GPD and graspnetAPI draw
        hands: ``(k, 4, 2, 3)`` segment end points in the gripper frame, in :data:`OUTLINE_SEGMENTS`
        order. The fingers' centre lines run from the fingertips ``(-+(opening + finger_thickness) / 2,
        0, fingertip_z)`` back to the palm's front face (``z = palm_front_z``); the palm bar joins
        them there, left to right; the wrist runs from the bar's middle back along -z for
        :data:`WRIST_FRACTION` of the palm's depth."""
        g = self.gripper
        x = 0.5 * (np.asarray(openings, dtype=float) + g.finger_thickness)  # (k,) finger centre lines
        front, tip = g.palm_front_z, g.fingertip_z
        local = np.zeros((len(x), len(OUTLINE_SEGMENTS), 2, 3))
        local[:, 0, :, 0], local[:, 0, :, 2] = -x[:, None], (tip, front)
        local[:, 1, :, 0], local[:, 1, :, 2] = x[:, None], (tip, front)
        local[:, 2, :, 0], local[:, 2, :, 2] = np.stack([-x, x], axis=1), front
        local[:, 3, :, 2] = (front, front - WRIST_FRACTION * g.palm_size[2])
        return local
