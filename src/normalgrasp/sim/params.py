"""Every physical and protocol parameter of the simulated benchmark, in one frozen dataclass.

Units: metres, kilograms, seconds, newtons. The sources of the values are listed in
``docs/benchmark.md``; every report prints the resolved values.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..errors import ConfigError

CONTACT_RULES = ("strict", "tolerant")
GRIP_SURFACES = ("pads", "fingers")
COLLISION_PARTS = ("vhacd", "coacd")
LAYOUTS = ("scattered", "pile", "packed")  # clutter scenes (normalgrasp.sim.clutter.ClutterParams)


@dataclass(frozen=True)
class SimParams:
    """Physics, hand and protocol parameters.

    timestep : MuJoCo time step, s. 1 ms puts the hand contacts' 4 ms time constant at four
        steps; at 2 ms (two steps, MuJoCo's floor) a held 0.3 kg box creeps 5 mm down the pads.
    integrator, solver, iterations, cone, impratio : MuJoCo solver settings.
    noslip_iterations : MuJoCo's no-slip post-pass, which removes the slow creep that soft
        friction constraints otherwise allow under a steady load (0 disables it).
    pad_friction : sliding friction of the hand's geoms (pads, finger bodies, palm); they have a
        higher contact priority, so this value (not MuJoCo's max rule) governs hand contacts.
    object_friction, table_friction : sliding friction of the object and the table (object-table
        contacts use the larger of the two).
    torsional_friction, rolling_friction : the other two coefficients of ``condim`` 4/6 contacts.
    condim : contact dimensionality of pad contacts (4 = sliding + torsional friction).
    finger_force : force limit of the finger actuator, N; each pad presses with up to this force.
    finger_kp : position gain of the finger actuator, N/m (saturates at ``finger_force``).
    finger_damping : slide-joint damping, N s/m; sets the closing speed (finger_force / damping).
    finger_mass, palm_mass : masses of one finger (body + pad) and of the palm, kg.
    default_density : density used when an object has no listed mass, kg/m^3.
    weld_solref : time constant and damping ratio of the hand-to-mocap weld.
    limit_solref : the same for the finger joints' limits (fully open, fully closed).
    hand_solref, hand_solimp : MuJoCo solref (time constant s, damping ratio) and solimp (dmin,
        dmax, width m) of every hand contact (the hand's geoms have the higher priority, so these
        govern hand-object and hand-table contacts). The time constant is that of MuJoCo
        Menagerie's Robotiq 2F-85 pads (0.004 s) with MuJoCo's default impedance (Menagerie's
        dmax 0.99 let a held 2 kg box creep 6 mm down the pads in 5 s here): each pad gives about
        1 mm into a 19 mm cylinder at 70 N. MuJoCo's default time constant (0.02 s, sessions 1-5)
        lets the pads sink through such a cylinder and squeeze it out.
    settle_time : time the dropped object settles before sensing, s.
    approach_distance : the hand starts this far back along the approach axis, m.
    approach_speed : m/s.
    contact_rule : 'strict' (default): any hand contact with the object or the table before the
        fingers close fails the trial, as a real arm would push or knock the object; 'tolerant':
        only a penetration deeper than ``collision_tolerance`` fails it (the rule of sessions 1-4).
    collision_tolerance : hand-object/table penetration tolerated on approach by the tolerant rule, m.
    grip_surface : 'pads' (default): a close counts, and a lift holds, only with both pads on the
        object, the surfaces the detector scores; 'fingers': each finger's pad or the finger body
        behind it (flush with the pad) will do, as for a hand whose whole inner face grips.
    collision_parts : the object's convex collision parts: 'vhacd' (default), the shipped
        ``textured_vhacd.obj``; 'coacd', a CoACD decomposition of the scanned mesh for an object
        whose shipped parts fill more than 1.5 times its volume (thin walls filled in: the
        bowl's, the plate's), the shipped parts for the others.
    close_time : time given to the fingers to close, s.
    min_closed_opening : an opening below this after closing is an empty close, m.
    lift_height, lift_speed : lift after closing, m and m/s.
    hold_time : hold after the lift, s.
    success_height : the object must end at least this much above its start, m.
    pose_noise, angle_noise : execution error: every executed grasp pose is moved by a Gaussian
        error of this standard deviation along each world axis (m) and turned about its centre
        by one of this standard deviation about each axis (rad), as by a real arm's hand-eye
        calibration error. 0 executes every pose exactly (sessions 1-5). Drawn per trial from
        its own stream of the trial's seed, so every planner meets the same errors.
    """

    timestep: float = 0.001
    integrator: str = "implicitfast"
    solver: str = "Newton"
    iterations: int = 50
    cone: str = "elliptic"
    impratio: float = 10.0
    noslip_iterations: int = 10
    pad_friction: float = 0.5
    object_friction: float = 0.5
    table_friction: float = 0.5
    torsional_friction: float = 0.005
    rolling_friction: float = 0.0001
    condim: int = 4
    finger_force: float = 70.0
    finger_kp: float = 5000.0
    finger_damping: float = 500.0
    finger_mass: float = 0.1
    palm_mass: float = 0.7
    default_density: float = 500.0
    weld_solref: tuple = (0.004, 1.0)
    limit_solref: tuple = (0.005, 1.0)
    hand_solref: tuple = (0.004, 1.0)
    hand_solimp: tuple = (0.9, 0.95, 0.001)
    settle_time: float = 1.0
    approach_distance: float = 0.10
    approach_speed: float = 0.2
    contact_rule: str = "strict"
    collision_tolerance: float = 0.001
    grip_surface: str = "pads"
    collision_parts: str = "vhacd"
    close_time: float = 0.8
    min_closed_opening: float = 0.002
    lift_height: float = 0.05
    lift_speed: float = 0.05
    hold_time: float = 5.0
    success_height: float = 0.045
    pose_noise: float = 0.0
    angle_noise: float = 0.0

    def __post_init__(self):
        for name in ("weld_solref", "limit_solref", "hand_solref", "hand_solimp"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                if not math.isfinite(v) or v < 0:
                    raise ConfigError(f"sim.{f.name} must be a finite number >= 0, got {v!r}")
        if not 0 < self.timestep <= 0.01:
            raise ConfigError(f"sim.timestep must be in (0, 0.01] s, got {self.timestep}")
        for name in ("weld_solref", "limit_solref", "hand_solref"):
            if getattr(self, name)[0] < 2 * self.timestep:
                raise ConfigError(f"sim.{name} time constant must be >= 2 timestep, got {getattr(self, name)[0]}")
        if len(self.hand_solref) != 2 or len(self.hand_solimp) != 3 or not 0 < self.hand_solimp[0] <= self.hand_solimp[1] < 1:
            raise ConfigError("sim.hand_solref must be 2 numbers and sim.hand_solimp 3 with 0 < dmin <= dmax < 1")
        if self.contact_rule not in CONTACT_RULES:
            raise ConfigError(f"sim.contact_rule must be one of {', '.join(CONTACT_RULES)}, got {self.contact_rule!r}")
        if self.grip_surface not in GRIP_SURFACES:
            raise ConfigError(f"sim.grip_surface must be one of {', '.join(GRIP_SURFACES)}, got {self.grip_surface!r}")
        if self.collision_parts not in COLLISION_PARTS:
            raise ConfigError(f"sim.collision_parts must be one of {', '.join(COLLISION_PARTS)}, got {self.collision_parts!r}")
        if self.condim not in (1, 3, 4, 6):
            raise ConfigError(f"sim.condim must be 1, 3, 4 or 6, got {self.condim}")
        if self.success_height > self.lift_height:
            raise ConfigError("sim.success_height must not exceed sim.lift_height")

    def replace(self, **changes) -> "SimParams":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}
