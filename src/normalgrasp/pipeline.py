"""``detect()``: the stages of thesis Algorithm 1 in order, each timed and counted.

Each stage is one function below. It runs its stage module's work, reports its counts and time,
and returns a small dataclass that the next stage takes:

* load (:func:`as_cloud`, :func:`check_scale`) -> :class:`~normalgrasp.io.Cloud`
* preprocess (:mod:`.preprocess`) -> :class:`~normalgrasp.preprocess.Scene`
* normals, segmentation, completion (:mod:`.normals`, :mod:`.segmentation`, :mod:`.completion`) -> :class:`Surface`
* sampling (:mod:`.sampling`) -> :class:`Samples`
* contacts (:mod:`.contacts`) -> :class:`Closed`
* collision (:class:`~normalgrasp.collision.HandCheck`, walked best first by :mod:`.ranking`) -> :class:`Checked`
* robustness, ranking (:mod:`.robustness`, :mod:`.ranking`) -> :class:`Pool`

and :func:`_result` builds the :class:`~normalgrasp.result.GraspResult`, with or without grasps.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .collision import HandCheck, Verdict
from .completion import FreeSpace, angular_pitch, complete
from .config import DetectorConfig
from .contacts import (STATUS, Candidates, candidates_from_contacts, close_at_depths, close_fingers, close_one,
                       required_rooms)
from .errors import InputError
from .holding import contact_area, gravity_lever, holding, hull_volume
from .io import Cloud, load_cloud, make_cloud
from .normals import estimate_normals, orient_input
from .preprocess import Scene, check_viewpoint, preprocess, roi_index
from .ranking import alike, duplicates_of, select, select_per_object, spread
from .result import GraspResult
from .robustness import evaluate as evaluate_robustness
from .sampling import candidate_frames, depth_variants, desired_normals, level, level_duplicates, outline_duplicates
from .segmentation import split_touching
from .spatial import Grid, build_grid, thinned

MIN_POINTS = 10
MAX_EXTENT_M, MIN_EXTENT_M = 5.0, 0.005
REJECTED_KEPT = 500
POOL_BUDGET = 4096  # candidates checked for the robustness pool once top_k are found: bounds the collision time

__all__ = ["detect", "GraspResult", "as_cloud", "check_scale"]


@dataclass(frozen=True)
class Surface:
    """The points grasps are planned on, world frame, metres: the seen points preprocessing kept,
    followed (after completion) by the points completion guessed.

    points_world, normals_world : (n, 3) float, C-contiguous
    object_ids : (n,) int, the object of each point (-1: none): preprocessing's clusters until
        segmentation splits them
    guessed : (n,) bool, the point was guessed by completion (the first ``n_seen`` were seen)
    free_space : what a single view saw to be empty (:class:`~normalgrasp.completion.FreeSpace`),
        None for a complete cloud or before completion
    """

    points_world: np.ndarray
    normals_world: np.ndarray
    object_ids: np.ndarray
    guessed: np.ndarray
    free_space: "FreeSpace | None" = None


@dataclass(frozen=True)
class Samples:
    """The sampled points and the frames of their candidates (thesis 3.3.3).

    chosen : (s,) row in the surface of each sample (a sample low on a tilted surface comes twice,
        the second time with a level closing axis: ``level_axes`` of them, at the end)
    samples_world : (s, 3); x, u, v : (s, 3) closing axes and footprint bases (:func:`~normalgrasp.sampling.candidate_frames`)
    widths : (w,) nominal openings, m; rotations : steps about the closing axis
    up_world : (3,) the vertical (the table normal, else towards the camera)
    grid : the :class:`~normalgrasp.spatial.Grid` of the surface points; points_in_cells : those points in its cell order
    """

    chosen: np.ndarray
    samples_world: np.ndarray
    x: np.ndarray
    u: np.ndarray
    v: np.ndarray
    widths: np.ndarray
    rotations: int
    up_world: np.ndarray
    level_axes: int
    grid: Grid
    points_in_cells: np.ndarray

    @property
    def count(self) -> int:
        """Candidates: every sample, rotation and width."""
        return len(self.chosen) * self.rotations * len(self.widths)


@dataclass(frozen=True)
class Closed:
    """The contacts stage's candidates that closed on two contacts, and how many of the others
    failed for each reason (:data:`~normalgrasp.contacts.STATUS`)."""

    candidates: Candidates
    rejected_by: dict

    @property
    def reason(self) -> str:
        top = max(self.rejected_by, key=self.rejected_by.get)
        return f"contacts: no candidate closed on two contacts (most common: {top})"


@dataclass(frozen=True)
class Checked:
    """The collision stage's outcome.

    pool : the best collision-free candidates, spread over the object(s), best first: what
        robustness re-evaluates
    checked : (c,) the candidates evaluated; verdicts : (n,) int8, the
        :class:`~normalgrasp.collision.Verdict` of every candidate (-1: not evaluated)
    radius : the spread radius, m
    """

    pool: "Pool"
    checked: np.ndarray
    verdicts: np.ndarray
    radius: float

    @property
    def n_free(self) -> int:
        return int((self.verdicts[self.checked] == Verdict.FREE).sum())

    def rejected(self, candidates: Candidates, count: int) -> dict:
        """The first ``count`` rejected candidates, best first: poses, widths, openings, scores, reasons."""
        idx = self.checked[self.verdicts[self.checked] > 0][:count]
        return {"grasps2world": candidates.poses(idx), "widths": candidates.widths[idx], "openings": candidates.openings[idx],
                "scores": candidates.scores[idx], "reasons": [Verdict(v).reason for v in self.verdicts[idx]]}


@dataclass(frozen=True)
class Pool:
    """Grasps in rank order and what the later stages find of each.

    index : (p,) the candidate each one is; grasps2world : (p, 4, 4); object_ids : (p,) its object
    robustness, robust_scores, friction_cone : (p,), set by the robustness stage (:mod:`normalgrasp.robustness`)
    contacts_world (p, 2, 3), contact_areas (p, 2), gravity_levers (p,), holding (p,): set by the
    holding stage (:mod:`normalgrasp.holding`)
    """

    index: np.ndarray
    grasps2world: np.ndarray
    object_ids: np.ndarray
    robustness: "np.ndarray | None" = None
    robust_scores: "np.ndarray | None" = None
    friction_cone: "np.ndarray | None" = None
    contacts_world: "np.ndarray | None" = None
    contact_areas: "np.ndarray | None" = None
    gravity_levers: "np.ndarray | None" = None
    holding: "np.ndarray | None" = None

    def __len__(self) -> int:
        return len(self.index)

    def take(self, rows: np.ndarray) -> "Pool":
        return Pool(*(None if a is None else a[rows] for a in (getattr(self, f.name) for f in dataclasses.fields(self))))


class _Report:
    """The stages' counts and seconds (``stages``) and the result's ``warnings``, one line each."""

    def __init__(self, progress=None):
        self.stages: list = []
        self.warnings: list = []
        self.progress = progress
        self._t = time.perf_counter()

    def stage(self, name: str, count_in: int, count_out: int, **details):
        now = time.perf_counter()
        self.stages.append({"stage": name, "seconds": round(now - self._t, 6), "in": int(count_in), "out": int(count_out), **details})
        self._t = now
        if self.progress is not None:
            self.progress(name)


def as_cloud(points, normals=None, units="m", camera2world=None, viewpoint_world=None) -> Cloud:
    """A :class:`Cloud` from a Cloud, an Open3D point cloud, an (n, 3)/(n, 6) array or a file path."""
    if isinstance(points, Cloud):
        return points
    if isinstance(points, (str, Path)):
        return load_cloud(points, units=units, camera2world=camera2world, viewpoint_world=viewpoint_world)
    if hasattr(points, "points") and hasattr(points, "has_normals"):  # open3d.geometry.PointCloud
        if normals is None and points.has_normals():
            normals = np.asarray(points.normals)
        colors = np.asarray(points.colors) if points.has_colors() else None
        return make_cloud(np.asarray(points.points), normals, colors, camera2world, units, "<open3d>", viewpoint_world)
    return make_cloud(points, normals, None, camera2world, units, viewpoint_world=viewpoint_world)


def check_scale(points_world: np.ndarray, source: str) -> None:
    if len(points_world) < MIN_POINTS:
        raise InputError(f"{source}: {len(points_world)} valid points, at least {MIN_POINTS} are needed")
    sample = thinned(points_world)
    extent = float(np.max(np.percentile(sample, 98, axis=0) - np.percentile(sample, 2, axis=0)))
    if extent > MAX_EXTENT_M:
        raise InputError(f"{source}: the cloud spans {extent:.0f} m; is it in millimetres? pass --units mm (units='mm')")
    if extent < MIN_EXTENT_M:
        raise InputError(f"{source}: the cloud spans only {extent * 1000:.2f} mm; check its units (normalgrasp works in metres)")


def detect(points, normals=None, config: DetectorConfig | None = None, *, units: str = "m",
           camera2world=None, viewpoint_world=None, reachable=None, progress=None) -> GraspResult:
    """Detect parallel-jaw grasps on a point cloud.

    Parameters
    ----------
    points : (n, 3) or (n, 6) float array (metres, camera frame unless ``camera2world``), an
        Open3D ``PointCloud``, a :class:`Cloud`, or a path to a cloud file.
    normals : (n, 3) float, optional surface normals of ``points``.
    config : DetectorConfig, optional; the defaults follow the thesis.
    camera2world : (4, 4) optional transform from the camera frame to the world (robot) frame.
    viewpoint_world : (3,) optional camera position for clouds given directly in the world frame
        (default: the camera2world origin); single-view normals are oriented towards it.
    reachable : optional callable taking poses ``(m, 4, 4)`` gripper2world and returning a bool
        mask ``(m,)``: your robot's reachability (IK) test. Rejected poses count as collisions.
    progress : optional callable, called with each stage's name when it ends.

    Returns
    -------
    GraspResult, with no grasps and a ``reason`` when no candidate survives.
    """
    config = config or DetectorConfig()
    report = _Report(progress)
    cloud = _load(points, normals, units, camera2world, viewpoint_world, config, report)
    scene = _preprocess(cloud, config, report)
    if not scene.object_mask.any():
        where = "above the table plane" if scene.plane is not None else "in the cloud"
        return _result(cloud, scene, config, report, f"preprocess: no object found {where}")
    surface = _normals(cloud, scene, config, report)
    surface = _segmentation(scene, surface, config, report)
    surface = _completion(cloud, scene, surface, config, report)
    samples = _sampling(cloud, scene, surface, config, report)
    closed = _contacts(scene, surface, samples, config, report)
    if not len(closed.candidates):
        return _result(cloud, scene, config, report, closed.reason)
    cands = closed.candidates
    checked = _collision(scene, surface, samples, cands, config, report, reachable)
    pool = _robustness(scene, surface, samples, cands, checked.pool, config, report)
    pool = _holding(scene, surface, samples, cands, pool, config, report)
    ranked = _ranking(cands, checked, pool, config, report)
    rejected = checked.rejected(cands, REJECTED_KEPT)
    if not len(ranked):
        return _result(cloud, scene, config, report, _why_none(checked, pool, config), rejected)
    return _result(cloud, scene, config, report, None, rejected, cands, ranked)


def _load(points, normals, units, camera2world, viewpoint_world, config: DetectorConfig, report: _Report) -> Cloud:
    cloud = as_cloud(points, normals, units, camera2world, viewpoint_world)
    check_scale(cloud.points_world[roi_index(cloud.points_world, config.preprocess)], cloud.source)  # what is detected on
    report.stage("load", len(cloud), len(cloud))
    return cloud


def _preprocess(cloud: Cloud, config: DetectorConfig, report: _Report) -> Scene:
    single_view = config.normals.orientation == "camera"
    view = _view(cloud, config.completion) if single_view else None
    scene = preprocess(cloud.points_world, cloud.camera_position_world, config.preprocess, config.seed, view)
    if single_view:  # a single view's normals face its viewpoint: it must have seen the cloud
        check_viewpoint(np.concatenate([scene.points_world, scene.table_points_world]), cloud.camera_position_world,
                        scene.plane, scene.table_points_world)
    report.stage("preprocess", len(cloud), int(scene.object_mask.sum()), **scene.counts)
    return scene


def _normals(cloud: Cloud, scene: Scene, config: DetectorConfig, report: _Report) -> Surface:
    points_world = np.ascontiguousarray(scene.points_world)
    if cloud.normals_world is not None and config.normals.use_input:  # as given, unless they point inwards
        normals_world, flipped = orient_input(points_world, cloud.normals_world[scene.kept_index],
                                              cloud.camera_position_world, scene.object_ids, config.normals)
        source = "input" if flipped is None else "input, flipped"
        if flipped:
            report.warnings.append(flipped)
    else:
        normals_world = estimate_normals(points_world, cloud.camera_position_world, config.normals,
                                         scene.neighbours, scene.neighbour_distances)
        source = "estimated"
    normals_world = np.ascontiguousarray(normals_world)
    report.stage("normals", len(points_world), len(points_world), source=source)
    return Surface(points_world, normals_world, scene.object_ids, np.zeros(len(points_world), bool))


def _segmentation(scene: Scene, surface: Surface, config: DetectorConfig, report: _Report) -> Surface:
    object_ids = split_touching(surface.points_world, surface.normals_world, scene.object_ids, scene.plane,
                                config.segmentation)
    report.stage("segmentation", int((scene.object_ids >= 0).sum()), int(object_ids.max() + 1),
                 clusters=int(scene.object_ids.max() + 1), objects=int(object_ids.max() + 1))
    return dataclasses.replace(surface, object_ids=object_ids)


def view_free_space(cloud: Cloud, scene: Scene, params) -> FreeSpace:
    """What the single view ``cloud`` saw (:class:`~normalgrasp.completion.FreeSpace`), its view
    bins laid out about the line of sight to the preprocessed ``scene``'s objects and the table's
    vertical: moving the scene and the camera together moves the bins with them (the one
    pre-processing built, if it did)."""
    if scene.free_space is not None:
        return scene.free_space
    up_world = None if scene.plane is None else scene.plane.normal
    centre_world = scene.points_world.mean(axis=0) if len(scene.points_world) else None
    return _view(cloud, params)(up_world, centre_world)


def _view(cloud: Cloud, params):
    """``view(up_world, centre_world)``: what the single view ``cloud`` saw, its bins laid out about
    the table's vertical and the line of sight to ``centre_world`` (:func:`preprocess`'s ``view``)."""
    return lambda up_world, centre_world: FreeSpace(cloud.camera_position_world, cloud.points_world, params, up_world,
                                                    centre_world)


def _completion(cloud: Cloud, scene: Scene, surface: Surface, config: DetectorConfig, report: _Report) -> Surface:
    params = config.completion
    single_view = config.normals.orientation == "camera"  # a complete cloud has no hidden side to guess
    free_space = view_free_space(cloud, scene, params) if single_view else None
    pitch = 0.0
    if free_space is not None and scene.neighbour_distances is not None and scene.neighbour_distances.shape[1] > 1:
        pitch = angular_pitch(surface.points_world, scene.neighbour_distances[:, 1], cloud.camera_position_world)
    guessed, guessed_normals, guessed_ids = complete(surface.points_world, surface.normals_world, surface.object_ids,
                                                     scene.plane, free_space, params, pitch)
    n_seen = len(surface.points_world)
    points_world, normals_world = surface.points_world, surface.normals_world
    if len(guessed):
        points_world = np.ascontiguousarray(np.concatenate([points_world, guessed]))
        normals_world = np.ascontiguousarray(np.concatenate([normals_world, guessed_normals]))
    report.stage("completion", n_seen, len(points_world), method=params.method if single_view else "none", added=len(guessed))
    return Surface(points_world, normals_world, np.concatenate([surface.object_ids, guessed_ids]),
                   np.arange(len(points_world)) >= n_seen, free_space)


def _sampling(cloud: Cloud, scene: Scene, surface: Surface, config: DetectorConfig, report: _Report) -> Samples:
    rng = np.random.default_rng(config.seed)
    g, params = config.gripper, config.sampling
    points_world = surface.points_world
    region = np.flatnonzero(scene.object_mask)
    chosen = region[params.sample(points_world[region], rng, surface.object_ids[region])]
    samples_world = points_world[chosen]
    grid = build_grid(points_world, max(0.01, 0.5 * g.pad_width))
    mean_normals = desired_normals(grid, points_world, surface.normals_world, samples_world, 0.5 * g.pad_width)
    up = scene.plane.normal if scene.plane is not None else _unit(cloud.camera_position_world - samples_world.mean(axis=0))
    again = level_duplicates(samples_world, mean_normals, scene.plane, params.level_below)
    levelled = level(mean_normals[again], up)
    if params.outline_axes and scene.plane is not None and surface.guessed.any():
        outline, sides = outline_duplicates(samples_world, mean_normals, points_world, surface.normals_world,
                                            surface.guessed, up, 0.5 * g.pad_width, exclude=again)
        again, levelled = np.concatenate([again, outline]), np.concatenate([levelled, sides])
    if len(again):
        chosen = np.concatenate([chosen, chosen[again]])
        samples_world = points_world[chosen]
        mean_normals = np.concatenate([mean_normals, levelled])
    x, u, v = candidate_frames(mean_normals, up, params.rotations, rng)
    samples = Samples(chosen, samples_world, x, u, v, params.resolved_widths(g.max_opening), params.rotations, up,
                      len(again), grid, grid.in_cell_order(points_world)[0])
    report.stage("sampling", len(region), samples.count, samples=len(chosen) - samples.level_axes,
                 level_axes=samples.level_axes, rotations=params.rotations, widths=[float(w) for w in samples.widths])
    return samples


def _contacts(scene: Scene, surface: Surface, samples: Samples, config: DetectorConfig, report: _Report) -> Closed:
    g, params, s = config.gripper, config.contacts, samples
    points_world, normals_world, guessed = surface.points_world, surface.normals_world, surface.guessed
    status, s_min, s_max, score, n_left, n_right, n_guessed, thinned = close_fingers(
        points_world, normals_world, s.grid, s.samples_world, s.x, s.u, s.v, s.widths, g, params, s.rotations, guessed)
    cands = candidates_from_contacts(status, s_min, s_max, score, s.samples_world, s.x, s.u, s.v, g, params,
                                     s.rotations, n_guessed, n_left, n_right)
    tips = max(config.sampling.tip_clearance, config.collision.plane_clearance)
    deeper = (depth_variants(s.samples_world, s.x, s.u, s.v, s.rotations, scene.plane, g, tips, params.contact_depth,
                             least=config.collision.plane_clearance)
              if config.sampling.search_depth else ([],) * 3)
    if len(deeper[0]):
        cands = cands.concat(close_at_depths(points_world, normals_world, s.grid, s.samples_world, s.x, s.u, s.v,
                                             s.widths, g, params, s.rotations, *deeper, guessed))
    numbers = np.bincount(status.ravel(), minlength=len(STATUS))
    rejected_by = {STATUS[c]: int(n) for c, n in enumerate(numbers) if c != 0 and n}
    roomy = np.all(cands.rooms() >= required_rooms(cands.guessed, params), axis=1)
    if not roomy.all():
        rejected_by["too little room between a pad and its contact"] = int((~roomy).sum())
        cands = cands.take(np.flatnonzero(roomy))
    dense = {"thinned_samples": int(thinned.sum())} if thinned.any() else {}  # only where the bound engages
    report.stage("contacts", samples.count, len(cands), rejected=rejected_by, depth_variants=len(deeper[0]), **dense)
    return Closed(cands, rejected_by)


def _collision(scene: Scene, surface: Surface, samples: Samples, cands: Candidates, config: DetectorConfig,
               report: _Report, reachable) -> Checked:
    """The collision verdicts of the best candidates, walked best first until the robustness
    stage's pool is full (every candidate with ``collision.exhaustive``)."""
    g, p, ranking = config.gripper, config.collision, config.ranking
    check = HandCheck(cands, surface.points_world, samples.grid, samples.points_in_cells, g, p, scene.plane,
                      surface.free_space, reachable)
    evaluate = check
    if p.exhaustive:
        free_all, poses_all = check(np.arange(len(cands)))
        evaluate = lambda idx: (free_all[idx], poses_all[idx])  # noqa: E731
    # a pool of the best collision-free candidates, spread over the object, for the robustness stage
    pool_params = dataclasses.replace(ranking, top_k=max(config.robustness.candidates, ranking.top_k))
    radius = max(g.pad_width, g.pad_height) if ranking.spread_radius is None else ranking.spread_radius
    unlike = lambda poses, kept: (alike(poses, kept, radius, ranking.spread_angle)  # noqa: E731
                                  | duplicates_of(poses, kept, ranking))
    objects = surface.object_ids[samples.chosen[cands.sample]]  # the object of every candidate
    if ranking.per_object:
        kept, kept_poses, checked = select_per_object(cands.scores, evaluate, pool_params, objects, unlike,
                                                      ranking.top_k, POOL_BUDGET)
    else:
        kept, kept_poses, checked = select(cands.scores, evaluate, pool_params, unlike, ranking.top_k, POOL_BUDGET)
    if p.exhaustive:
        checked = np.arange(len(cands))
    tally = np.bincount(check.verdicts[checked], minlength=len(Verdict))
    report.stage("collision", len(checked), int(tally[Verdict.FREE]), unchecked=int(len(cands) - len(checked)),
                 **{v.reason.replace(" ", "_"): int(tally[v]) for v in Verdict if v != Verdict.FREE})
    return Checked(Pool(kept, kept_poses, objects[kept]), checked, check.verdicts, radius)


