"""Clutter removal, as in the GPD and VGN experiments: a pile of objects, grasped one at a time.

A scene (:func:`make_pile`): k objects (k uniform in ``ClutterParams.objects``), chosen without
replacement, each at a stable pose with a random yaw (:func:`.scene.random_placement`), dropped
at random positions in a square of side ``area`` at the table centre. A position is drawn again
while the object's footprint circle (its posed render mesh's largest horizontal reach from its
centre) overlaps one placed before; after ``placement_tries`` draws it is dropped from above the
objects it overlaps instead. All settle; an object whose centre then lies outside the square or
below the table top is removed and not counted.

An attempt (:func:`clear_table`): a new random camera (:func:`.sensor.random_camera`) aimed at
the remaining objects' centre takes one partial view of them and the table; the planner's top
grasp is executed by :func:`.trial.execute`, meant for the object whose surface is nearest the
grasp centre; after closing, the target is the object the pads touch. Success, failure reasons
and their criteria are those of the single-object trial (:data:`.trial.REASONS`). A lifted
target is removed from the simulation (:meth:`.scene.Scene.remove`). After every attempt the
hand is parked and the objects settle where they are: a failure is not undone (an unstable
simulation is reset to before the attempt). Objects pushed below the table top are removed as
lost. A scene ends when the table is clear, after ``max_failures`` failures in a row, or after
k + ``extra_attempts`` attempts.

A *neighbour hit*: any MuJoCo contact (touching or penetrating) between a hand geom and an object
other than the target, from the start of the approach to the end of closing. A contact on
approach (``strict`` rule) or a penetration deeper than ``collision_tolerance`` (``tolerant``),
with the target or not, is a collision on approach (:func:`.trial.execute`).
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import DetectorConfig
from ..errors import ConfigError, optional
from ..frames import transform_points
from .benchmark import _plain, _write, cloud_png, contact_rule_sentence, parameter_markdown, run_episodes, run_setup
from .params import SimParams
from .planners import plan
from .scene import TABLE_HALF, Scene, centre_world, random_placement, seen_surface
from .sensor import SensedCloud, SensorParams, mesh_scene, random_camera, sense
from .trial import Outcome, execute


@dataclass(frozen=True)
class ClutterParams:
    """Clutter-removal protocol parameters; metres.

    objects : (min, max) objects per scene, drawn uniformly (at most the number available).
    area : side of the square at the table centre where objects are dropped and must stay.
    clearance : gap between the footprint circles of objects dropped side by side.
    placement_tries : positions drawn per object before it is dropped on the objects it overlaps.
    max_failures : failed attempts in a row that end a scene.
    extra_attempts : a scene of k objects ends after k + extra_attempts attempts.
    """

    objects: tuple = (3, 5)
    area: float = 0.3
    clearance: float = 0.0
    placement_tries: int = 50
    max_failures: int = 2
    extra_attempts: int = 2

    def __post_init__(self):
        object.__setattr__(self, "objects", tuple(int(v) for v in self.objects))
        if len(self.objects) != 2 or not 1 <= self.objects[0] <= self.objects[1]:
            raise ConfigError(f"clutter.objects must be (min, max) with 1 <= min <= max, got {self.objects}")
        if not 0 < self.area <= 2 * TABLE_HALF[0]:
            raise ConfigError(f"clutter.area must be in (0, {2 * TABLE_HALF[0]}] m, got {self.area}")
        if self.clearance < 0 or self.placement_tries < 1 or self.max_failures < 1 or self.extra_attempts < 0:
            raise ConfigError("clutter.clearance and extra_attempts must be >= 0, placement_tries and max_failures >= 1")


def pile_poses(objs: list, clutter: ClutterParams, rng: np.random.Generator) -> tuple:
    """Drop poses of ``objs`` in the centred square (see the module docstring): ``objects2world
    (k, 4, 4)`` and ``stacked (k,) bool``, True for the objects dropped on others for want of room."""
    half = 0.5 * clutter.area
    placed, poses, stacked = [], [], []  # placed: (centre xy (2,), footprint radius, top z) of the objects so far, m
    for obj in objs:
        object2world = random_placement(obj, rng)
        verts_world = transform_points(object2world, np.asarray(obj.render.vertices, dtype=float))
        centre = 0.5 * (verts_world.min(axis=0) + verts_world.max(axis=0))
        radius = float(np.max(np.linalg.norm(verts_world[:, :2] - centre[:2], axis=1)))
        for _ in range(clutter.placement_tries):
            xy = rng.uniform(-half, half, 2)
            below = [top for c, r, top in placed if np.linalg.norm(xy - c) < r + radius + clutter.clearance]
            if not below:
                break
        lift = max(below, default=0.0)  # the highest top below it when there was no room
        object2world[:2, 3] += xy - centre[:2]
        object2world[2, 3] += lift
        placed.append((xy, radius, verts_world[:, 2].max() + lift))
        poses.append(object2world)
        stacked.append(bool(below))
    return np.array(poses), np.array(stacked)


def make_pile(assets: list, seed, gripper, params: SimParams, clutter: ClutterParams) -> tuple:
    """A settled scene from ``seed`` (an int or a SeedSequence): ``(scene, rng, placement)``, the
    generator left where the attempts take it up; ``placement`` names the objects dropped on
    others (``stacked``) and those removed because they settled outside the square or off the
    table (``outside``)."""
    rng = np.random.default_rng(seed)
    k = min(int(rng.integers(clutter.objects[0], clutter.objects[1] + 1)), len(assets))
    objs = [assets[i] for i in rng.choice(len(assets), size=k, replace=False)]
    scene = Scene(objs, gripper, params)
    objects2world, stacked = pile_poses(objs, clutter, rng)
    scene.drop(objects2world)
    placement = {"stacked": [o.name for o, up in zip(objs, stacked) if up], "outside": remove_fallen(scene, clutter.area)}
    return scene, rng, placement


def remove_fallen(scene: Scene, area: float | None = None) -> list:
    """Remove the present objects whose centre is below the table top or, with ``area``, outside
    the centred square of that side (m), and settle; returns their names."""
    gone = []
    for j in np.flatnonzero(scene.present):
        centre = centre_world(scene.objs[j], scene.object2world(j))
        if centre[2] < 0 or (area is not None and np.max(np.abs(centre[:2])) > 0.5 * area):
            scene.remove(j)
            gone.append(scene.objs[j].name)
    if gone:
        scene.settle()
    return gone


def sense_scene(scene: Scene, sensor: SensorParams, rng: np.random.Generator,
                camera2world: np.ndarray | None = None) -> SensedCloud:
    """One partial view of the present objects and the table, from ``camera2world`` or else from
    a random camera aimed at the centre of the objects' bounding-box centres."""
    present = np.flatnonzero(scene.present)
    objects2world = scene.objects2world()[present]
    if camera2world is None:
        centre = np.mean([centre_world(scene.objs[j], T) for j, T in zip(present, objects2world)], axis=0)
        camera2world = random_camera(centre, sensor, rng)
    meshes = [seen_surface(scene.objs[j], sensor.surface) for j in present]
    return sense(meshes, objects2world, TABLE_HALF, camera2world, "partial", sensor, rng)


