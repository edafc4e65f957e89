"""``detect()``: the stages of thesis Algorithm 1 in order, each timed and counted."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .collision import (
    clear_of_table,
    count_points_in_hand,
    hand_boxes,
    occluded_fraction,
    palm_occluded,
    within_cone,
)
from .completion import angular_pitch, FreeSpace, complete
from .config import DetectorConfig
from .contacts import STATUS, candidates_from_contacts, close_at_depths, close_fingers, close_one
from .errors import InputError
from .frames import graspnet_rotation_from_gripper, quaternion_wxyz_from_matrix
from .holding import contact_area, gravity_lever
from .io import Cloud, load_cloud, make_cloud
from .normals import estimate_normals, orient_input
from .preprocess import check_viewpoint, preprocess, roi_index
from .ranking import alike, band, duplicates_of, select, select_per_object, separations, spread
from .robustness import evaluate as evaluate_robustness
from .sampling import candidate_frames, depth_variants, desired_normals, level, level_duplicates
from .segmentation import split_touching
from .spatial import build_grid, thinned

SCHEMA = "normalgrasp.grasps/1"
MIN_POINTS = 10
MAX_EXTENT_M, MIN_EXTENT_M = 5.0, 0.005
REJECTED_KEPT = 500
POOL_BUDGET = 4096  # candidates checked for the robustness pool once top_k are found: bounds the collision time
REJECTED_IN_JSON = 100  # the best rejected candidates written to grasps.json, for viewers
VERDICTS = ("free", "below table plane", "outside approach cone", "far pad in occluded space", "unreachable",
            "hand hits points", "palm in occluded space")


@dataclass
class GraspResult:
    """Ranked grasps in the world frame.

    grasps2world : (k, 4, 4) gripper2world poses (columns closing x, y, approach z; origin the grasp centre)
    widths : (k,) distance between the two contacts, m
    openings : (k,) opening to command before closing, m
    scores : (k,) in (0, 1]
    contacts_world : (k, 2, 3) centroids of the left and right pads' contact points, m
    object_ids : (k,) object cluster each grasp is on
    reason : why there is no grasp, or None
    report : one dict per stage: seconds, counts in and out
    robustness : (k,) fraction of poses perturbed by a few mm and degrees that still hold
    robust_scores : (k,) mean score over those poses (0 where one does not hold): the ranking key
    guessed_contacts : (k,) bool, a pad's contacts include points guessed by completion
    friction_cone : (k,) of the perturbed poses that hold, the fraction whose contacts are
        antipodal within the pads' friction cone (NaN without the robustness stage)
    contact_areas : (k, 2) m^2, each pad's face covered by its contact points (:mod:`normalgrasp.holding`)
    gravity_levers : (k,) m, gravity's lever arm about the grasp axis from the object's centroid
    warnings : one line each: what the input got wrong and the detector corrected or could not check
    """

    grasps2world: np.ndarray
    widths: np.ndarray
    openings: np.ndarray
    scores: np.ndarray
    contacts_world: np.ndarray
    object_ids: np.ndarray
    reason: str | None
    report: list
    config: DetectorConfig
    source: str = "<array>"
    plane: list | None = None
    camera_position_world: np.ndarray | None = None
    rejected: dict = field(default_factory=dict)
    robustness: "np.ndarray | None" = None
    robust_scores: "np.ndarray | None" = None
    guessed_contacts: "np.ndarray | None" = None
    friction_cone: "np.ndarray | None" = None
    contact_areas: "np.ndarray | None" = None
    gravity_levers: "np.ndarray | None" = None
    warnings: list = field(default_factory=list)

    def __post_init__(self):
        k = len(self.scores)
        if self.robustness is None:
            self.robustness = np.ones(k)
        if self.robust_scores is None:
            self.robust_scores = np.asarray(self.scores, dtype=float).copy()
        if self.guessed_contacts is None:
            self.guessed_contacts = np.zeros(k, bool)
        if self.friction_cone is None:
            self.friction_cone = np.full(k, np.nan)
        if self.contact_areas is None:
            self.contact_areas = np.full((k, 2), np.nan)
        if self.gravity_levers is None:
            self.gravity_levers = np.full(k, np.nan)

    def __len__(self) -> int:
        return len(self.scores)

    @property
    def separations(self) -> np.ndarray:
        """``(k,)`` distance (m) from each grasp centre to the nearest better-ranked one (inf for rank 1)."""
        return separations(self.grasps2world)

    @property
    def confidences(self) -> np.ndarray:
        """``(k,)`` the benchmark's observed success rate of grasps like each one (:mod:`normalgrasp.confidence`)."""
        from .confidence import predict

        if not len(self):
            return np.zeros(0)
        return predict(self.scores, self.robustness, self.guessed_contacts, self.widths, self.openings,
                       self.config.gripper.max_opening)

    @property
    def bands(self) -> list:
        return [band(s) for s in self.scores]

    @property
    def seconds(self) -> float:
        return float(sum(s["seconds"] for s in self.report))

    def to_dict(self, timing: bool = True) -> dict:
        quats = quaternion_wxyz_from_matrix(self.grasps2world[:, :3, :3]) if len(self) else np.zeros((0, 4))
        confidences, gaps = self.confidences, self.separations
        grasps = []
        for r in range(len(self)):
            T = self.grasps2world[r]
            grasps.append({
                "rank": r + 1,
                "score": _f(self.scores[r]),
                "band": band(self.scores[r]),
                "robustness": _f(self.robustness[r]),
                "robust_score": _f(self.robust_scores[r]),
                "confidence": _f(confidences[r]),
                "guessed_contacts": bool(self.guessed_contacts[r]),
                "friction_cone": None if np.isnan(self.friction_cone[r]) else _f(self.friction_cone[r]),
                "contact_areas": [None if np.isnan(a) else _f(a) for a in self.contact_areas[r]],
                "gravity_lever": None if np.isnan(self.gravity_levers[r]) else _f(self.gravity_levers[r]),
                "separation": None if not np.isfinite(gaps[r]) else _f(gaps[r]),
                "width": _f(self.widths[r]),
                "opening": _f(self.openings[r]),
                "position": _fl(T[:3, 3]),
                "rotation": [_fl(row) for row in T[:3, :3]],
                "quaternion_wxyz": _fl(quats[r]),
                "approach": _fl(T[:3, 2]),
                "closing": _fl(T[:3, 0]),
                "pose": [_fl(row) for row in T],
                "contacts": [_fl(c) for c in self.contacts_world[r]],
                "object_id": int(self.object_ids[r]),
            })
        stages = [{k: (v if k != "seconds" or timing else None) for k, v in s.items()} for s in self.report]
        return {
            "schema": SCHEMA,
            "frame": "world",
            "units": {"length": "m", "angle": "rad"},
            "convention": "pose = gripper2world; columns: closing (x), y = approach x closing, approach (z); "
                          "origin midway between the contacts at the pads' centre; quaternion (w, x, y, z)",
            "grasps": grasps,
            "reason": self.reason,
            "rejected": [{"pose": [_fl(row) for row in T], "opening": _f(o), "score": _f(s), "reason": why}
                         for T, o, s, why in zip(self.rejected.get("grasps2world", [])[:REJECTED_IN_JSON],
                                                 self.rejected.get("openings", []), self.rejected.get("scores", []),
                                                 self.rejected.get("reasons", []))],
            "meta": {
                "input": self.source,
                "version": __version__,
                "seed": self.config.seed,
                "config": self.config.to_dict(),
                "table_plane": self.plane,
                "camera_position": None if self.camera_position_world is None else _fl(self.camera_position_world),
                "warnings": list(self.warnings),
                "stages": stages,
                "seconds_total": _f(self.seconds) if timing else None,
            },
        }

    @classmethod
    def from_dict(cls, data: dict) -> "GraspResult":
        """The result a :meth:`to_dict` document (schema ``normalgrasp.grasps/1``) describes: what
        :class:`normalgrasp.Client` returns from the service's JSON. Numbers carry the document's
        9 decimals; the rejected candidates keep their poses, openings, scores and reasons."""
        from .config import apply

        if not isinstance(data, dict) or data.get("schema") != SCHEMA:
            raise InputError(f"not a {SCHEMA} document (schema: {data.get('schema') if isinstance(data, dict) else None!r})")
        grasps, meta = data["grasps"], data["meta"]

        def column(key, shape, missing=np.nan):
            values = [missing if g[key] is None else g[key] for g in grasps]
            return np.array(values, dtype=float).reshape((len(grasps),) + shape)

        rejected = data.get("rejected", [])
        camera = meta.get("camera_position")
        return cls(
            grasps2world=column("pose", (4, 4)), widths=column("width", ()), openings=column("opening", ()),
            scores=column("score", ()), contacts_world=column("contacts", (2, 3)),
            object_ids=np.array([g["object_id"] for g in grasps], dtype=np.int64), reason=data["reason"],
            report=meta["stages"], config=apply(DetectorConfig(), meta["config"], "meta.config"), source=meta["input"],
            plane=meta["table_plane"], camera_position_world=None if camera is None else np.array(camera, dtype=float),
            rejected={"grasps2world": np.array([r["pose"] for r in rejected], dtype=float).reshape(-1, 4, 4),
                      "openings": np.array([r["opening"] for r in rejected], dtype=float),
                      "scores": np.array([r["score"] for r in rejected], dtype=float),
                      "reasons": [r["reason"] for r in rejected]},
            robustness=column("robustness", ()), robust_scores=column("robust_score", ()),
            guessed_contacts=np.array([g["guessed_contacts"] for g in grasps], dtype=bool),
            friction_cone=column("friction_cone", ()),
            contact_areas=np.array([[np.nan if a is None else a for a in g["contact_areas"]] for g in grasps],
                                   dtype=float).reshape(-1, 2),
            gravity_levers=column("gravity_lever", ()))

    def to_graspnet(self) -> np.ndarray:
        """GraspNet-1Billion ``GraspGroup`` array ``(k, 17)``: score, width, height, depth,
        rotation (row-major, columns approach, closing, approach x closing), translation, object id.
        Translation is our grasp centre; depth is the distance from it to the fingertips along the
        approach; height is the pad height."""
        g = self.config.gripper
        out = np.zeros((len(self), 17))
        out[:, 0] = self.scores
        out[:, 1] = self.widths
        out[:, 2] = g.pad_height
        out[:, 3] = g.fingertip_z
        out[:, 4:13] = graspnet_rotation_from_gripper(self.grasps2world[:, :3, :3]).reshape(-1, 9)
        out[:, 13:16] = self.grasps2world[:, :3, 3]
        out[:, 16] = self.object_ids
        return out

    def table(self) -> str:
        """A short ranked table for the terminal."""
        if not len(self):
            return f"no grasp: {self.reason}"
        confidences = self.confidences
        lines = [f"{'rank':>4} {'score':>6} {'band':<11} {'robust':>6} {'conf':>5} {'width mm':>8} "
                 f"{'x':>8} {'y':>8} {'z':>8}  approach"]
        for r in range(len(self)):
            p, a = self.grasps2world[r, :3, 3], self.grasps2world[r, :3, 2]
            guess = "*" if self.guessed_contacts[r] else " "
            lines.append(f"{r + 1:>4} {self.scores[r]:6.3f} {band(self.scores[r]):<11} {self.robustness[r]:6.2f} "
                         f"{confidences[r]:5.2f} {1000 * self.widths[r]:7.1f}{guess} "
                         f"{p[0]:8.3f} {p[1]:8.3f} {p[2]:8.3f}  ({a[0]:+.2f} {a[1]:+.2f} {a[2]:+.2f})")
        if self.guessed_contacts.any():
            lines.append("* a contact guessed by completion: the width is uncertain")
        return "\n".join(lines)