def _robustness(scene: Scene, surface: Surface, samples: Samples, cands: Candidates, pool: Pool,
                config: DetectorConfig, report: _Report) -> Pool:
    robust, robust_scores, cone = evaluate_robustness(
        surface.points_world, surface.normals_world, surface.guessed, surface.object_ids, samples.grid,
        pool.grasps2world, cands.openings[pool.index], pool.object_ids, config.gripper, config.contacts,
        config.collision, scene.plane, config.robustness, config.seed, samples.points_in_cells)
    if robust_scores is None:
        robust_scores = cands.scores[pool.index]
    report.stage("robustness", len(pool), int((robust > 0).sum()), perturbations=config.robustness.perturbations)
    return dataclasses.replace(pool, robustness=robust, robust_scores=robust_scores, friction_cone=cone)


def _ranking(cands: Candidates, checked: Checked, pool: Pool, config: DetectorConfig, report: _Report) -> Pool:
    """The pool re-ranked by ``ranking.key`` (the robust score times ``holding`` with
    ``holding.rank``; the 'confidence' key replaces both) and spread: the grasps returned, best first."""
    ranking = config.ranking
    keys = pool.robust_scores
    if config.holding.rank:
        keys = keys * np.nan_to_num(pool.holding, nan=1.0)
    if ranking.key == "confidence" and len(pool):
        from .confidence import predict

        i = pool.index
        keys = predict(cands.scores[i], pool.robustness, cands.guessed[i], cands.widths[i], cands.openings[i],
                       config.gripper.max_opening)
    steady = np.flatnonzero(pool.robustness >= config.robustness.min_robustness)
    groups = pool.object_ids[steady] if ranking.per_object else None
    ranked = pool.take(steady[spread(pool.grasps2world[steady], keys[steady], ranking, checked.radius, groups)])
    report.stage("ranking", checked.n_free, len(ranked))
    return ranked


