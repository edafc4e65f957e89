"""Stage 6b, the collision constraint (thesis step 7, X intersect B = empty).

A candidate is rejected when more than ``max_points`` cloud points lie inside

* the palm, extended back along the approach axis by ``approach_distance`` (the hand comes
  in from there),
* either finger, swept from its open position (opening = contact width + clearance) in to
  its contact (so nothing stands between a finger and its contact, above or beside the pad,
  but the depth noise of ``sweep_tolerance``),

or when any of those boxes dips below the table plane plus its clearance: the table's
points were removed, so the plane stands in for them (the thesis's plate grasps that went
through the table, its Figure 4.9).

Beyond the thesis, every box keeps a clearance margin from the cloud (``palm_margin`` for the
palm, ``finger_margin`` beside and ahead of the finger bodies, ``pad_back_margin`` behind the
pads): the boxes are grown by it before points are counted, and the palm also keeps
``palm_margin`` from the table plane. A real arm misses its target by millimetres; a hand
planned to pass a surface at 0.2 mm pushes the object. The thesis's three-point tolerance
(``max_points``) stays, for sensor noise, counted inside the grown boxes. Zero margins are the
thesis's rule.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .gripper import Hand


class Verdict(IntEnum):
    """The collision stage's verdict on a candidate, in the order the tests run (cheapest first);
    :attr:`reason` is how reports and ``grasps.json`` name it."""

    FREE = 0
    BELOW_TABLE = 1
    OUTSIDE_CONE = 2
    FAR_PAD_OCCLUDED = 3
    UNREACHABLE = 4
    HITS_POINTS = 5
    PALM_OCCLUDED = 6

    @property
    def reason(self) -> str:
        return REASONS[self]


REASONS = ("free", "below table plane", "outside approach cone", "far pad in occluded space", "unreachable",
           "hand hits points", "palm in occluded space")


@dataclass(frozen=True)
class CollisionParams:
    """max_points : points tolerated inside the hand (thesis: 3).
    approach_distance : how far behind the palm the approach path is kept clear, m.
    plane_clearance : how far above the table plane every box must stay, m.
    contact_tolerance : a point hidden less than this (m) behind a seen surface is on it, not
    behind it (the far pad's occlusion test).
    sweep_tolerance : how far (m) outside a pad's contact, along the closing axis, a point in the
    finger's swept footprint (beside or behind the pad, where the finger body is flush with the
    pad's face) may lie and not count as an obstacle: 2 mm, for the depth noise of the faces
    around the contact. Smaller makes the pad touch first on clean surfaces but drops grasps
    on noisy ones (docs/method.md departure 30, an experiment not adopted).
    exhaustive : check every candidate (True), or only as many, best first, as ranking needs.
    approach_axis, approach_cone : keep only grasps whose approach direction (the way the hand
    moves) is within ``approach_cone`` rad of ``approach_axis`` (world frame), e.g. (0, 0, -1)
    and 0.8 for roughly top-down grasps; None keeps every direction. An approach from below the
    table is always rejected: the palm, extended back along the approach, must stay above it.
    palm_margin : clearance (m) the palm keeps from every point and from the table plane.
    finger_margin : clearance (m) beside (y) and ahead of (z) the finger bodies and pads.
    pad_back_margin : clearance (m) behind the pads' backs (outward along the closing axis).
    max_occluded : on a single view, a pad whose contacts are all observed points must not sit
    where the camera's view was blocked by a surface in front of it (it would be inside the
    unseen object): above this fraction of the pad's volume hidden that way, the grasp is
    rejected (1 disables the check).
    palm_max_occluded : on a single view, the palm (grown by ``palm_margin``) and the path it
    sweeps along the approach must not pass through space hidden behind a seen surface: the
    unseen back of the object may be there. Above this fraction of the swept palm's samples
    hidden that way, the grasp is rejected (1 disables the check)."""

    max_points: int = 3
    approach_distance: float = 0.10
    plane_clearance: float = 0.003
    contact_tolerance: float = 0.002
    sweep_tolerance: float = 0.002
    exhaustive: bool = False
    approach_axis: "tuple | None" = None
    approach_cone: float = 3.1416
    max_occluded: float = 0.25
    palm_max_occluded: float = 0.0
    palm_margin: float = 0.005
    finger_margin: float = 0.003
    pad_back_margin: float = 0.003

    def __post_init__(self):
        from .errors import ConfigError

        if self.max_points < 0:
            raise ConfigError(f"collision.max_points must be >= 0, got {self.max_points}")
        for name in ("approach_distance", "contact_tolerance", "sweep_tolerance", "plane_clearance", "palm_margin",
                     "finger_margin", "pad_back_margin"):
            if getattr(self, name) < 0:
                raise ConfigError(f"collision.{name} must be >= 0 m, got {getattr(self, name)}")
        if self.approach_axis is not None:
            axis = np.asarray(self.approach_axis, dtype=float)
            if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) == 0:
                raise ConfigError(f"collision.approach_axis must be three numbers, not all zero, got {self.approach_axis!r}")
        if not (0 <= self.max_occluded <= 1 and 0 <= self.palm_max_occluded <= 1):
            raise ConfigError("collision.max_occluded and collision.palm_max_occluded must be fractions in [0, 1]")
        if not 0 < self.approach_cone <= np.pi + 1e-3:
            raise ConfigError(f"collision.approach_cone must be in (0, pi] rad, got {self.approach_cone}")


def within_cone(grasps2world: np.ndarray, params: CollisionParams) -> np.ndarray:
    """True where the approach axis lies within the configured cone (all True without one)."""
    if params.approach_axis is None:
        return np.ones(len(grasps2world), dtype=bool)
    axis = np.asarray(params.approach_axis, dtype=float)
    axis /= np.linalg.norm(axis)
    return grasps2world[:, :3, 2] @ axis >= np.cos(params.approach_cone) - 1e-12


def pad_samples(gripper, widths: np.ndarray) -> np.ndarray:
    """18 points ``(n, 18, 3)`` spread through the right pad's volume at contact, gripper frame."""
    t, pw, ph = gripper.finger_thickness, gripper.pad_width, gripper.pad_height
    gx, gy, gz = np.meshgrid([0.25 * t, 0.75 * t], [-pw / 3, 0.0, pw / 3], [-ph / 3, 0.0, ph / 3], indexing="ij")
    local = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    out = np.repeat(local[None], len(widths), axis=0)
    out[:, :, 0] += 0.5 * np.asarray(widths)[:, None]
    return out