def _f(v) -> float:
    return round(float(v), 9)


def _fl(a) -> list:
    return [round(float(v), 9) for v in np.ravel(a)]


class _Report:
    def __init__(self, progress=None):
        self.stages: list = []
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
    rep = _Report(progress)
    cloud = as_cloud(points, normals, units, camera2world, viewpoint_world)
    check_scale(cloud.points_world[roi_index(cloud.points_world, config.preprocess)], cloud.source)  # what is detected on
    rep.stage("load", len(cloud), len(cloud))
    rng = np.random.default_rng(config.seed)
    g = config.gripper
    notes = []  # the result's warnings

    def empty(reason: str, scene_plane=None) -> GraspResult:
        z = np.zeros((0,))
        return GraspResult(np.zeros((0, 4, 4)), z, z, z, np.zeros((0, 2, 3)), np.zeros(0, np.int64), reason,
                           rep.stages, config, cloud.source, scene_plane, cloud.camera_position_world, warnings=notes)

    scene = preprocess(cloud.points_world, cloud.camera_position_world, config.preprocess, config.seed)
    if config.normals.orientation == "camera":  # a single view's normals face its viewpoint: it must have seen the cloud
        check_viewpoint(np.concatenate([scene.points_world, scene.table_points_world]), cloud.camera_position_world,
                        scene.plane, scene.table_points_world)
    plane = scene.plane.to_list() if scene.plane is not None else None
    rep.stage("preprocess", len(cloud), int(scene.object_mask.sum()), **scene.counts)
    if not scene.object_mask.any():
        where = "above the table plane" if scene.plane is not None else "in the cloud"
        return empty(f"preprocess: no object found {where}", plane)

    points_world = np.ascontiguousarray(scene.points_world)
    if cloud.normals_world is not None and config.normals.use_input:  # as given, unless they point inwards
        normals_world, flipped = orient_input(points_world, cloud.normals_world[scene.kept_index],
                                              cloud.camera_position_world, scene.object_ids, config.normals)
        normals_source = "input" if flipped is None else "input, flipped"
        if flipped:
            notes.append(flipped)
    else:
        normals_world = estimate_normals(points_world, cloud.camera_position_world, config.normals,
                                         scene.neighbours, scene.neighbour_distances)
        normals_source = "estimated"
    normals_world = np.ascontiguousarray(normals_world)
    rep.stage("normals", len(points_world), len(points_world), source=normals_source)

    object_ids = split_touching(points_world, normals_world, scene.object_ids, scene.plane, config.segmentation)
    rep.stage("segmentation", int((scene.object_ids >= 0).sum()), int(object_ids.max() + 1),
              clusters=int(scene.object_ids.max() + 1), objects=int(object_ids.max() + 1))

    completion = config.completion
    single_view = config.normals.orientation == "camera"  # a complete cloud has no hidden side to guess
    free_space = FreeSpace(cloud.camera_position_world, cloud.points_world, completion) if single_view else None
    pitch = 0.0
    if free_space is not None and scene.neighbour_distances is not None and scene.neighbour_distances.shape[1] > 1:
        pitch = angular_pitch(points_world, scene.neighbour_distances[:, 1], cloud.camera_position_world)
    added, added_normals, added_ids = complete(points_world, normals_world, object_ids, scene.plane,
                                               free_space, completion, pitch)
    n_seen = len(points_world)
    if len(added):
        points_world = np.ascontiguousarray(np.concatenate([points_world, added]))
        normals_world = np.ascontiguousarray(np.concatenate([normals_world, added_normals]))
    rep.stage("completion", n_seen, len(points_world), method=completion.method if single_view else "none", added=len(added))

    region = np.flatnonzero(scene.object_mask)
    chosen = region[config.sampling.sample(points_world[region], rng, object_ids[region])]
    samples_world = points_world[chosen]
    grid = build_grid(points_world, max(0.01, 0.5 * g.pad_width))
    mean_normals = desired_normals(grid, points_world, normals_world, samples_world, 0.5 * g.pad_width)
    up = scene.plane.normal if scene.plane is not None else _unit(cloud.camera_position_world - samples_world.mean(axis=0))
    again = level_duplicates(samples_world, mean_normals, scene.plane, config.sampling.level_below)
    if len(again):
        chosen = np.concatenate([chosen, chosen[again]])
        samples_world = points_world[chosen]
        mean_normals = np.concatenate([mean_normals, level(mean_normals[again], up)])
    x, u, v = candidate_frames(mean_normals, up, config.sampling.rotations, rng)
    widths = config.sampling.resolved_widths(g.max_opening)
    n_candidates = len(chosen) * config.sampling.rotations * len(widths)
    rep.stage("sampling", len(region), n_candidates, samples=len(chosen) - len(again), level_axes=len(again),
              rotations=config.sampling.rotations,
              widths=[float(w) for w in widths])

    virtual = np.arange(len(points_world)) >= n_seen
    rotations = config.sampling.rotations
    status, s_min, s_max, score, n_left, n_right, n_virtual = close_fingers(
        points_world, normals_world, grid, samples_world, x, u, v, widths, g, config.contacts, rotations, virtual)
    cands = candidates_from_contacts(status, s_min, s_max, score, samples_world, x, u, v, g, config.contacts,
                                     rotations, n_virtual, n_left, n_right)
    deeper = (depth_variants(samples_world, x, u, v, rotations, scene.plane, g, config.collision.plane_clearance,
                             config.contacts.contact_depth) if config.sampling.search_depth else ([],) * 3)
    if len(deeper[0]):
        cands = cands.concat(close_at_depths(points_world, normals_world, grid, samples_world, x, u, v, widths, g,
                                             config.contacts, rotations, *deeper, virtual))
    numbers = np.bincount(status.ravel(), minlength=len(STATUS))
    rejected_by = {STATUS[c]: int(n) for c, n in enumerate(numbers) if c != 0 and n}
    roomy = cands.room() >= np.where(cands.completed, config.contacts.min_room_guessed, config.contacts.min_room)
    if not roomy.all():
        rejected_by["too little room between a pad and its contact"] = int((~roomy).sum())
        cands = cands.take(np.flatnonzero(roomy))
    rep.stage("contacts", n_candidates, len(cands), rejected=rejected_by, depth_variants=len(deeper[0]))
    if not len(cands):
        top = max(rejected_by, key=rejected_by.get)
        return empty(f"contacts: no candidate closed on two contacts (most common: {top})", plane)

    p = config.collision
    check_view = free_space is not None and p.max_occluded < 1
    check_palm = free_space is not None and p.palm_max_occluded < 1
    verdict = np.full(len(cands), -1, dtype=np.int8)  # index into VERDICTS once evaluated
    points_in_cells = grid.in_cell_order(points_world)[0]

    def evaluate(idx):
        """Collision verdicts and poses of the candidates ``idx`` (thesis step 7)."""
        poses = cands.poses(idx)
        centres, halves = hand_boxes(g, cands.widths[idx], cands.openings[idx], p)
        why = np.zeros(len(idx), dtype=np.int8)
        why[~clear_of_table(poses, g, cands.widths[idx], cands.openings[idx], scene.plane, p)] = 1
        why[(why == 0) & ~within_cone(poses, p)] = 2
        if check_view:
            seen = np.flatnonzero((why == 0) & ~cands.completed[idx])
            hidden = occluded_fraction(poses[seen], cands.widths[idx[seen]], g, free_space, p.contact_tolerance)
            why[seen[hidden > p.max_occluded]] = 3
        if reachable is not None and (why == 0).any():
            ok = np.flatnonzero(why == 0)
            mask = np.asarray(reachable(poses[ok]), dtype=bool)
            if mask.shape != (len(ok),):
                raise InputError(f"reachable() must return a bool mask of shape ({len(ok)},), got {mask.shape}")
            why[ok[~mask]] = 4
        ok = np.flatnonzero(why == 0)
        counts = count_points_in_hand(points_world, grid, poses[ok], centres[ok], halves[ok], p.max_points, points_in_cells)
        why[ok[counts > p.max_points]] = 5
        if check_palm:  # last: the costliest test, on the candidates every other one let through
            ok = np.flatnonzero(why == 0)
            why[ok[palm_occluded(poses[ok], g, free_space, p) > p.palm_max_occluded]] = 6
        verdict[idx] = why
        return why == 0, poses

    if p.exhaustive:
        free_all, poses_all = evaluate(np.arange(len(cands)))
        evaluate_fn = lambda idx: (free_all[idx], poses_all[idx])
    else:
        evaluate_fn = evaluate
    # a pool of the best collision-free candidates, spread over the object, for the robustness stage
    pool = dataclasses.replace(config.ranking, top_k=max(config.robustness.candidates, config.ranking.top_k))
    radius = config.ranking.spread_radius
    radius = max(g.pad_width, g.pad_height) if radius is None else radius
    unlike = lambda poses, kept: (alike(poses, kept, radius, config.ranking.spread_angle)  # noqa: E731
                                  | duplicates_of(poses, kept, config.ranking))
    if config.ranking.per_object:
        groups = object_ids[chosen[cands.sample]]
        kept, kept_poses, checked = select_per_object(cands.scores, evaluate_fn, pool, groups, unlike,
                                                      config.ranking.top_k, POOL_BUDGET)
    else:
        kept, kept_poses, checked = select(cands.scores, evaluate_fn, pool, unlike, config.ranking.top_k, POOL_BUDGET)
    if p.exhaustive:
        checked = np.arange(len(cands))
    tally = np.bincount(verdict[checked], minlength=len(VERDICTS))
    n_free = int(tally[0])
    rep.stage("collision", len(checked), n_free, unchecked=int(len(cands) - len(checked)),
              **{VERDICTS[v].replace(" ", "_"): int(tally[v]) for v in range(1, len(VERDICTS))})
    point_objects = np.concatenate([object_ids, added_ids])  # the object of every point, seen or completed
    targets = object_ids[chosen[cands.sample[kept]]]  # the object of every pooled grasp
    robust, robust_scores, cone = evaluate_robustness(points_world, normals_world, virtual, point_objects, grid,
                                                      kept_poses, cands.openings[kept], targets, g, config.contacts, p,
                                                      scene.plane, config.robustness, config.seed, points_in_cells)
    if robust_scores is None:
        robust_scores = cands.scores[kept]
    rep.stage("robustness", len(kept), int((robust > 0).sum()), perturbations=config.robustness.perturbations)
    groups_kept = targets if config.ranking.per_object else None
    keys = robust_scores
    if config.ranking.key == "confidence" and len(kept):
        from .confidence import predict

        keys = predict(cands.scores[kept], robust, cands.completed[kept], cands.widths[kept], cands.openings[kept],
                       g.max_opening)
    steady = np.flatnonzero(robust >= config.robustness.min_robustness)
    final = steady[spread(kept_poses[steady], keys[steady], config.ranking, radius,
                          None if groups_kept is None else groups_kept[steady])]
    n_pool = len(kept)
    kept, kept_poses, robust, robust_scores, cone, targets = (
        a[final] for a in (kept, kept_poses, robust, robust_scores, cone, targets))
    rep.stage("ranking", n_free, len(kept))

    rejected_idx = checked[verdict[checked] > 0][:REJECTED_KEPT]
    result_rejected = {
        "grasps2world": cands.poses(rejected_idx), "widths": cands.widths[rejected_idx],
        "openings": cands.openings[rejected_idx], "scores": cands.scores[rejected_idx],
        "reasons": [VERDICTS[v] for v in verdict[rejected_idx]],
    }
    if not len(kept):
        if n_free == 0:
            reason = "collision: every candidate that closed on two contacts hits the table or the cloud"
        elif n_pool:
            reason = (f"robustness: no grasp holds under {100 * config.robustness.min_robustness:.0f}% of poses "
                      f"{1000 * config.robustness.translation:.0f} mm and "
                      f"{np.degrees(config.robustness.rotation):.0f} deg off")
        else:
            reason = f"ranking: no grasp scores at least {config.ranking.min_score}"
        res = empty(reason, plane)
        res.rejected = result_rejected
        return res
    best = cands.take(kept)
    starts = best.sample_points()
    contacts_world = np.zeros((len(kept), 2, 3))
    areas, levers = np.zeros((len(kept), 2)), np.zeros(len(kept))
    centroids = {int(t): points_world[point_objects == t].mean(axis=0) for t in np.unique(targets) if t >= 0}
    disagree = []
    for r in range(len(kept)):
        T = kept_poses[r]
        _, _, _, left, right = close_one(points_world, starts[r], T[:3, 0], T[:3, 1], T[:3, 2],
                                         widths[best.width_index[r]], g, config.contacts)
        for pad, side, sign in ((0, left, -1.0), (1, right, 1.0)):
            if len(side):
                contacts_world[r, pad] = points_world[side].mean(axis=0)
                areas[r, pad] = contact_area((points_world[side] - T[:3, 3]) @ T[:3, 1:3])
            else:  # the plain-numpy twin disagrees with the kernel: the kernel's contact, on the closing axis
                contacts_world[r, pad] = T[:3, 3] + sign * 0.5 * best.widths[r] * T[:3, 0]
                areas[r, pad] = np.nan
                disagree.append(r + 1)
        levers[r] = gravity_lever(T, contacts_world[r], centroids.get(int(targets[r]), T[:3, 3]), up)
    if disagree:
        ranks = sorted(set(disagree))
        notes.append(f"internal: the reference closing found no contact under a pad of grasp(s) {ranks} that the "
                     "kernel closed on; their contacts are the kernel's, on the closing axis (please report it)")
    return GraspResult(kept_poses, best.widths, best.openings, best.scores, contacts_world,
                       np.maximum(targets, 0), None, rep.stages, config,
                       cloud.source, plane, cloud.camera_position_world, result_rejected,
                       robustness=robust, robust_scores=robust_scores, guessed_contacts=best.completed,
                       friction_cone=cone, contact_areas=areas, gravity_levers=levers, warnings=notes)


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