def _why_none(checked: Checked, pool: Pool, config: DetectorConfig) -> str:
    """Why no grasp is left after ranking, by the first stage that let none through."""
    if checked.n_free == 0:
        return "collision: every candidate that closed on two contacts hits the table or the cloud"
    if len(pool):
        r = config.robustness
        return (f"robustness: no grasp holds under {100 * r.min_robustness:.0f}% of poses {1000 * r.translation:.0f} mm "
                f"and {np.degrees(r.rotation):.0f} deg off")
    return f"ranking: no grasp scores at least {config.ranking.min_score}"


def _holding(scene: Scene, surface: Surface, samples: Samples, cands: Candidates, pool: Pool, config: DetectorConfig,
             report: _Report) -> Pool:
    """Stage 8b: each pool grasp's contacts, contact areas, gravity lever and ``holding``
    (:mod:`normalgrasp.holding`); each pad's contact points found again by
    :func:`~normalgrasp.contacts.close_one` at the grasp's pose, on the points near its pads.
    Without a table plane the direction of gravity is not known: ``holding`` is NaN (not
    ranked on), and the lever is taken about the camera's direction, as before."""
    points_world, g = surface.points_world, config.gripper
    best = cands.take(pool.index)
    starts = best.sample_points()
    k = len(pool)
    contacts_world, areas, levers, volumes = np.zeros((k, 2, 3)), np.zeros((k, 2)), np.zeros(k), np.zeros(k)
    objects = {}  # object id -> (centroid, hull volume) of its seen and guessed points
    for t in np.unique(pool.object_ids):
        mine = points_world[surface.object_ids == t] if t >= 0 else np.zeros((0, 3))
        objects[int(t)] = (mine.mean(axis=0), hull_volume(mine)) if len(mine) else (None, 0.0)
    disagree = []
    for r in range(k):
        T = pool.grasps2world[r]
        width = samples.widths[best.width_index[r]]
        depth = config.contacts.contact_depth  # close_one's slab: -depth..width along x from the start
        middle = starts[r] + 0.5 * (width - depth) * T[:3, 0]
        reach = np.abs(T[:3, :3]) @ np.array([0.5 * (width + depth), 0.5 * g.pad_width, 0.5 * g.pad_height]) + 1e-6
        near = samples.grid.rows_in_box(middle - reach, middle + reach)
        _, _, _, left, right = close_one(points_world[near], starts[r], T[:3, 0], T[:3, 1], T[:3, 2], width, g,
                                         config.contacts)
        left, right = near[left], near[right]
        for pad, side, sign in ((0, left, -1.0), (1, right, 1.0)):
            if len(side):
                contacts_world[r, pad] = points_world[side].mean(axis=0)
                areas[r, pad] = contact_area((points_world[side] - T[:3, 3]) @ T[:3, 1:3])
            else:  # the plain-numpy twin disagrees with the kernel: the kernel's contact, on the closing axis
                contacts_world[r, pad] = T[:3, 3] + (sign * 0.5 * best.widths[r] - best.offset[r]) * T[:3, 0]
                areas[r, pad] = np.nan
                disagree.append(r)
        centroid, volumes[r] = objects[int(pool.object_ids[r])]
        levers[r] = gravity_lever(T, contacts_world[r], T[:3, 3] if centroid is None else centroid, samples.up_world)
    held = (holding(areas, levers, volumes, config.robustness.friction, config.holding) if scene.plane is not None
            else np.full(k, np.nan))
    if disagree:
        report.warnings.append(f"internal: the reference closing found no contact under a pad of {len(disagree)} "
                               "grasp(s) that the kernel closed on; their contacts are the kernel's, on the closing "
                               "axis (please report it)")
    report.stage("holding", k, int(np.sum(np.nan_to_num(held, nan=1.0) >= 0.5)))
    return dataclasses.replace(pool, contacts_world=contacts_world, contact_areas=areas, gravity_levers=levers,
                               holding=held)