def occluded_fraction(grasps2world: np.ndarray, widths: np.ndarray, gripper, free_space, margin: float) -> np.ndarray:
    """Fraction of the right pad's volume that the camera's view of a nearer surface hides."""
    if len(widths) == 0:
        return np.zeros(0)
    local = pad_samples(gripper, widths)
    world = boxes_world(grasps2world, local)
    return free_space.occluded(world.reshape(-1, 3), margin).reshape(len(widths), -1).mean(axis=1)


def palm_samples(gripper, params: CollisionParams) -> np.ndarray:
    """``(m, 3)`` points through the palm grown by ``palm_margin`` and extended back along the
    approach by ``approach_distance`` (the volume it sweeps), gripper frame: 5 x 3 across, and
    from its front face back every 1 cm over the last 3 cm, then every 2.5 cm."""
    palm = np.asarray(gripper.palm_size) + 2 * params.palm_margin
    front = gripper.palm_front_z + params.palm_margin
    depths = np.unique(np.r_[np.arange(0.0, 0.03, 0.01), np.arange(0.03, palm[2] + params.approach_distance, 0.025)])
    gx, gy, gz = np.meshgrid(np.linspace(-0.5, 0.5, 5) * palm[0], np.linspace(-0.5, 0.5, 3) * palm[1], front - depths,
                             indexing="ij")
    return np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)


