"""One trial of thesis section 4.2: place, sense, plan, then approach, close, lift 5 cm, hold 5 s.

Execution of one grasp ``gripper2world`` with opening ``o``:

1. the hand appears ``approach_distance`` back along the approach axis (z) with the fingers at
   ``o``; it moves in along z at ``approach_speed`` and rests ``SETTLE_AT_POSE`` at the grasp
   pose. On the way, at the start or while resting, any hand-object or hand-table contact (the
   ``strict`` ``contact_rule``, the default), or only a penetration deeper than
   ``collision_tolerance`` (``tolerant``), is a *collision on approach*;
2. the fingers close with their force limit for ``close_time``; an opening below
   ``min_closed_opening`` or a pad not touching the object is an *empty close* (with
   ``grip_surface = 'fingers'``, a finger touching it with neither its pad nor its body);
3. the hand lifts ``lift_height`` at ``lift_speed`` and holds still for ``hold_time``;
4. success: the object's centre of mass ends at least ``success_height`` above its start and
   both pads (with ``'fingers'``: both fingers) still touch it; otherwise the trial is a *slip* (this includes an object that turns
   in the grasp until its centre of mass is lower).

With several objects (clutter, :mod:`.clutter`) "the object" is the grasp's target: the object
the pads touch after closing (both pads, else one), or the intended one when they touch none;
collisions on approach count with every object.

When MuJoCo reports a diverging state (NaN or huge velocities; it then resets the data), the
grasp fails as *unstable*: a failure of the simulation, reported apart from the four above; so
does a trial whose dropped object settles through the table (a thin collision part tunnelling),
before any planning.

A trial with no grasp from the planner fails as *no grasp*.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..config import DetectorConfig
from ..frames import rotation_matrices
from .params import SimParams
from .planners import Plan, plan
from .scene import TABLE_HALF, ObjectAsset, Scene, centre_world, random_placement, seen_surface
from .sensor import SensorParams, random_camera, sense

ERROR_STREAM = 0x657272  # spawn key of the execution-error stream ("err")
REASONS = ("no grasp", "collision on approach", "empty close", "slip", "unstable")
SETTLE_AT_POSE = 0.1  # s the hand rests at the grasp pose before closing


@dataclass
class Outcome:
    """The result of executing one grasp."""

    success: bool
    reason: "str | None"
    lift: float  # target object's centre-of-mass rise at the end, m
    opening: float  # finger opening after closing, m
    detail: str = ""
    target: int = 0  # index of the object the grasp was on (see execute)
    touched: tuple = ()  # indices of the objects a hand geom touched during approach and close

    @property
    def neighbour_hit(self) -> bool:
        """The hand touched an object other than the target during approach or close."""
        return any(j != self.target for j in self.touched)

    def to_dict(self) -> dict:
        return {"success": self.success, "reason": self.reason, "lift": round(self.lift, 5),
                "closed_opening": round(self.opening, 5), "detail": self.detail}


def execute(scene: Scene, gripper2world: np.ndarray, opening: float, target: int = 0) -> Outcome:
    """Run steps 1-4 from the scene's settled state; see the module docstring.

    target : the object the grasp is meant for (with several objects: the one nearest the grasp
    centre). After closing, the target becomes the object the pads touch (both pads, else one,
    ties to ``target``); lift and hold are judged on it. Without a close (collision on
    approach) it stays ``target``.
    """
    import mujoco

    p, hand, data, model = scene.params, scene.hand, scene.data, scene.model
    scene.reset()
    starts = data.xipos[scene.bodies].copy()
    obstacles = np.concatenate([scene.object_geoms, scene.table_geoms])
    touched = np.zeros(len(scene.objs), bool)

    def watch():
        touched[scene.geom_object[hand.contacts(data, scene.object_geoms)[2]]] = True

    def outcome(success, reason, lift, opening, detail=""):
        return Outcome(success, reason, lift, opening, detail, target, tuple(np.flatnonzero(touched).tolist()))

    approach = gripper2world[:3, 2]
    pre = gripper2world.copy()
    pre[:3, 3] -= p.approach_distance * approach
    hand.place(data, pre, opening)
    mujoco.mj_forward(model, data)
    n = max(1, int(round(p.approach_distance / p.approach_speed / p.timestep)))
    for i in range(n + int(round(SETTLE_AT_POSE / p.timestep)) + 1):
        if i:
            hand.move_target(data, pre[:3, 3] + min(1.0, i / n) * p.approach_distance * approach)
            mujoco.mj_step(model, data)
        watch()
        depth, mine, other = hand.deepest_contact(data, obstacles)
        if (mine >= 0) if p.contact_rule == "strict" else depth > p.collision_tolerance:
            name = lambda g: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)  # noqa: E731
            detail = (f"{name(mine)} hits the {scene.describe(other)} ({1000 * depth:.2f} mm deep) "
                      f"{1000 * p.approach_distance * (1 - min(1.0, i / n)):.0f} mm before the grasp pose")
            return outcome(False, "collision on approach", 0.0, hand.opening(data), detail)
    hand.close(data)
    for _ in range(scene.steps(p.close_time)):
        mujoco.mj_step(model, data)
        watch()
    closed = hand.opening(data)
    if scene.unstable():
        return outcome(False, "unstable", 0.0, closed, "simulation diverged while closing")
    pads = np.array([hand.pads_touching(data, scene.geoms_of(j), p.grip_surface) for j in range(len(scene.objs))])
    target = int(np.argmax(pads.sum(axis=1) + 0.5 * (np.arange(len(pads)) == target)))  # ties go to target
    body, start = scene.bodies[target], starts[target]
    if closed < p.min_closed_opening or not pads[target].all():
        return outcome(False, "empty close", float(data.xipos[body][2] - start[2]), closed)
    top = data.mocap_pos[hand.mocap].copy()
    n = max(1, int(round(p.lift_height / p.lift_speed / p.timestep)))
    for i in range(1, n + 1):
        hand.move_target(data, top + [0.0, 0.0, p.lift_height * i / n])
        mujoco.mj_step(model, data)
    scene.step(p.hold_time)
    if scene.unstable():
        return outcome(False, "unstable", 0.0, hand.opening(data), "simulation diverged while lifting or holding")
    lift = float(data.xipos[body][2] - start[2])
    held = all(hand.pads_touching(data, scene.geoms_of(target), p.grip_surface))
    ok = held and lift >= p.success_height
    return outcome(ok, None if ok else "slip", lift, hand.opening(data))


def detector_config(mode: str, config: "DetectorConfig | None" = None) -> DetectorConfig:
    """The detector configuration of a sensing mode: complete and fused clouds orient normals outward."""
    config = config or DetectorConfig()
    return config.replace(normals={"orientation": "outward"}) if mode in ("complete", "multiview") else config


def place_and_sense(obj: ObjectAsset, seed, mode: str, config: DetectorConfig, params: SimParams, sensor: SensorParams):
    """Steps 1-2 of a trial, reproducible from ``seed``: returns ``(scene, object2world,
    camera2world, cloud, rng)``, the generator left where planning takes it up."""
    rng = np.random.default_rng(seed)
    scene = Scene(obj, config.gripper, params)
    object2world = scene.drop(random_placement(obj, rng))
    camera2world = random_camera(centre_world(obj, object2world), sensor, rng)
    cloud = sense(seen_surface(obj, sensor.surface), object2world, TABLE_HALF, camera2world, mode, sensor, rng)
    return scene, object2world, camera2world, cloud, rng


FELL_THROUGH = 0.005  # m; a settled object whose lowest point is this far below the table top went through it


def fell_through(obj: ObjectAsset, object2world: np.ndarray) -> bool:
    """True when ``obj`` settled with its lowest point more than :data:`FELL_THROUGH` below the
    table top: a thin collision part tunnelled through the table, a failure of the simulation."""
    vertices = np.asarray(obj.render.vertices)
    return float(np.min(vertices @ object2world[:3, :3].T[:, 2] + object2world[2, 3])) < -FELL_THROUGH


def run_trial(obj: ObjectAsset, seed, mode: str = "partial", planner: str = "normalgrasp", attempts: int = 1,
              params: SimParams = SimParams(), sensor: SensorParams = SensorParams(),
              config: "DetectorConfig | None" = None) -> dict:
    """Place ``obj`` at random (from ``seed``: an int or a SeedSequence), sense it, plan with
    ``planner`` and execute its top ``attempts`` grasps in turn, resetting the scene each time.

    Returns a JSON-ready dict: ``success``, ``reason`` (None or one of :data:`REASONS`),
    ``score`` and ``band`` of the last executed grasp, ``planning_seconds``, ``attempts`` (one
    dict per executed grasp, with the calibration features of :mod:`normalgrasp.confidence` and
    the shipped model's ``confidence``).
    """
    t0 = time.perf_counter()
    config = detector_config(mode, config)
    scene, object2world, camera2world, cloud, rng = place_and_sense(obj, seed, mode, config, params, sensor)
    record = {
        "object": obj.name, "mode": mode, "planner": planner, "success": False, "reason": "no grasp",
        "score": None, "band": None, "planner_reason": None, "planning_seconds": 0.0,
        "points": int(len(cloud.points_camera)), "object_points": int(cloud.object_mask.sum()),
        "object2world": np.round(object2world, 6).tolist(), "camera2world": np.round(camera2world, 6).tolist(),
        "attempts": [],
    }
    if fell_through(obj, object2world):  # nothing to plan on: the simulation failed
        record.update(reason="unstable", planner_reason="the object fell through the table while settling",
                      seconds=round(time.perf_counter() - t0, 3))
        return record
    grasps = plan(planner, cloud, config, attempts, rng)
    record.update(planner_reason=grasps.reason, planning_seconds=round(grasps.seconds, 4))
    confidences = plan_confidences(planner, grasps, config.gripper.max_opening)
    errors = execution_errors(seed, params, attempts)
    for r in range(min(attempts, len(grasps))):
        executed2world = with_error(grasps.grasps2world[r], *errors[r])
        outcome = execute(scene, executed2world, float(grasps.openings[r]))
        score = float(grasps.scores[r])
        noise = ({"pose_error_mm": round(1000 * float(np.linalg.norm(errors[r][0])), 2),
                  "angle_error_deg": round(float(np.degrees(np.linalg.norm(errors[r][1]))), 2)}
                 if params.pose_noise or params.angle_noise else {})
        record["attempts"].append({"rank": r + 1, "score": None if np.isnan(score) else round(score, 4),
                                   "band": grasps.bands[r], **outcome.to_dict(), **noise,
                                   **calibration_fields(grasps, r, config.gripper.max_opening, confidences),
                                   **holding_fields(grasps, r)})
        record.update(success=outcome.success, reason=outcome.reason, score=record["attempts"][-1]["score"],
                      band=grasps.bands[r])
        if outcome.success:
            break
    record["seconds"] = round(time.perf_counter() - t0, 3)
    return record


def holding_fields(grasps: Plan, r: int) -> dict:
    """The attempt record's description of planned grasp ``r``, for the analysis of why grasps
    fail: ``grasp2world`` (4 x 4, m), ``friction_cone`` (fraction), ``contact_areas_mm2`` (left,
    right pad), ``gravity_lever_mm``, ``holding``; None where the planner does not know them."""
    def value(x, scale=1.0, digits=4):
        x = float(x)
        return None if np.isnan(x) else round(scale * x, digits)

    return {"grasp2world": np.round(grasps.grasps2world[r], 5).tolist(),
            "friction_cone": value(grasps.friction_cone[r]),
            "contact_areas_mm2": [value(a, 1e6, 1) for a in grasps.contact_areas[r]],
            "gravity_lever_mm": value(grasps.gravity_levers[r], 1e3, 2),
            "holding": value(grasps.holding[r])}


def execution_errors(seed, params: SimParams, attempts: int) -> list:
    """``attempts`` pairs ``(translation (3,) m, rotation vector (3,) rad)``: the arm's error on
    each executed grasp (zeros without ``pose_noise`` / ``angle_noise``), from a stream of the
    trial's seed that nothing else draws from."""
    base = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    rng = np.random.default_rng(np.random.SeedSequence(base.entropy, spawn_key=tuple(base.spawn_key) + (ERROR_STREAM,)))
    return [(rng.normal(0.0, params.pose_noise, 3), rng.normal(0.0, params.angle_noise, 3)) for _ in range(attempts)]


def with_error(gripper2world: np.ndarray, translation: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    """``gripper2world`` moved by ``translation`` (world frame, m) and turned by ``rotvec`` (world
    frame, rad) about its own origin."""
    out = gripper2world.copy()
    out[:3, :3] = rotation_matrices(np.asarray(rotvec, dtype=float)[None])[0] @ gripper2world[:3, :3]
    out[:3, 3] = gripper2world[:3, 3] + translation
    return out


def plan_confidences(planner: str, grasps: Plan, max_opening: float) -> "np.ndarray | None":
    """The shipped confidence model's ``(k,)`` predictions for the detector's grasps; None for the
    random planner or when no model is shipped."""
    from .. import confidence

    model = confidence.load_model(missing_ok=True) if planner == "normalgrasp" else None
    if model is None:
        return None
    return confidence.predict(grasps.scores, grasps.robustness, grasps.guessed_contacts, grasps.widths,
                              grasps.openings, max_opening, model)


def calibration_fields(grasps: Plan, r: int, max_opening: float, confidences: "np.ndarray | None") -> dict:
    """The attempt record's fields for grasp ``r``: robustness (None if unknown), guessed_contacts,
    width, opening and max_opening (m), confidence (None without a prediction)."""
    robustness = float(grasps.robustness[r])
    return {"robustness": None if np.isnan(robustness) else round(robustness, 4),
            "guessed_contacts": bool(grasps.guessed_contacts[r]), "width": round(float(grasps.widths[r]), 5),
            "opening": round(float(grasps.openings[r]), 5), "max_opening": max_opening,
            "confidence": None if confidences is None else round(float(confidences[r]), 4)}