def _result(cloud: Cloud, scene: Scene, config: DetectorConfig, report: _Report, reason: "str | None",
            rejected: "dict | None" = None, cands: "Candidates | None" = None, ranked: "Pool | None" = None) -> GraspResult:
    """The :class:`GraspResult` of a detection: the ``ranked`` grasps of ``cands`` with what the
    holding stage found of them (:func:`_holding`), or none and the ``reason``."""
    plane = scene.plane.to_list() if scene.plane is not None else None
    if ranked is None:
        z = np.zeros((0,))
        return GraspResult(np.zeros((0, 4, 4)), z, z, z, np.zeros((0, 2, 3)), np.zeros(0, np.int64), reason,
                           report.stages, config, cloud.source, plane, cloud.camera_position_world, rejected or {},
                           warnings=report.warnings)
    best = cands.take(ranked.index)
    return GraspResult(ranked.grasps2world, best.widths, best.openings, best.scores, ranked.contacts_world,
                       np.maximum(ranked.object_ids, 0), None, report.stages, config, cloud.source, plane,
                       cloud.camera_position_world, rejected, robustness=ranked.robustness,
                       robust_scores=ranked.robust_scores, guessed_contacts=best.guessed,
                       friction_cone=ranked.friction_cone, contact_areas=ranked.contact_areas,
                       gravity_levers=ranked.gravity_levers, holding=ranked.holding,
                       centre_offsets=best.offset, warnings=report.warnings)