def palm_occluded(grasps2world: np.ndarray, gripper, free_space, params: CollisionParams) -> np.ndarray:
    """``(n,)`` fraction of :func:`palm_samples` that lie hidden behind a seen surface (by more
    than ``palm_margin``): space the camera could not see into."""
    if len(grasps2world) == 0:
        return np.zeros(0)
    local = palm_samples(gripper, params)
    world = boxes_world(grasps2world, np.repeat(local[None], len(grasps2world), axis=0))
    return free_space.occluded(world.reshape(-1, 3), params.palm_margin).reshape(len(grasps2world), -1).mean(axis=1)


def hand_boxes(gripper, widths: np.ndarray, openings: np.ndarray, params: CollisionParams, margins: bool = True,
               offsets=None):
    """Centres and half sizes ``(n, 3, 3)`` of the palm and the two swept fingers, gripper frame,
    grown by the clearance margins (``margins=False``: the hand itself): :meth:`~normalgrasp.gripper.Hand.checked`."""
    return gripper.hand.checked(widths, openings, params, margins, offsets)


def open_hand_boxes(gripper, openings: np.ndarray, params: CollisionParams):
    """The hand on its way in, fingers open at ``openings``: :meth:`~normalgrasp.gripper.Hand.open`."""
    return gripper.hand.open(openings, params)


def plane_clearances(params: CollisionParams) -> np.ndarray:
    """How far (m) above the table plane each of the boxes of :func:`hand_boxes` must stay
    (:meth:`~normalgrasp.gripper.Hand.plane_clearances`)."""
    return Hand.plane_clearances(params)


def boxes_world(grasps2world: np.ndarray, centres: np.ndarray):
    """Box centres in the world frame, ``(n, b, 3)``."""
    return centres @ grasps2world[:, :3, :3].transpose(0, 2, 1) + grasps2world[:, None, :3, 3]


def lowest_corners(grasps2world: np.ndarray, centres: np.ndarray, halves: np.ndarray, plane) -> np.ndarray:
    """``(n, b)`` height (m) above ``plane`` of each box's lowest corner."""
    normal_local = np.einsum("nij,i->nj", grasps2world[:, :3, :3], plane.normal)  # plane normal in each gripper frame
    centre_height = plane.height(boxes_world(grasps2world, centres).reshape(-1, 3)).reshape(centres.shape[:2])
    return centre_height - (halves @ np.abs(normal_local)[:, :, None])[:, :, 0]


def above_plane(grasps2world: np.ndarray, centres: np.ndarray, halves: np.ndarray, plane, clearance) -> np.ndarray:
    """True where every box's lowest corner is at least ``clearance`` (m, one value or one per
    box) above ``plane``."""
    if plane is None:
        return np.ones(len(grasps2world), dtype=bool)
    return np.all(lowest_corners(grasps2world, centres, halves, plane) >= clearance, axis=1)


def clear_of_table(grasps2world: np.ndarray, gripper, widths: np.ndarray, openings: np.ndarray, plane,
                   params: CollisionParams, offsets=None) -> np.ndarray:
    """True where the hand (its boxes without margins) keeps :func:`plane_clearances` from the table."""
    centres, halves = hand_boxes(gripper, widths, openings, params, margins=False, offsets=offsets)
    return above_plane(grasps2world, centres, halves, plane, plane_clearances(params))


def count_points_in_hand(points_world: np.ndarray, grid, grasps2world: np.ndarray, centres: np.ndarray, halves: np.ndarray, limit: int,
                         points_in_cells=None) -> np.ndarray:
    """Points inside the hand boxes per candidate (exact up to ``limit + 1``). ``points_in_cells``:
    ``grid.in_cell_order(points_world)[0]`` when the caller already has it."""
    from .kernels.boxes import OrientedBoxes, count_in_boxes

    counts = np.zeros(len(grasps2world), dtype=np.int64)
    if len(grasps2world):
        if points_in_cells is None:
            points_in_cells = grid.in_cell_order(points_world)[0]
        boxes = OrientedBoxes(np.ascontiguousarray(grasps2world[:, :3, :3]),
                              np.ascontiguousarray(boxes_world(grasps2world, centres)), np.ascontiguousarray(halves))
        count_in_boxes(points_in_cells, grid.arrays(), boxes, int(limit), counts)
    return counts


