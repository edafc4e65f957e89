"""Stage 7b, robustness to execution error (beyond the thesis; the analytical counterpart of
Dex-Net's robust quality).

A real arm misses its target by millimetres and degrees. Each of the best collision-free
candidates is evaluated again at ``perturbations`` poses drawn once per detection (from the
seed) within +-``translation`` m along and +-``rotation`` rad about each gripper axis. A
perturbed pose *holds* when

* the open hand (palm extended back along the approach, both fingers at the commanded opening,
  no clearance margins) holds at most ``collision.max_points`` points and stays above the table,
* closing from there, both pads find contacts (the contact rules of :mod:`normalgrasp.contacts`
  within the opening), all on the grasp's own object (a pinch across two objects lifts neither
  reliably).

``robustness`` is the fraction of perturbed poses that hold; ``robust_score`` the mean over
them of the score (eq. 3.2-3.5, guessed contacts weighed as in :mod:`normalgrasp.contacts`)
where the pose holds and 0 where it does not (halved out of the friction cone, below). Ranking
sorts by ``robust_score``.
``friction_cone`` is the fraction of the poses that hold whose contacts are antipodal: the line
between the two contact centroids inside both contacts' friction cones (half angle
``atan(friction)``) about their mean surface normals (Nguyen's force-closure test for two soft
contacts). It is folded into ``robust_score``, not required: a pose that holds but whose
contacts are outside the cone counts half. The contacts are where the pads first touch, and a
pad whose edge meets a curved object's shoulder first may slide to a steadier contact as it
squeezes, or squeeze the object out; the cloud cannot tell which, so such a pose is neither
kept whole nor dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .collision import above_plane, count_points_in_hand, open_hand_boxes
from .contacts import DENSE_OCCUPANCY, UNKNOWN_SIMILARITY, dense_voxels, max_contact_width
from .frames import rotation_matrices


@dataclass(frozen=True)
class RobustnessParams:
    """perturbations : perturbed poses per candidate (0 disables the stage; then
    ``robust_score = score`` and ``robustness = 1``).
    translation : largest shift (m) along each gripper axis; rotation : largest turn (rad) about each.
    candidates : how many of the best collision-free candidates (per object with
    ``ranking.per_object``) are evaluated, at least ``ranking.top_k``.
    friction : friction coefficient of the pads assumed for the antipodal test (0.5: rubber
    on cardboard or plastic, the low end of its range).
    min_robustness : grasps that hold under a smaller fraction of the perturbations are not
    returned: they work only if the arm is exact."""

    perturbations: int = 24
    translation: float = 0.005
    rotation: float = 0.0873
    candidates: int = 40
    friction: float = 0.5
    min_robustness: float = 0.05

    def __post_init__(self):
        from .errors import ConfigError

        if self.perturbations < 0 or self.candidates < 1:
            raise ConfigError("robustness.perturbations must be >= 0 and robustness.candidates >= 1")
        if self.translation < 0 or self.rotation < 0:
            raise ConfigError("robustness.translation (m) and robustness.rotation (rad) must be >= 0")
        if not self.friction > 0:
            raise ConfigError(f"robustness.friction must be > 0, got {self.friction}")


def perturbations(params: RobustnessParams, seed: int) -> np.ndarray:
    """``(k, 4, 4)`` perturbations in the gripper frame, the same for every candidate of a detection."""
    rng = np.random.default_rng([seed, 7])
    k = params.perturbations
    shift = rng.uniform(-1.0, 1.0, (k, 3)) * params.translation
    turn = rng.uniform(-1.0, 1.0, (k, 3)) * params.rotation
    out = np.repeat(np.eye(4)[None], k, axis=0)
    out[:, :3, :3] = rotation_matrices(turn)
    out[:, :3, 3] = shift
    return out


def evaluate(points_world, normals_world, guessed, object_ids, grid, grasps2world, openings, targets, gripper,
             contact_params, collision_params, plane, params: RobustnessParams, seed: int, points_in_cells=None):
    """``(robustness, robust_score, friction_cone)`` of the grasps ``grasps2world (m, 4, 4)`` at ``openings (m,)``.

    guessed : (n,) bool, points guessed by completion; object_ids : (n,) object of each point;
    targets : (m,) object of each grasp. See the module docstring.
    """
    m = len(grasps2world)
    if params.perturbations == 0 or m == 0:
        return np.ones(m), None, np.full(m, np.nan)
    deltas = perturbations(params, seed)
    k = len(deltas)
    poses = (grasps2world[:, None] @ deltas[None]).reshape(-1, 4, 4)  # (m k, 4, 4): candidate-major
    opening_each = np.repeat(openings, k)
    centres, halves = open_hand_boxes(gripper, opening_each, collision_params)
    hits = count_points_in_hand(points_world, grid, poses, centres, halves, collision_params.max_points, points_in_cells)
    free = (hits <= collision_params.max_points) & above_plane(poses, centres, halves, plane, 0.0)
    holds, scores, antipodal = np.zeros(m * k, bool), np.zeros(m * k), np.zeros(m * k, bool)
    cos_cone = np.cos(np.arctan(params.friction))
    half = np.stack([0.5 * openings, np.full(m, 0.5 * gripper.pad_width), np.full(m, 0.5 * gripper.pad_height)], axis=1)
    slack = np.sqrt(3) * params.translation + np.sqrt(3) * params.rotation * np.linalg.norm(half, axis=1) + 0.001
    if points_in_cells is None:
        points_in_cells = grid.in_cell_order(points_world)[0]
    dense = dense_voxels(points_in_cells, grid.arrays(), contact_params)
    first_in_voxel = None  # (n,) bool, the thinned copy's rows, where some cell is dense
    if dense is not None:
        first_in_voxel = np.zeros(len(points_world), bool)
        first_in_voxel[grid.order[dense[0]]] = True
    for c in range(m):
        rows = slice(c * k, (c + 1) * k)
        reach = np.abs(grasps2world[c, :3, :3]) @ (half[c] + slack[c])  # the box's half extent in the world
        near = grid.rows_in_box(grasps2world[c, :3, 3] - reach, grasps2world[c, :3, 3] + reach)
        local = (points_world[near] - grasps2world[c, :3, 3]) @ grasps2world[c, :3, :3]
        near = near[np.all(np.abs(local) <= half[c] + slack[c], axis=1)]  # what any perturbed pad can reach
        if first_in_voxel is not None:
            kept = first_in_voxel[near]
            if kept.any() and len(near) > DENSE_OCCUPANCY * np.count_nonzero(kept):
                near = near[kept]  # dense: the pads close on the copy the closing kernel uses there
        foreign = (object_ids[near] != targets[c]).astype(float)
        ok, s, antipodal[rows] = _close_perturbed(points_world[near], normals_world[near], guessed[near].astype(float),
                                                  foreign, poses[rows], openings[c], gripper, contact_params, cos_cone)
        holds[rows] = ok & free[rows]
        scores[rows] = np.where(holds[rows], s, 0.0) * np.where(antipodal[rows], 1.0, 0.5)
    held = holds.reshape(m, k)
    cone = np.where(held.any(axis=1), (held & antipodal.reshape(m, k)).sum(axis=1) / np.maximum(held.sum(axis=1), 1), 0.0)
    return held.mean(axis=1), scores.reshape(m, k).mean(axis=1), cone


def _close_perturbed(points_world, normals_world, guessed, foreign, poses, opening, gripper, contact_params, cos_cone):
    """Close the fingers at each of ``poses (k, 4, 4)`` from ``opening``: ``(holds, score, antipodal)``, each ``(k,)``.
    guessed, foreign : (n,) 1.0 for guessed points and for points of other objects."""
    k = len(poses)
    if len(points_world) == 0:
        return np.zeros(k, bool), np.zeros(k), np.zeros(k, bool)
    local = (points_world[None] - poses[:, None, :3, 3]) @ poses[:, :3, :3]  # (k, n, 3) in each perturbed frame
    s = local[..., 0]
    inside = (np.abs(local[..., 1]) <= 0.5 * gripper.pad_width) & (np.abs(local[..., 2]) <= 0.5 * gripper.pad_height) \
        & (np.abs(s) <= 0.5 * opening)
    lo = np.where(inside, s, np.inf).min(axis=1)
    hi = np.where(inside, s, -np.inf).max(axis=1)
    gap = np.where(inside.any(axis=1), hi - lo, 0.0)
    depth = np.minimum(contact_params.contact_depth, 0.5 * gap)[:, None]  # each pad its own half of a thin wall
    left = inside & (s <= lo[:, None] + depth)
    right = inside & (s >= hi[:, None] - depth)
    n_left, n_right = left.sum(axis=1), right.sum(axis=1)
    closes = inside.any(axis=1) & (hi - lo >= contact_params.min_contact_width) \
        & (hi - lo <= max_contact_width(gripper, contact_params)) \
        & (n_left >= contact_params.min_contact_points) & (n_right >= contact_params.min_contact_points)
    closing = poses[:, :3, 0]  # (k, 3) world
    dots = normals_world @ closing.T  # (n, k): n_p . x
    sim_left = np.exp(-(1.0 + dots.T))  # left pad's normal is +x
    sim_right = np.exp(-(1.0 - dots.T))
    nl, nr = np.maximum(n_left, 1), np.maximum(n_right, 1)
    fl, fr = left.astype(float), right.astype(float)
    pad_left, pad_right = (sim_left * fl).sum(axis=1) / nl, (sim_right * fr).sum(axis=1) / nr
    # contacts closer than two contact depths pinch a wall only where each pad's face is turned
    # towards it (the closing kernel's rule); else they are a corner or an edge, which a pad slides off
    from .kernels.closing import FACING

    thin = gap < 2.0 * contact_params.contact_depth
    closes &= ~thin | ((pad_left > FACING) & (pad_right > FACING))
    score = 0.5 * (pad_left + pad_right)
    if contact_params.discount_guessed:
        share = 0.5 * (fl @ guessed / nl + fr @ guessed / nr)  # each pad weighs half, as in contacts
        score = (1.0 - share) * score + share * UNKNOWN_SIMILARITY
    # antipodal test on the contact centroids and mean normals
    c_left, c_right = fl @ points_world / nl[:, None], fr @ points_world / nr[:, None]
    n_l, n_r = fl @ normals_world, fr @ normals_world
    line = c_right - c_left
    line /= np.maximum(np.linalg.norm(line, axis=1, keepdims=True), 1e-12)
    n_l /= np.maximum(np.linalg.norm(n_l, axis=1, keepdims=True), 1e-12)
    n_r /= np.maximum(np.linalg.norm(n_r, axis=1, keepdims=True), 1e-12)
    antipodal = (np.sum(-n_l * line, axis=1) >= cos_cone) & (np.sum(n_r * line, axis=1) >= cos_cone)
    alone = (fl + fr) @ foreign == 0
    return closes & alone, score, antipodal