def detect_file(path, config: DetectorConfig | None = None, *, units: str = "m", camera2world=None, intrinsics=None,
                viewpoint_world=None, progress=None) -> "tuple[Cloud, GraspResult]":
    """Read a cloud file (:func:`normalgrasp.io.load_cloud`, which takes ``units``,
    ``camera2world``, ``intrinsics`` and ``viewpoint_world``) and :func:`detect` on it; the load
    stage's seconds include reading the file."""
    t0 = time.perf_counter()
    cloud = load_cloud(path, units=units, camera2world=camera2world, intrinsics=intrinsics,
                       viewpoint_world=viewpoint_world)
    load_seconds = time.perf_counter() - t0
    result = detect(cloud, config=config, progress=progress)
    result.report[0]["seconds"] = round(result.report[0]["seconds"] + load_seconds, 6)
    return cloud, result


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 0 else np.array([0.0, 0.0, 1.0])


@lru_cache(maxsize=1)
def detector_fingerprint() -> str:
    """SHA-1 (12 hex digits) of the detector's source files (the package's modules and its
    compiled kernels, without ``sim`` and ``viz``), so a result can be matched to the code that
    produced it: the benchmark records it, and ``batch`` redoes an input when it changes."""
    import hashlib

    root = Path(__file__).parent
    h = hashlib.sha1()
    for path in sorted([*root.glob("*.py"), *root.glob("kernels/*.py")]):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:12]