class HandCheck:
    """The collision verdicts of candidates (thesis step 7 and the tests beyond it), recorded as
    they are found: ``check(idx) -> (free (m,) bool, grasps2world (m, 4, 4))`` of the candidates
    ``idx``, as :func:`normalgrasp.ranking.select` calls it, best candidates first.

    candidates : :class:`normalgrasp.contacts.Candidates`; points_world : (n, 3) the surface
    points, metres, with their ``grid`` and ``points_in_cells`` (``grid.in_cell_order(points_world)[0]``);
    plane : the table plane or None; free_space : what a single view saw
    (:class:`normalgrasp.completion.FreeSpace`), None for a complete cloud (the view tests are
    skipped); reachable : the robot's ``(m, 4, 4) -> (m,) bool`` test, or None.
    ``verdicts`` : (len(candidates),) int8, the :class:`Verdict` of each candidate checked, -1 for the others.
    """

    def __init__(self, candidates, points_world, grid, points_in_cells, gripper, params: CollisionParams, plane,
                 free_space=None, reachable=None):
        self.candidates, self.points_world, self.grid, self.points_in_cells = candidates, points_world, grid, points_in_cells
        self.gripper, self.params, self.plane, self.free_space, self.reachable = gripper, params, plane, free_space, reachable
        self.check_view = free_space is not None and params.max_occluded < 1
        self.check_palm = free_space is not None and params.palm_max_occluded < 1
        self.verdicts = np.full(len(candidates), -1, dtype=np.int8)

    def __call__(self, idx: np.ndarray):
        from .errors import InputError

        cands, g, p = self.candidates, self.gripper, self.params
        poses = cands.poses(idx)
        widths, openings, offsets = cands.widths[idx], cands.openings[idx], cands.offset[idx]
        centres, halves = hand_boxes(g, widths, openings, p, offsets=offsets)
        why = np.zeros(len(idx), dtype=np.int8)
        why[~clear_of_table(poses, g, widths, openings, self.plane, p, offsets)] = Verdict.BELOW_TABLE
        why[(why == Verdict.FREE) & ~within_cone(poses, p)] = Verdict.OUTSIDE_CONE
        if self.check_view:
            seen = np.flatnonzero((why == Verdict.FREE) & ~cands.guessed[idx])
            hidden = occluded_fraction(poses[seen], cands.widths[idx[seen]], g, self.free_space, p.contact_tolerance)
            why[seen[hidden > p.max_occluded]] = Verdict.FAR_PAD_OCCLUDED
        if self.reachable is not None and (why == Verdict.FREE).any():
            ok = np.flatnonzero(why == Verdict.FREE)
            mask = np.asarray(self.reachable(poses[ok]), dtype=bool)
            if mask.shape != (len(ok),):
                raise InputError(f"reachable() must return a bool mask of shape ({len(ok)},), got {mask.shape}")
            why[ok[~mask]] = Verdict.UNREACHABLE
        ok = np.flatnonzero(why == Verdict.FREE)
        counts = count_points_in_hand(self.points_world, self.grid, poses[ok], centres[ok], halves[ok], p.max_points,
                                      self.points_in_cells)
        why[ok[counts > p.max_points]] = Verdict.HITS_POINTS
        if self.check_palm:  # last: the costliest test, on the candidates every other one let through
            ok = np.flatnonzero(why == Verdict.FREE)
            why[ok[palm_occluded(poses[ok], g, self.free_space, p) > p.palm_max_occluded]] = Verdict.PALM_OCCLUDED
        self.verdicts[idx] = why
        return why == Verdict.FREE, poses