def nearest_object(scene: Scene, point_world: np.ndarray) -> int:
    """Index of the present object whose render-mesh surface is nearest to ``point_world (3,)``, m."""
    import open3d as o3d

    present = np.flatnonzero(scene.present)
    meshes = mesh_scene([scene.objs[j].render for j in present], scene.objects2world()[present])
    hit = meshes.compute_closest_points(o3d.core.Tensor(np.asarray(point_world, dtype=np.float32)[None]))
    return int(present[hit["geometry_ids"].numpy()[0]])


def attempt(scene: Scene, gripper2world: np.ndarray, opening: float) -> Outcome:
    """Execute one grasp in the pile, remove the object it lifted, park the hand and let the rest
    settle (an unstable simulation is reset to before the attempt)."""
    outcome = execute(scene, gripper2world, opening, nearest_object(scene, gripper2world[:3, 3]))
    if outcome.reason == "unstable":
        scene.reset()
    else:
        scene.hand.park(scene.data)
    if outcome.success:
        scene.remove(outcome.target)
    scene.settle()
    return outcome


def clear_table(scene: Scene, rng: np.random.Generator, planner: str, config: DetectorConfig,
                sensor: SensorParams, clutter: ClutterParams) -> tuple:
    """Sense, plan and grasp until the scene ends; returns ``(attempts, stop)``: one JSON-ready
    dict per attempt and why it ended (``clear``, ``failures`` or ``attempt limit``)."""
    limit = int(scene.present.sum()) + clutter.extra_attempts
    attempts, failures = [], 0
    while scene.present.any() and failures < clutter.max_failures and len(attempts) < limit:
        cloud = sense_scene(scene, sensor, rng)
        grasps = plan(planner, cloud, config, 1, rng)
        record = {"attempt": len(attempts), "target": None, "success": False, "reason": "no grasp", "neighbour_hit": False,
                  "touched": [], "score": None, "band": None, "planner_reason": grasps.reason,
                  "planning_seconds": round(grasps.seconds, 4), "points": len(cloud.points_camera),
                  "object_points": int(cloud.object_mask.sum()), "camera2world": np.round(cloud.camera2world, 6).tolist()}
        if len(grasps):
            outcome = attempt(scene, grasps.grasps2world[0], float(grasps.openings[0]))
            score = float(grasps.scores[0])
            record.update(outcome.to_dict(), target=scene.objs[outcome.target].name,
                          neighbour_hit=outcome.neighbour_hit, touched=[scene.objs[j].name for j in outcome.touched],
                          score=None if np.isnan(score) else round(score, 4), band=grasps.bands[0],
                          grasp2world=np.round(grasps.grasps2world[0], 6).tolist())
        record["lost"] = remove_fallen(scene)
        failures = 0 if record["success"] else failures + 1
        attempts.append(record)
    stop = "clear" if not scene.present.any() else "failures" if failures >= clutter.max_failures else "attempt limit"
    return attempts, stop


