"""Clutter removal, as in the GPD and VGN experiments: objects on the table, grasped one at a time.

A scene (:func:`make_scene`) holds k objects (k uniform in ``ClutterParams.objects``), chosen
without replacement, in one of three layouts (``ClutterParams.layout``):

* ``scattered`` (the default, sessions 1-8): each object at a stable pose with a random yaw
  (:func:`.scene.random_placement`), dropped at a random position in a square of side ``area``
  at the table centre. A position is drawn again while the object's footprint circle (its posed
  render mesh's largest horizontal reach from its centre) overlaps one placed before; after
  ``placement_tries`` draws it is dropped from above the objects it overlaps instead
  (:func:`scattered_poses`).
* ``pile`` (VGN's *pile*): every object at a uniformly random orientation, stacked in a column
  inside a square box of inner side ``box`` (walls :data:`WALL_HEIGHT` high), each one's lowest
  point :data:`.scene.DROP_HEIGHT` above the previous one's top; all fall together, settle, the
  walls are removed and the heap settles again (:func:`pile_poses`).
* ``packed`` (VGN's *packed*): objects, tried in a random order, placed one by one standing
  (their tallest likely stable pose, :func:`.scene.random_placement` with ``standing``) with a
  random yaw at a random position whose footprint lies in the centred square of side ``area``; a
  position is drawn again while the object's collision parts touch one placed before; after
  ``placement_tries`` draws the object is left out ("unplaced") and the next one is tried,
  until k stand (:func:`packed_poses`).

All settle; an object whose centre then lies outside the square or below the table top is
removed and not counted.

An attempt (:func:`clear_table`): a new random camera (:func:`.sensor.random_camera`) aimed at
the remaining objects' centre takes one partial view of them and the table; the planner's top
grasp is executed by :func:`.trial.execute`, meant for the object whose surface is nearest the
grasp centre; after closing, the target is the object the pads touch. Success, failure reasons
and their criteria are those of the single-object trial (:data:`.trial.REASONS`). A lifted
target is removed from the simulation (:meth:`.scene.Scene.remove`). After every attempt the
hand is parked and the objects settle where they are: a failure is not undone (an unstable
simulation is reset to before the attempt). Objects pushed below the table top are removed as
lost. When a scene ends is :func:`round_end`'s rule (``ClutterParams.end_rule``): ``capped``
(the scattered layout's default) ends it when the table is clear, after ``max_failures``
failures in a row (a view without a grasp counts as one) or after k + ``extra_attempts``
attempts; ``vgn`` (the pile and packed default, VGN's rule) when the table is clear, at the
first view without a grasp, or after ``max_failures`` failed grasps in a row.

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
from ..frames import matrix_from_quaternion_wxyz, transform_points
from .benchmark import _plain, _write, cloud_png, contact_rule_sentence, parameter_markdown, run_episodes, run_setup
from .params import LAYOUTS, SimParams
from .planners import plan
from .scene import DROP_HEIGHT, TABLE_HALF, Scene, centre_world, random_placement, seen_surface
from .sensor import SensedCloud, SensorParams, mesh_scene, random_camera, sense
from .trial import Outcome, execute


END_RULES = ("capped", "vgn")
LAYOUT_DEFAULTS = {"scattered": {"objects": (3, 5), "end_rule": "capped"},  # sessions 1-8
                   "pile": {"objects": (5, 5), "end_rule": "vgn"}, "packed": {"objects": (5, 5), "end_rule": "vgn"}}
WALL_HEIGHT = 0.3  # m, the pile box's walls
WALL_THICKNESS = 0.01  # m
PILE_SETTLE = 2  # settle_time periods the pile gets inside the box before the walls go
PARKED_AT = (2.0, 0.0, 1.0)  # m; packed: objects not yet placed wait here, 0.5 m apart along x


@dataclass(frozen=True)
class ClutterParams:
    """Clutter-removal protocol parameters; metres.

    layout : 'scattered', 'pile' or 'packed' (see the module docstring).
    objects : (min, max) objects per scene, drawn uniformly (at most the number available);
        default (3, 5) for scattered, (5, 5) for pile and packed (VGN's 5).
    area : side of the square at the table centre where objects are placed (packed: their
        bounding boxes) and must stay.
    box : pile: inner side of the square box at the table centre the objects are dropped into.
    clearance : scattered: gap between the footprint circles of objects dropped side by side.
    placement_tries : scattered and packed: positions drawn per object before it is stacked
        (scattered) or left out (packed); pile: orientations drawn per object for one whose
        bounding box fits in the box (else the narrowest drawn is used).
    end_rule : 'capped' or 'vgn' (:func:`round_end`); default capped for scattered, vgn otherwise.
    max_failures : failures in a row that end a scene.
    extra_attempts : capped rule: a scene of k objects ends after k + extra_attempts attempts.
    """

    layout: str = "scattered"
    objects: "tuple | None" = None
    area: float = 0.3
    box: float = 0.22
    clearance: float = 0.0
    placement_tries: int = 50
    end_rule: "str | None" = None
    max_failures: int = 2
    extra_attempts: int = 2

    def __post_init__(self):
        if self.layout not in LAYOUTS:
            raise ConfigError(f"clutter.layout must be one of {', '.join(LAYOUTS)}, got {self.layout!r}")
        for name, value in LAYOUT_DEFAULTS[self.layout].items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        object.__setattr__(self, "objects", tuple(int(v) for v in self.objects))
        if len(self.objects) != 2 or not 1 <= self.objects[0] <= self.objects[1]:
            raise ConfigError(f"clutter.objects must be (min, max) with 1 <= min <= max, got {self.objects}")
        if self.end_rule not in END_RULES:
            raise ConfigError(f"clutter.end_rule must be one of {', '.join(END_RULES)}, got {self.end_rule!r}")
        if not 0 < self.area <= 2 * TABLE_HALF[0]:
            raise ConfigError(f"clutter.area must be in (0, {2 * TABLE_HALF[0]}] m, got {self.area}")
        if not 0 < self.box <= 2 * TABLE_HALF[0]:
            raise ConfigError(f"clutter.box must be in (0, {2 * TABLE_HALF[0]}] m, got {self.box}")
        if self.clearance < 0 or self.placement_tries < 1 or self.max_failures < 1 or self.extra_attempts < 0:
            raise ConfigError("clutter.clearance and extra_attempts must be >= 0, placement_tries and max_failures >= 1")


def round_end(outcomes: list, remaining: int, objects: int, clutter: ClutterParams) -> "str | None":
    """Why a scene ends after the views ``outcomes`` so far, or None while it goes on.

    outcomes : one entry per view, in order: True (the grasp lifted its target), False (a grasp
        was executed and failed) or None (the planner found no grasp).
    remaining : objects still on the table; objects : objects counted at the start (k).
    Returns ``clear``; with the ``vgn`` rule ``no grasp`` (the last view found none) or
    ``failures`` (the last ``max_failures`` grasps failed); with ``capped``, where a view
    without a grasp is a failure, ``failures`` or ``attempt limit`` (k + extra_attempts views).
    """
    if remaining == 0:
        return "clear"
    tail = outcomes[-clutter.max_failures:]
    failed = len(tail) == clutter.max_failures
    if clutter.end_rule == "vgn":
        if outcomes and outcomes[-1] is None:
            return "no grasp"
        return "failures" if failed and all(o is False for o in tail) else None
    if failed and not any(tail):
        return "failures"
    return "attempt limit" if len(outcomes) >= objects + clutter.extra_attempts else None


def scattered_poses(objs: list, clutter: ClutterParams, rng: np.random.Generator) -> tuple:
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


def box_walls(side: float) -> list:
    """The pile box: four walls ``(centre (3,), half sizes (3,))``, world frame, m, around the
    centred square of inner side ``side`` on the table."""
    a, t, h = 0.5 * side, 0.5 * WALL_THICKNESS, 0.5 * WALL_HEIGHT
    return [((sx * (a + t), sy * (a + t), h), (t + (a + t) * abs(sy), t + (a + t) * abs(sx), h))
            for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1))]


def pile_poses(objs: list, clutter: ClutterParams, rng: np.random.Generator) -> np.ndarray:
    """Drop poses ``objects2world (k, 4, 4)`` of the pile layout (see the module docstring): a
    uniformly random orientation per object (drawn again, up to ``placement_tries``, while its
    bounding box does not fit in the box with DROP_HEIGHT to spare on each side; the narrowest
    drawn otherwise), a random position inside the box, each object's lowest point DROP_HEIGHT
    above the previous one's top (the first DROP_HEIGHT above the table)."""
    poses, bottom = [], DROP_HEIGHT
    for obj in objs:
        verts = np.asarray(obj.render.vertices, dtype=float)
        best = None
        for _ in range(clutter.placement_tries):
            q = rng.normal(size=4)
            R = matrix_from_quaternion_wxyz(q / np.linalg.norm(q))
            spread = np.ptp(verts @ R.T, axis=0)[:2].max()
            if best is None or spread < best[1]:
                best = (R, spread)
            if spread <= clutter.box - 2 * DROP_HEIGHT:
                break
        R = best[0]
        posed = verts @ R.T
        lo, hi = posed.min(axis=0), posed.max(axis=0)
        room = np.maximum(0.5 * (clutter.box - (hi - lo)[:2]) - DROP_HEIGHT, 0.0)
        object2world = np.eye(4)
        object2world[:3, :3] = R
        object2world[:2, 3] = rng.uniform(-room, room) - 0.5 * (lo + hi)[:2]
        object2world[2, 3] = bottom - lo[2]
        bottom += hi[2] - lo[2] + DROP_HEIGHT
        poses.append(object2world)
    return np.array(poses)


def packed_poses(scene: Scene, count: int, clutter: ClutterParams, rng: np.random.Generator) -> tuple:
    """Place ``scene``'s objects one by one, in order, standing, without contact, until ``count``
    stand (see the module docstring): ``objects2world (n, 4, 4)``, ``placed (n,) bool`` and
    ``tried``, the number of objects tried (the first ones). An object not placed keeps its
    parking place (:data:`PARKED_AT`, off the table), where the scene leaves it."""
    n = len(scene.objs)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, 3] = np.asarray(PARKED_AT) + np.outer(np.arange(n), (0.5, 0.0, 0.0))
    scene.place(np.arange(n), poses)
    placed = np.zeros(n, bool)
    half, tried = 0.5 * clutter.area, 0
    for j, obj in enumerate(scene.objs):
        if placed.sum() == count:
            break
        tried += 1
        verts = np.asarray(obj.render.vertices, dtype=float)
        for _ in range(clutter.placement_tries):
            object2world = random_placement(obj, rng, standing=True)
            posed = transform_points(object2world, verts)
            lo, hi = posed.min(axis=0), posed.max(axis=0)
            room = np.maximum(half - 0.5 * (hi - lo)[:2], 0.0)
            object2world[:2, 3] += rng.uniform(-room, room) - 0.5 * (lo + hi)[:2]
            if not np.isin(scene.place(j, object2world), np.flatnonzero(placed)).any():
                poses[j], placed[j] = object2world, True
                break
        else:
            scene.place(j, poses[j])
    return poses, placed, tried


