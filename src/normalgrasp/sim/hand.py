"""The free-floating parallel-jaw hand, built from the detector's own boxes (:class:`~normalgrasp.gripper.Hand`).

Bodies (MJCF), all in the gripper frame of :mod:`normalgrasp.frames` (x closing, z approach,
origin between the pads):

* ``hand``: a free body with the palm box, welded to the mocap body ``hand_target`` that the
  trial moves; gravity compensation is on, so only the weld carries it;
* ``finger_left`` / ``finger_right``: children on slide joints along -x / +x whose coordinate is
  half the opening; each holds its finger-body box and its pad box (the fingertip);
* one position actuator on the tendon ``opening = q_left + q_right`` with force limit
  ``finger_force``, so each pad presses with up to that force; an equality keeps the fingers
  symmetric, as in a Franka or Robotiq gripper.

Every hand geom (pads, finger bodies, palm: one material) has contact priority 1, so its
contacts use the pad friction and condim instead of MuJoCo's max-of-both rule.
"""

from __future__ import annotations

import numpy as np

from ..gripper import GripperGeometry
from .params import SimParams

HAND_PARK = (0.0, 0.0, 1.5)
FINGERS = ("finger_left", "finger_right")
PADS = ("pad_left", "pad_right")


def _v(a) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.ravel(a))


def hand_xml(gripper: GripperGeometry, params: SimParams) -> dict:
    """MJCF fragments ``{'worldbody', 'equality', 'tendon', 'actuator'}`` of the hand."""
    boxes = gripper.hand.boxes(0.0)  # at zero opening the finger bodies' frames coincide with the hand's
    p = params
    contact = (f'friction="{p.pad_friction} {p.torsional_friction} {p.rolling_friction}" condim="{p.condim}" priority="1" '
               f'solref="{_v(p.hand_solref)}" solimp="{_v(p.hand_solimp)}"')
    palm_c, palm_s = boxes["palm"]
    fingers = []
    for side, sign in (("left", -1.0), ("right", 1.0)):
        fc, fs = boxes[f"finger_{side}"]
        pc, ps = boxes[f"pad_{side}"]
        fingers.append(
            f'<body name="finger_{side}" gravcomp="1">'
            f'<joint name="finger_{side}" type="slide" axis="{_v([sign, 0, 0])}" range="0 {0.5 * gripper.max_opening:.6g}" '
            f'damping="{p.finger_damping}" solreflimit="{_v(p.limit_solref)}"/>'
            f'<geom name="finger_{side}" type="box" pos="{_v(fc)}" size="{_v(0.5 * fs)}" mass="{0.5 * p.finger_mass}" '
            f'{contact} rgba="0.3 0.3 0.35 1"/>'
            f'<geom name="pad_{side}" type="box" pos="{_v(pc)}" size="{_v(0.5 * ps)}" mass="{0.5 * p.finger_mass}" '
            f'{contact} rgba="0.9 0.5 0.1 1"/>'
            "</body>"
        )
    body = (
        f'<body name="hand_target" mocap="true" pos="{_v(HAND_PARK)}"/>'
        f'<body name="hand" pos="{_v(HAND_PARK)}" gravcomp="1"><freejoint name="hand"/>'
        f'<geom name="palm" type="box" pos="{_v(palm_c)}" size="{_v(0.5 * palm_s)}" mass="{p.palm_mass}" '
        f'{contact} rgba="0.3 0.3 0.35 1"/>'
        + "".join(fingers) + "</body>"
    )
    return {
        "worldbody": body,
        "equality": (f'<weld body1="hand_target" body2="hand" relpose="0 0 0 1 0 0 0" solref="{_v(p.weld_solref)}"/>'
                     '<joint joint1="finger_left" joint2="finger_right"/>'),
        "tendon": '<fixed name="opening"><joint joint="finger_left" coef="1"/><joint joint="finger_right" coef="1"/></fixed>',
        "actuator": (f'<position name="fingers" tendon="opening" kp="{p.finger_kp}" '
                     f'ctrlrange="{-0.5 * gripper.max_opening:.6g} {gripper.max_opening:.6g}" '
                     f'forcerange="{-p.finger_force} {p.finger_force}"/>'),
    }