def run_scene(assets: list, seed, planner: str = "normalgrasp", params: SimParams = SimParams(),
              sensor: SensorParams = SensorParams(), clutter: ClutterParams = ClutterParams(),
              config: DetectorConfig | None = None) -> dict:
    """One clutter scene from ``seed``: pile, attempts until it ends. Returns a JSON-ready dict."""
    t0 = time.perf_counter()
    config = config or DetectorConfig()
    scene, rng, placement = make_pile(assets, seed, config.gripper, params, clutter)
    present = np.flatnonzero(scene.present)
    objects2world = scene.objects2world()
    attempts, stop = clear_table(scene, rng, planner, config, sensor, clutter)
    return {
        "objects": [o.name for o in scene.objs], **placement, "present": [scene.objs[j].name for j in present],
        "objects2world": {scene.objs[j].name: np.round(objects2world[j], 6).tolist() for j in present},
        "cleared": [a["target"] for a in attempts if a["success"]], "lost": [n for a in attempts for n in a["lost"]],
        "attempts": attempts, "stop": stop, "seconds": round(time.perf_counter() - t0, 3),
    }


def run_clutter(objects_dir, scenes: int = 10, seed: int = 0, out_dir="results_clutter", planner: str = "normalgrasp",
                workers: int = 2, objects=None, params: SimParams = SimParams(), sensor: SensorParams = SensorParams(),
                clutter: ClutterParams = ClutterParams(), config: DetectorConfig | None = None, progress=None,
                engine: str = "local", address: "str | None" = None) -> dict:
    """Run ``scenes`` clutter scenes in worker processes (one scene per process, from
    ``SeedSequence([seed, scene index])``) and write ``results.json`` and ``report.md`` to ``out_dir``.

    objects : optional list of object folder names to draw from (default: all in ``objects_dir``).
    progress : optional callable ``(done, total, record)`` called after each scene.
    engine, address : where the scenes run (:func:`normalgrasp.sim.benchmark.run_trials`).
    """
    if scenes < 1:
        raise ConfigError(f"scenes must be >= 1, got {scenes}")
    config = config or DetectorConfig()

    def episode(assets, s):
        return {"scene": s, **run_scene(assets, np.random.SeedSequence([seed, s]), planner, params, sensor, clutter, config)}

    def crashed(assets, s, why):
        return {"scene": s, "objects": [], "stacked": [], "outside": [], "present": [], "cleared": [], "lost": [],
                "attempts": [], "stop": "crash", "error": why}

    assets, records, meta = run_episodes(
        objects_dir, lambda assets: list(range(scenes)), episode, crashed, planner=planner, workers=workers, seed=seed,
        objects=objects, params=params, sensor=sensor, config=config, progress=progress, mode="clutter",
        run={"scenes": scenes}, tables={"clutter": _plain(clutter)}, engine=engine,
        address=address)
    results = {"schema": "normalgrasp.sim.clutter/1", "meta": meta, "summary": summarise_clutter(records), "scenes": records}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    images = first_view_image(records, assets, seed, planner, config, params, sensor, clutter, out)
    _write(out / "results.json", json.dumps(results, indent=1))
    _write(out / "report.md", clutter_markdown(results, images))
    return results