def make_scene(assets: list, seed, gripper, params: SimParams, clutter: ClutterParams) -> tuple:
    """A settled scene of ``clutter.layout`` from ``seed`` (an int or a SeedSequence):
    ``(scene, rng, placement)``, the generator left where the attempts take it up;
    ``placement`` names the objects dropped on others (``stacked``, scattered), those left out
    for want of room (``unplaced``, packed) and those removed because they settled outside the
    square or off the table (``outside``)."""
    rng = np.random.default_rng(seed)
    k = min(int(rng.integers(clutter.objects[0], clutter.objects[1] + 1)), len(assets))
    placement = {"stacked": [], "unplaced": []}
    if clutter.layout == "packed":  # objects tried in a random order until k stand, as VGN draws one per try
        candidates = [assets[i] for i in rng.permutation(len(assets))]
        objects2world, placed, tried = packed_poses(Scene(candidates, gripper, params), k, clutter, rng)
        objs = [o for o, ok in zip(candidates, placed) if ok]
        scene = Scene(objs, gripper, params)
        scene.drop(objects2world[placed])
        placement["unplaced"] = [o.name for o, ok in zip(candidates[:tried], placed) if not ok]
        placement["outside"] = remove_fallen(scene, clutter.area)
        return scene, rng, placement
    objs = [assets[i] for i in rng.choice(len(assets), size=k, replace=False)]
    if clutter.layout == "scattered":
        scene = Scene(objs, gripper, params)
        objects2world, stacked = scattered_poses(objs, clutter, rng)
        scene.drop(objects2world)
        placement["stacked"] = [o.name for o, up in zip(objs, stacked) if up]
    elif clutter.layout == "pile":
        scene = Scene(objs, gripper, params, walls=box_walls(clutter.box))
        scene.drop(pile_poses(objs, clutter, rng))
        for _ in range(PILE_SETTLE - 1):
            scene.settle()
        scene.remove_walls()
        scene.settle()
    placement["outside"] = remove_fallen(scene, clutter.area)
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
    """Sense, plan and grasp until the scene ends (:func:`round_end`); returns ``(attempts,
    stop)``: one JSON-ready dict per view (a view without a grasp included, reason ``no grasp``)
    and why the scene ended."""
    objects = int(scene.present.sum())
    attempts, outcomes = [], []
    stop = round_end(outcomes, objects, objects, clutter)
    while stop is None:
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
        record["lost"] = remove_fallen(scene, area=2 * TABLE_HALF[0])  # fell to the floor, or was flung off the table
        attempts.append(record)
        outcomes.append(record["success"] if len(grasps) else None)
        stop = round_end(outcomes, int(scene.present.sum()), objects, clutter)
    return attempts, stop


