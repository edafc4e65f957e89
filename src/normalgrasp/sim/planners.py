"""Grasp planners run through the same trials: ``normalgrasp`` (the detector) and ``random``.

``random`` is the baseline: grasp centres at random points of the sensed cloud above the table,
uniformly random orientations, the opening at its maximum; a pose is kept only if none of the
hand's boxes (at that opening) holds a cloud point or reaches below the table. It knows where
the table is (z = 0), which the detector has to estimate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..config import DetectorConfig
from ..errors import ConfigError
from ..frames import invert_transform, matrix_from_quaternion_wxyz, transform_points
from ..gripper import box_corners
from .sensor import SensedCloud

PLANNERS = ("normalgrasp", "random")
RANDOM_TRIES = 4000  # candidate poses drawn per plan by the random planner
OBJECT_HEIGHT = 0.01  # the random planner treats points this high above the table as the object, m
TABLE_CLEARANCE = 0.005  # m, the random planner's hand boxes must stay this high above the table
HAND_REACH = 0.3  # m, cloud points farther than this from the object cannot touch the hand


@dataclass
class Plan:
    """Ranked grasps in the world frame.

    grasps2world : (k, 4, 4) gripper2world poses
    openings : (k,) opening to command before closing, m
    scores : (k,) the detector's scores (NaN for the random planner)
    bands : k colour band names
    reason : why there is no grasp, or None
    seconds : planning time, s
    robustness : (k,) fraction of perturbed poses that still close collision-free (NaN for random)
    guessed_contacts : (k,) bool, a pad's contacts include points guessed by completion (False for random)
    widths : (k,) distance between the two contacts, m (the maximum opening for random)
    friction_cone : (k,) fraction of the held perturbed poses inside the friction cone (NaN: unknown)
    contact_areas : (k, 2) m^2, each pad's face covered by contact points (NaN: unknown)
    gravity_levers : (k,) m, gravity's lever arm about the grasp axis (NaN: unknown)
    holding : (k,) the chance friction holds the object's weight (:mod:`normalgrasp.holding`; NaN: unknown)
    """

    grasps2world: np.ndarray
    openings: np.ndarray
    scores: np.ndarray
    bands: list
    reason: "str | None"
    seconds: float
    robustness: np.ndarray
    guessed_contacts: np.ndarray
    widths: np.ndarray
    friction_cone: "np.ndarray | None" = None
    contact_areas: "np.ndarray | None" = None
    gravity_levers: "np.ndarray | None" = None
    holding: "np.ndarray | None" = None

    def __post_init__(self):
        n = len(self.openings)
        for name, shape in (("friction_cone", (n,)), ("contact_areas", (n, 2)), ("gravity_levers", (n,)),
                            ("holding", (n,))):
            if getattr(self, name) is None:
                setattr(self, name, np.full(shape, np.nan))

    def __len__(self) -> int:
        return len(self.openings)


def plan(planner: str, cloud: SensedCloud, config: DetectorConfig, count: int, rng: np.random.Generator) -> Plan:
    """Up to ``count`` grasps on ``cloud`` from ``planner`` (see :data:`PLANNERS`)."""
    if planner == "normalgrasp":
        return _detector(cloud, config, count)
    if planner == "random":
        return _random(cloud, config, count, rng)
    raise ConfigError(f"planner must be one of {', '.join(PLANNERS)}, got '{planner}'")


def warm_up(config: DetectorConfig) -> None:
    """Run the detector once on a small synthetic scene (a box on a plane), so that loading its
    compiled kernels is not counted in the first trial's planning time."""
    from ..pipeline import detect

    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.2, 0.2, (3000, 2)), np.zeros(3000)]
    box = rng.uniform([-0.03, -0.03, 0.0], [0.03, 0.03, 0.08], (1500, 3))
    side = rng.integers(0, 2, 1500)
    box[np.arange(1500), side] = np.where(rng.random(1500) < 0.5, -0.03, 0.03)
    camera2world = np.eye(4)
    camera2world[:3, :3] = np.diag([1.0, -1.0, -1.0])
    camera2world[:3, 3] = [0.0, 0.0, 0.8]
    points_camera = transform_points(invert_transform(camera2world), np.vstack([table, box]))
    detect(points_camera, config=config, camera2world=camera2world)


def _detector(cloud: SensedCloud, config: DetectorConfig, count: int) -> Plan:
    from ..pipeline import detect

    if config.ranking.top_k < count:
        config = config.replace(ranking={"top_k": count})
    t0 = time.perf_counter()
    result = detect(cloud.points_camera, cloud.normals_camera, config=config, camera2world=cloud.camera2world,
                    viewpoint_world=cloud.camera2world[:3, 3] if cloud.normals_camera is None else None)
    seconds = time.perf_counter() - t0 + cloud.seconds
    k = min(count, len(result))
    return Plan(result.grasps2world[:k], result.openings[:k], result.scores[:k], result.bands[:k], result.reason, seconds,
                result.robustness[:k], result.guessed_contacts[:k], result.widths[:k], result.friction_cone[:k],
                result.contact_areas[:k], result.gravity_levers[:k], result.holding[:k])


def _random(cloud: SensedCloud, config: DetectorConfig, count: int, rng: np.random.Generator) -> Plan:
    t0 = time.perf_counter()
    g = config.gripper
    points = cloud.points_world
    candidates = points[points[:, 2] > OBJECT_HEIGHT]
    if not len(candidates):
        return _random_plan(np.zeros((0, 4, 4)), g.max_opening, "random: no point above the table", time.perf_counter() - t0)
    centres = candidates[rng.integers(len(candidates), size=RANDOM_TRIES)]
    rotations = _random_rotations(RANDOM_TRIES, rng)
    boxes = g.hand.boxes(g.max_opening)
    near = points[np.linalg.norm(points - candidates.mean(axis=0), axis=1) < HAND_REACH]
    kept = []
    for i in range(RANDOM_TRIES):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = rotations[i], centres[i]
        if _hand_free(T, near, boxes):
            kept.append(T)
            if len(kept) == count:
                break
    seconds = time.perf_counter() - t0
    grasps = np.array(kept) if kept else np.zeros((0, 4, 4))
    reason = None if kept else f"random: none of {RANDOM_TRIES} random poses is collision-free"
    return _random_plan(grasps, g.max_opening, reason, seconds)


def _random_plan(grasps2world: np.ndarray, max_opening: float, reason: "str | None", seconds: float) -> Plan:
    """The random planner's poses as a Plan: maximum opening and width, no score, no robustness."""
    n = len(grasps2world)
    return Plan(grasps2world, np.full(n, max_opening), np.full(n, np.nan), ["random"] * n, reason, seconds,
                np.full(n, np.nan), np.zeros(n, bool), np.full(n, max_opening))


def _hand_free(gripper2world: np.ndarray, points_world: np.ndarray, boxes: dict) -> bool:
    for centre, size in boxes.values():
        if np.any(transform_points(gripper2world, box_corners(centre, 0.5 * size))[:, 2] < TABLE_CLEARANCE):
            return False
    local = transform_points(np.linalg.inv(gripper2world), points_world)
    for centre, size in boxes.values():
        if np.any(np.all(np.abs(local - centre) <= 0.5 * size, axis=1)):
            return False
    return True


def _random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform random rotation matrices ``(n, 3, 3)`` from normalised Gaussian quaternions (w, x, y, z)."""
    q = rng.normal(size=(n, 4))
    return matrix_from_quaternion_wxyz(q / np.linalg.norm(q, axis=1, keepdims=True))