def first_view_image(records, assets, seed, planner, config, params, sensor, clutter, out: Path) -> list:
    """The PNG of scene 0's first view (the cloud and the detector's grasps) when the detector
    planned there and matplotlib is installed; ``[(path relative to out, caption)]`` or ``[]``."""
    if optional("matplotlib") is None:  # only a missing matplotlib skips the images; a broken one is raised
        return []
    first = records[0]["attempts"][:1]
    if planner != "normalgrasp" or not first or first[0]["target"] is None:
        return []
    scene, rng, _ = make_pile(assets, np.random.SeedSequence([seed, 0]), config.gripper, params, clutter)
    path = out / "scenes" / "scene0_view0.png"
    cloud_png(sense_scene(scene, sensor, rng), config, path)
    a = first[0]
    outcome = "success" if a["success"] else a["reason"]
    caption = (f"scene 0, first view: {len(records[0]['present'])} objects and the detector's grasps; "
               f"rank 1, on {a['target']}, was executed: {outcome}")
    return [(path.relative_to(out), caption)]


def summarise_clutter(records: list) -> dict:
    """Totals over the scenes: clearance, grasp success and neighbour hits per attempt, failure reasons."""
    attempts = [a for r in records for a in r["attempts"]]
    present = sum(len(r["present"]) for r in records)
    cleared = sum(len(r["cleared"]) for r in records)
    ok = sum(int(a["success"]) for a in attempts)
    hits = sum(int(a["neighbour_hit"]) for a in attempts)
    n = len(attempts)
    times = [a["planning_seconds"] for a in attempts]
    return {
        "scenes": len(records), "objects": present, "cleared": cleared, "clearance_rate": cleared / present if present else 0.0,
        "attempts": n, "successes": ok, "success_rate": ok / n if n else 0.0,
        "neighbour_hits": hits, "neighbour_hit_rate": hits / n if n else 0.0,
        "neighbour_hits_by_outcome": dict(Counter("success" if a["success"] else a["reason"]
                                                  for a in attempts if a["neighbour_hit"]).most_common()),
        "failures": dict(Counter(a["reason"] for a in attempts if not a["success"]).most_common()),
        "no_grasp_reasons": dict(Counter(a["planner_reason"] for a in attempts if a["reason"] == "no grasp").most_common()),
        **{key: sum(len(r[key]) for r in records) for key in ("stacked", "outside", "lost")},
        "stops": dict(Counter(r.get("reason", r["stop"]) for r in records).most_common()),
        "planning_seconds_mean": float(np.mean(times)) if times else None,
        "planning_seconds_max": float(np.max(times)) if times else None,
    }