def run_scene(assets: list, seed, planner: str = "normalgrasp", params: SimParams = SimParams(),
              sensor: SensorParams = SensorParams(), clutter: ClutterParams = ClutterParams(),
              config: DetectorConfig | None = None) -> dict:
    """One clutter scene from ``seed``: layout, attempts until it ends. Returns a JSON-ready dict."""
    t0 = time.perf_counter()
    config = config or DetectorConfig()
    scene, rng, placement = make_scene(assets, seed, config.gripper, params, clutter)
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
        return {"scene": s, "objects": [], "stacked": [], "unplaced": [], "outside": [], "present": [], "cleared": [], "lost": [],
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
    scene, rng, _ = make_scene(assets, np.random.SeedSequence([seed, 0]), config.gripper, params, clutter)
    path = out / "scenes" / "scene0_view0.png"
    cloud_png(sense_scene(scene, sensor, rng), config, path)
    a = first[0]
    outcome = "success" if a["success"] else a["reason"]
    caption = (f"scene 0, first view: {len(records[0]['present'])} objects and the detector's grasps; "
               f"rank 1, on {a['target']}, was executed: {outcome}")
    return [(path.relative_to(out), caption)]


def summarise_clutter(records: list) -> dict:
    """Totals over the scenes: clearance, grasp success and neighbour hits, failure reasons.

    ``success_rate`` is successes per view (a view without a grasp counts as a failed attempt);
    ``grasp_success_rate`` is VGN's and GIGA's: successes per executed grasp (views without a
    grasp left out). ``clearance_rate`` (VGN's percent cleared) is objects lifted off the table
    per object counted at the start, over all scenes."""
    attempts = [a for r in records for a in r["attempts"]]
    present = sum(len(r["present"]) for r in records)
    cleared = sum(len(r["cleared"]) for r in records)
    ok = sum(int(a["success"]) for a in attempts)
    hits = sum(int(a["neighbour_hit"]) for a in attempts)
    n = len(attempts)
    grasps = sum(int(a["reason"] != "no grasp") for a in attempts)
    times = [a["planning_seconds"] for a in attempts]
    return {
        "scenes": len(records), "objects": present, "cleared": cleared, "clearance_rate": cleared / present if present else 0.0,
        "attempts": n, "successes": ok, "success_rate": ok / n if n else 0.0,
        "grasps": grasps, "grasp_success_rate": ok / grasps if grasps else 0.0,
        "neighbour_hits": hits, "neighbour_hit_rate": hits / n if n else 0.0,
        "neighbour_hits_by_outcome": dict(Counter("success" if a["success"] else a["reason"]
                                                  for a in attempts if a["neighbour_hit"]).most_common()),
        "failures": dict(Counter(a["reason"] for a in attempts if not a["success"]).most_common()),
        "no_grasp_reasons": dict(Counter(a["planner_reason"] for a in attempts if a["reason"] == "no grasp").most_common()),
        **{key: sum(len(r.get(key, [])) for r in records) for key in ("stacked", "unplaced", "outside", "lost")},
        "stops": dict(Counter(r.get("reason", r["stop"]) for r in records).most_common()),
        "planning_seconds_mean": float(np.mean(times)) if times else None,
        "planning_seconds_max": float(np.max(times)) if times else None,
    }


def clutter_markdown(results: dict, images=()) -> str:
    """The report: a row per scene and the totals, failure reasons, all parameters, the first view."""
    m, s, c = results["meta"], results["summary"], results["meta"]["clutter"]
    lines = [f"# Simulated clutter removal: {m['planner']}, partial clouds, {run_setup(m)}", "",
             (f"normalgrasp {m['version']}; {s['scenes']} {c['layout']} scenes of "
              f"{'-'.join(map(str, sorted(set(c['objects']))))} objects drawn from {len(m['objects'])}, seed {m['seed']}, {m['workers']} workers, "
              f"{m['seconds']:.0f} s wall time."),
             (f"Each attempt senses one partial view and executes the top grasp; success: the target lifted at least "
              f"{100 * m['physics']['success_height']:.1f} cm and still between the pads after a "
              f"{m['physics']['hold_time']:.0f} s hold. {END_RULE_SENTENCES[c['end_rule']].format(**c)} "
              f"{contact_rule_sentence(m['physics'])} Objects in bold were cleared."), "",
             "| scene | objects | cleared | attempts | successes | neighbour hits | failures | end |",
             "|---|---|---|---|---|---|---|---|"]
    for r in results["scenes"]:
        shown = ", ".join(f"**{o}**" if o in r["cleared"] else o for o in r["present"])
        if r["stacked"]:
            shown += f" (dropped on the pile: {', '.join(r['stacked'])})"
        if r.get("unplaced"):
            shown += f" (not placed, no room: {', '.join(r['unplaced'])})"
        if r["outside"]:
            shown += f" (not counted, settled outside: {', '.join(r['outside'])})"
        why = ", ".join(f"{k} {v}" for k, v in Counter(a["reason"] for a in r["attempts"] if not a["success"]).most_common())
        ok = sum(int(a["success"]) for a in r["attempts"])
        hits = sum(int(a["neighbour_hit"]) for a in r["attempts"])
        lines.append(f"| {r['scene']} | {shown} | {len(r['cleared'])}/{len(r['present'])} | {len(r['attempts'])} | {ok} | "
                     f"{hits} | {why} | {r.get('reason', r['stop'])} |")
    cleared, success, grasp_success, hits = (_ratio(s[k], s[n]) for k, n in (
        ("cleared", "objects"), ("successes", "attempts"), ("successes", "grasps"), ("neighbour_hits", "attempts")))
    by_outcome = ", ".join(f"{k} {v}" for k, v in s["neighbour_hits_by_outcome"].items()) or "none"
    lines += [f"| **total** | {s['objects']} objects | **{cleared}** | {s['attempts']} | **{success}** | {hits} | | |", "",
              (f"Clearance rate (VGN's percent cleared) {cleared} of the objects present at the first attempt; grasp "
               f"success {success} of the views (a view without a grasp counted as a failed attempt), "
               f"{grasp_success} of the executed grasps (VGN's and GIGA's grasp success rate); neighbour hits in "
               f"{hits} ({by_outcome}). Dropped on the pile for want of room: {s['stacked']} object(s). Not placed "
               f"for want of room: {s.get('unplaced', 0)}. Not counted: {s['outside']} object(s) that settled outside "
               f"the area. Pushed off the table during attempts: {s['lost']}.")]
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


END_RULE_SENTENCES = {
    "capped": "A scene ends when the table is clear, after {max_failures} failures in a row (a view without a grasp "
              "counts as one) or after k + {extra_attempts} attempts.",
    "vgn": "A scene ends (VGN's rule) when the table is clear, at the first view without a grasp, or after "
           "{max_failures} failed grasps in a row.",
}


def _ratio(a: int, b: int) -> str:
    return f"{a}/{b} ({100 * a / b:.0f}%)" if b else f"{a}/{b}"


__all__ = ["ClutterParams", "LAYOUTS", "make_scene", "round_end", "run_clutter", "run_scene", "summarise_clutter"]
