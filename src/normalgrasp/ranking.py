"""Stage 8, ranking (thesis steps 6 and 8): sort by score, drop near-duplicates, keep the top k,
and tag each grasp with the colour band of the thesis's Table 4.1."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BANDS = (  # (lower score bound, name, RGB in [0, 1]) -- thesis Table 4.1
    (0.75, "green", (0.0, 0.8, 0.0)),
    (0.60, "light green", (0.55, 0.9, 0.3)),
    (0.45, "yellow", (1.0, 0.9, 0.0)),
    (0.35, "orange", (1.0, 0.55, 0.0)),
    (-np.inf, "red", (0.9, 0.0, 0.0)),
)


RANKING_KEYS = ("robust_score", "confidence")


@dataclass(frozen=True)
class RankingParams:
    """top_k : grasps returned (thesis: 10). min_score : lowest score returned.
    dedupe_distance (m) and dedupe_angle (rad): a grasp whose centre and orientation are both
    this close to a better kept grasp is a duplicate (a pose turned 180 degrees about its
    approach axis is the same grasp).
    per_object : keep ``top_k`` grasps for each object on the table instead of ``top_k`` in all.
    spread_radius (m, None: the pad's larger side) and spread_angle (rad): after the robust
    re-ranking, a grasp whose centre lies within ``spread_radius`` of a better one and whose
    closing axis is within ``spread_angle`` of that one's (either sign) touches the object in
    nearly the same places and is left out, so that the top k are alternatives a robot can fall
    back on, not the same grasp ten times (0 keeps them).
    key : what the final order sorts by: 'robust_score' (default) or 'confidence' (the shipped
    calibration's success rate, :mod:`normalgrasp.confidence`; experimental)."""

    top_k: int = 10
    per_object: bool = False
    min_score: float = 0.0
    dedupe_distance: float = 0.01
    dedupe_angle: float = 0.2618
    spread_radius: "float | None" = None
    spread_angle: float = 0.5236
    key: str = "robust_score"

    def __post_init__(self):
        from .errors import ConfigError

        if self.top_k < 1:
            raise ConfigError(f"ranking.top_k must be >= 1, got {self.top_k}")
        if self.dedupe_distance < 0 or self.dedupe_angle < 0:
            raise ConfigError("ranking.dedupe_distance and dedupe_angle must be >= 0")
        if self.key not in RANKING_KEYS:
            raise ConfigError(f"ranking.key must be one of {', '.join(RANKING_KEYS)}, got {self.key!r}")
        if (self.spread_radius is not None and self.spread_radius < 0) or self.spread_angle < 0:
            raise ConfigError("ranking.spread_radius (m) and spread_angle (rad) must be >= 0")


def band(score: float) -> str:
    """The thesis's colour band name of a score."""
    return next(name for low, name, _ in BANDS if score > low)


def band_color(score: float) -> tuple:
    return next(rgb for low, _, rgb in BANDS if score > low)


def score_order(scores: np.ndarray) -> np.ndarray:
    """Indices by descending score; ties keep their input order (deterministic)."""
    return np.argsort(-scores, kind="stable")


def best_first(scores: np.ndarray, count: int) -> np.ndarray:
    """The first ``count`` indices of :func:`score_order` (all of them when there are fewer),
    found by a partition and a sort of the best only: ranking rarely looks past the first few
    thousand of a few hundred thousand candidates."""
    if count >= len(scores):
        return score_order(scores)
    negated = -scores
    kth = np.partition(negated, count - 1)[count - 1]
    top = np.flatnonzero(negated <= kth)  # ascending indices: ties at the cut stay in input order
    return top[score_order(scores[top])][:count]


def duplicates_of(grasps2world: np.ndarray, kept2world: np.ndarray, params: RankingParams) -> np.ndarray:
    """``(n,)`` True where a pose is within the dedupe tolerances of any of ``kept2world (k, 4, 4)``."""
    if len(kept2world) == 0 or len(grasps2world) == 0:
        return np.zeros(len(grasps2world), dtype=bool)
    d = np.linalg.norm(grasps2world[:, None, :3, 3] - kept2world[None, :, :3, 3], axis=2)
    Ra, Rb = grasps2world[:, None, :3, :3], kept2world[None, :, :3, :3]
    dots = np.einsum("nkij,nkij->nkj", np.broadcast_to(Ra, d.shape + (3, 3)), np.broadcast_to(Rb, d.shape + (3, 3)))
    trace = dots.sum(axis=2)
    trace_flipped = -dots[..., 0] - dots[..., 1] + dots[..., 2]  # turned 180 degrees about z
    angle = np.arccos(np.clip((np.maximum(trace, trace_flipped) - 1.0) / 2.0, -1.0, 1.0))
    return np.any((d < params.dedupe_distance) & (angle < params.dedupe_angle), axis=1)


def alike(grasps2world: np.ndarray, kept2world: np.ndarray, radius: float, angle: float) -> np.ndarray:
    """``(n,)`` True where a grasp's centre lies within ``radius`` (m) of one of ``kept2world`` and
    its closing axis within ``angle`` (rad, either sign) of that one's: the same contacts, nearly."""
    if len(kept2world) == 0 or len(grasps2world) == 0 or radius <= 0:
        return np.zeros(len(grasps2world), dtype=bool)
    near = np.linalg.norm(grasps2world[:, None, :3, 3] - kept2world[None, :, :3, 3], axis=2) < radius
    same_axis = np.abs(grasps2world[:, :3, 0] @ kept2world[:, :3, 0].T) >= np.cos(angle)
    return np.any(near & same_axis, axis=1)


def select_per_object(scores, evaluate, params: RankingParams, groups: np.ndarray, duplicate=None, enough: int = 0,
                      budget: int = 0):
    """:func:`select` within each group (object) of candidates; kept grasps in descending score."""
    kept, poses, checked = [], [], []
    for g in np.unique(groups):
        members = np.flatnonzero(groups == g)
        k, p, c = select(scores[members], lambda idx: evaluate(members[idx]), params, duplicate, enough, budget)
        kept.append(members[k])
        poses.append(p)
        checked.append(members[c])
    kept, poses = np.concatenate(kept), np.concatenate(poses)
    order = score_order(scores[kept])
    return kept[order], poses[order], np.concatenate(checked)


def select(scores: np.ndarray, evaluate, params: RankingParams, duplicate=None, enough: int = 0, budget: int = 0):
    """Walk the candidates best first, keeping those that ``evaluate(indices) -> (free mask, poses
    (m, 4, 4))`` accepts and that duplicate no kept grasp, until ``top_k`` are kept, or, once
    ``enough`` are kept, until ``budget`` candidates have been evaluated (0: no budget).
    ``duplicate(poses, kept_poses) -> (m,) bool`` (default :func:`duplicates_of` with ``params``).

    Returns ``(kept, kept_poses, checked)``: the kept indices in rank order, their poses, and the
    indices that were evaluated (lazy checking stops once ``top_k`` are kept).
    """
    order = np.zeros(0, dtype=np.int64)  # the best candidates in rank order, extended as needed
    complete = False  # order holds every candidate at or above min_score
    kept: list[int] = []
    kept_poses = np.zeros((0, 4, 4))
    checked = []
    if duplicate is None:
        duplicate = lambda poses, kept: duplicates_of(poses, kept, params)  # noqa: E731
    pos, batch = 0, 256
    while len(kept) < params.top_k and not (budget and pos >= budget and len(kept) >= enough):
        if pos + batch > len(order) and not complete:
            order = best_first(scores, max(4 * len(order), pos + batch, 4096))
            complete = len(order) == len(scores) or scores[order[-1]] < params.min_score
            order = order[scores[order] >= params.min_score]
        idx = order[pos:pos + batch]
        if not len(idx):
            break
        pos += len(idx)
        batch = min(batch * 2, 2048)  # small steps: the last batch is mostly wasted work
        free, poses = evaluate(idx)
        checked.append(idx)
        cand, cand_poses = idx[free], poses[free]
        new = ~duplicate(cand_poses, kept_poses)
        for c, pose in zip(cand[new], cand_poses[new]):
            if not duplicate(pose[None], kept_poses)[0]:
                kept.append(int(c))
                kept_poses = np.concatenate([kept_poses, pose[None]])
                if len(kept) == params.top_k:
                    break
    checked_idx = np.concatenate(checked) if checked else np.zeros(0, np.int64)
    return np.array(kept, dtype=np.int64), kept_poses, checked_idx


def spread(grasps2world: np.ndarray, keys: np.ndarray, params: RankingParams, radius: float,
           groups: "np.ndarray | None" = None) -> np.ndarray:
    """Indices of the grasps to return, best ``keys`` first: ``top_k`` in all (or per group), none
    :func:`alike` a better one kept (``radius``, ``spread_angle``)."""
    groups = np.zeros(len(keys), np.int64) if groups is None else np.asarray(groups)
    kept: list[int] = []
    for i in score_order(keys):
        mine = [k for k in kept if groups[k] == groups[i]]
        if len(mine) >= params.top_k or (not params.per_object and len(kept) >= params.top_k):
            continue
        if not alike(grasps2world[i][None], grasps2world[mine], radius, params.spread_angle)[0]:
            kept.append(int(i))
    kept_idx = np.array(kept, dtype=np.int64)
    return kept_idx[score_order(keys[kept_idx])] if len(kept_idx) else kept_idx


def separations(grasps2world: np.ndarray) -> np.ndarray:
    """``(k,)`` distance (m) from each grasp centre to the nearest better-ranked one (inf for the first)."""
    centres = grasps2world[:, :3, 3]
    out = np.full(len(centres), np.inf)
    for r in range(1, len(centres)):
        out[r] = np.min(np.linalg.norm(centres[:r] - centres[r], axis=1))
    return out