def clutter_markdown(results: dict, images=()) -> str:
    """The report: a row per scene and the totals, failure reasons, all parameters, the first view."""
    m, s, c = results["meta"], results["summary"], results["meta"]["clutter"]
    lines = [f"# Simulated clutter removal: {m['planner']}, partial clouds, {run_setup(m)}", "",
             (f"normalgrasp {m['version']}; {s['scenes']} scenes of {c['objects'][0]}-{c['objects'][1]} objects drawn "
              f"from {len(m['objects'])}, seed {m['seed']}, {m['workers']} workers, {m['seconds']:.0f} s wall time."),
             (f"Each attempt senses one partial view and executes the top grasp; success: the target lifted at least "
              f"{100 * m['physics']['success_height']:.1f} cm and still between the pads after a "
              f"{m['physics']['hold_time']:.0f} s hold. A scene ends when the table is clear, after "
              f"{c['max_failures']} failures in a row or after k + {c['extra_attempts']} attempts. "
              f"{contact_rule_sentence(m['physics'])} Objects in bold were cleared."), "",
             "| scene | objects | cleared | attempts | successes | neighbour hits | failures | end |",
             "|---|---|---|---|---|---|---|---|"]
    for r in results["scenes"]:
        shown = ", ".join(f"**{o}**" if o in r["cleared"] else o for o in r["present"])
        if r["stacked"]:
            shown += f" (dropped on the pile: {', '.join(r['stacked'])})"
        if r["outside"]:
            shown += f" (not counted, settled outside: {', '.join(r['outside'])})"
        why = ", ".join(f"{k} {v}" for k, v in Counter(a["reason"] for a in r["attempts"] if not a["success"]).most_common())
        ok = sum(int(a["success"]) for a in r["attempts"])
        hits = sum(int(a["neighbour_hit"]) for a in r["attempts"])
        lines.append(f"| {r['scene']} | {shown} | {len(r['cleared'])}/{len(r['present'])} | {len(r['attempts'])} | {ok} | "
                     f"{hits} | {why} | {r.get('reason', r['stop'])} |")
    cleared, success, hits = (_ratio(s[k], s[n]) for k, n in
                              (("cleared", "objects"), ("successes", "attempts"), ("neighbour_hits", "attempts")))
    by_outcome = ", ".join(f"{k} {v}" for k, v in s["neighbour_hits_by_outcome"].items()) or "none"
    lines += [f"| **total** | {s['objects']} objects | **{cleared}** | {s['attempts']} | **{success}** | {hits} | | |", "",
              (f"Clearance rate {cleared} of the objects present at the first attempt; grasp success {success} of the "
               f"attempts; neighbour hits in {hits} ({by_outcome}). Dropped on the pile for want of room: "
               f"{s['stacked']} object(s). Not counted: {s['outside']} object(s) that settled outside the area. Pushed "
               f"off the table during attempts: {s['lost']}.")]
    lines += ["", "## Failure reasons (attempts)", "", "| reason | attempts |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in s["failures"].items()]
    if s["no_grasp_reasons"]:
        lines += ["", "Why the planner returned no grasp:", ""]
        lines += [f"- {v} x {k}" for k, v in s["no_grasp_reasons"].items()]
    if s["planning_seconds_mean"] is not None:
        lines += ["", f"Planning time per view: mean {s['planning_seconds_mean']:.2f} s, max {s['planning_seconds_max']:.2f} s."]
    lines += parameter_markdown(m, ("clutter", "physics", "sensor"))
    if images:
        lines += ["## First view", ""]
        for path, caption in images:
            lines += [f"![{caption}]({path.as_posix()})", "", f"*{caption}*", ""]
    return "\n".join(lines)


def _ratio(a: int, b: int) -> str:
    return f"{a}/{b} ({100 * a / b:.0f}%)" if b else f"{a}/{b}"


__all__ = ["ClutterParams", "run_clutter", "run_scene", "summarise_clutter"]