class Hand:
    """Handles to the hand inside a compiled model: pose, opening and contact queries."""

    def __init__(self, model, gripper: GripperGeometry):
        import mujoco

        self.gripper = gripper
        name = lambda kind, n: mujoco.mj_name2id(model, kind, n)  # noqa: E731
        G, B, J = mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT
        self.mocap = model.body_mocapid[name(B, "hand_target")]
        self.body = name(B, "hand")
        self.qadr = model.jnt_qposadr[name(J, "hand")]
        self.dadr = model.jnt_dofadr[name(J, "hand")]
        self.finger_qadr = [model.jnt_qposadr[name(J, f)] for f in FINGERS]
        self.finger_dadr = [model.jnt_dofadr[name(J, f)] for f in FINGERS]
        self.pads = [name(G, p) for p in PADS]
        self.fingers = [name(G, f) for f in FINGERS]
        self.geoms = np.array([name(G, g) for g in ("palm", *FINGERS, *PADS)])
        self.actuator = name(mujoco.mjtObj.mjOBJ_ACTUATOR, "fingers")

    def place(self, data, hand2world: np.ndarray, opening: float) -> None:
        """Teleport the hand (and its mocap target) to ``hand2world (4, 4)`` with the fingers at ``opening`` m."""
        import mujoco

        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(hand2world[:3, :3]).ravel())
        data.mocap_pos[self.mocap] = hand2world[:3, 3]
        data.mocap_quat[self.mocap] = quat
        data.qpos[self.qadr:self.qadr + 3] = hand2world[:3, 3]
        data.qpos[self.qadr + 3:self.qadr + 7] = quat
        data.qvel[self.dadr:self.dadr + 6] = 0
        half = 0.5 * float(np.clip(opening, 0.0, self.gripper.max_opening))
        for q, d in zip(self.finger_qadr, self.finger_dadr):
            data.qpos[q] = half
            data.qvel[d] = 0
        data.ctrl[self.actuator] = 2 * half

    def move_target(self, data, position_world: np.ndarray) -> None:
        data.mocap_pos[self.mocap] = position_world

    def opening(self, data) -> float:
        return float(sum(data.qpos[q] for q in self.finger_qadr))

    def close(self, data) -> None:
        """Command the fingers past closed so that the actuator presses with its force limit."""
        data.ctrl[self.actuator] = -0.5 * self.gripper.max_opening

    def park(self, data) -> None:
        """Teleport the hand to :data:`HAND_PARK` with the fingers closed, where a reset model has it."""
        park2world = np.eye(4)
        park2world[:3, 3] = HAND_PARK
        self.place(data, park2world, 0.0)

    def contacts(self, data, others: np.ndarray) -> tuple:
        """``(contact indices, hand geom ids, other geom ids)`` of every contact between a hand geom
        and a geom id in ``others`` (MuJoCo contacts: touching or penetrating)."""
        n = data.ncon
        g1, g2 = data.contact.geom1[:n], data.contact.geom2[:n]
        a = np.isin(g1, self.geoms) & np.isin(g2, others)
        b = np.isin(g2, self.geoms) & np.isin(g1, others)
        hit = np.flatnonzero(a | b)
        return hit, np.where(a[hit], g1[hit], g2[hit]), np.where(a[hit], g2[hit], g1[hit])

    def deepest_contact(self, data, others: np.ndarray) -> tuple:
        """``(depth m >= 0, hand geom id, other geom id)`` of the deepest contact between a hand geom
        and a geom id in ``others``; ``(0.0, -1, -1)`` when there is none."""
        hit, mine, other = self.contacts(data, others)
        if not len(hit):
            return 0.0, -1, -1
        k = np.argmin(data.contact.dist[hit])
        return float(max(0.0, -data.contact.dist[hit[k]])), int(mine[k]), int(other[k])

    def pads_touching(self, data, others: np.ndarray, surface: str = "pads") -> list:
        """For each finger, whether its pad (``surface='pads'``), or its pad or its finger body
        (``'fingers'``), is in contact with any geom id in ``others``."""
        n = data.ncon
        g1, g2 = data.contact.geom1[:n], data.contact.geom2[:n]
        out = []
        for pad, finger in zip(self.pads, self.fingers):
            mine = [pad] if surface == "pads" else [pad, finger]
            out.append(bool(np.any((np.isin(g1, mine) & np.isin(g2, others)) | (np.isin(g2, mine) & np.isin(g1, others)))))
        return out
