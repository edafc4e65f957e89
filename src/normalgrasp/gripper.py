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
    """

    name: str = "thesis"
    max_opening: float = 0.10
    pad_width: float = 0.0175
    pad_height: float = 0.0175
    finger_thickness: float = 0.0075
    finger_depth: float = 0.0175
    finger_length: float = 0.0475
    palm_size: tuple = (0.21, 0.04, 0.08)

    def __post_init__(self):
        palm = tuple(float(v) for v in np.ravel(self.palm_size))
        object.__setattr__(self, "palm_size", palm)
        for field in dataclasses.fields(self):
            if field.name in ("name", "palm_size"):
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
        d["palm_size"] = list(self.palm_size)
        return d


def load_gripper(spec: "str | Path | GripperGeometry | None" = None) -> GripperGeometry:
    """A gripper from a preset name (``thesis``, ``short``, ``franka``, ``robotiq-2f85``) or a TOML file.

    The TOML file holds every field of :class:`GripperGeometry` at top level (metres).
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
    """A gripper from every field of :class:`GripperGeometry`; unknown or missing fields and
    values of the wrong type are refused by name (in a message starting with ``where``), so no
    field silently takes the thesis gripper's value."""
    from .config import checked

    values = checked(GripperGeometry, data, where)
    missing = [f.name for f in dataclasses.fields(GripperGeometry) if f.name not in values]
    if missing:
        raise ConfigError(f"{where}: fields missing: {', '.join(missing)} (a gripper gives every field)")
    return GripperGeometry(**values)
