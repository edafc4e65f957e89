"""Stage 2, pre-process (thesis 3.3 and 3.3.5, Algorithm 1 lines 1-3).

1. optional region-of-interest box crop (R);
2. RANSAC ground plane; its inliers are removed and its model is kept, because later
   stages treat it as an obstacle;
3. statistical outlier removal on what is above the plane;
4. the main region of interest R_m: the clusters of points that stand on the table,
   so that no candidate is sampled on the cloud's edges or on the background.

A cloud the detector would misread is refused in one line: objects that stand on the far side
of the plane (the viewpoint under the table, or a 'table' that is an object's own face), and,
for a single view (:func:`check_viewpoint`), a viewpoint that cannot have seen the points.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .errors import InputError
from .spatial import nearest_neighbours, thinned, voxel_means

if TYPE_CHECKING:
    from .completion import FreeSpace


MIN_OBJECT_HEIGHT = 0.004  # m: below this even a clean sensor's table noise passes for an object
MAX_PLANE_ITERATIONS = 100_000  # RANSAC's adaptive stop needs ~55k for a plane of 5% of the points at 0.999


@dataclass(frozen=True)
class PreprocessParams:
    """Parameters of :func:`preprocess`. Lengths in metres, in the world frame.

    roi_min, roi_max : box corners of the region of interest R, or None for no crop.
    table : find and remove a supporting plane (False for object-only, e.g. fused, clouds).
    plane_distance : RANSAC inlier distance.
    object_height : points higher than this above the plane are objects; None derives it from
    the table's own noise (4 robust standard deviations of the inliers' heights, at least 4 mm,
    at most ``plane_distance``), so that low objects keep their lower part on a clean sensor.
    plane_iterations : RANSAC iterations, at most :data:`MAX_PLANE_ITERATIONS`.
    plane_min_fraction : the plane must hold at least this fraction of the points.
    outlier_neighbors, outlier_std_ratio : statistical outlier removal (0 neighbours disables it).
    cluster_distance : two points closer than this belong to the same object (DBSCAN eps).
    cluster_min_points : smallest object, in points.
    max_base_height : an object's lowest point must be at most this high above the table.
    max_object_size : clusters wider than this are background, not objects.
    roi_margin : margin added around the objects' bounding box to form R_m.
    join_hidden : for a single view, a cluster whose lowest point is higher than
    ``max_base_height`` joins the object it meets through space the camera did not see (see
    :func:`join_hidden`); False leaves it background, as the thesis's region of interest does.
    """

    roi_min: "tuple | None" = None
    roi_max: "tuple | None" = None
    table: bool = True
    plane_distance: float = 0.01
    object_height: "float | None" = None
    plane_iterations: int = 1000
    plane_min_fraction: float = 0.05
    outlier_neighbors: int = 20
    outlier_std_ratio: float = 2.0
    cluster_distance: float = 0.015
    cluster_min_points: int = 50
    max_base_height: float = 0.04
    max_object_size: float = 0.5
    roi_margin: float = 0.01
    join_hidden: bool = True

    def __post_init__(self):
        for name in ("plane_distance", "cluster_distance", "max_base_height", "max_object_size"):
            if not getattr(self, name) > 0:
                raise _config_error(f"preprocess.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.plane_min_fraction < 1:
            raise _config_error(f"preprocess.plane_min_fraction must be in (0, 1), got {self.plane_min_fraction}")
        if self.plane_iterations < 1 or self.cluster_min_points < 1 or self.outlier_neighbors < 0:
            raise _config_error("preprocess.plane_iterations and cluster_min_points must be >= 1, outlier_neighbors >= 0")
        if self.plane_iterations > MAX_PLANE_ITERATIONS:
            raise _config_error(f"preprocess.plane_iterations must be at most {MAX_PLANE_ITERATIONS} (RANSAC holds "
                                f"~200 bytes per iteration; it stops early once the plane is found), got {self.plane_iterations}")
        if (self.roi_min is None) != (self.roi_max is None):
            raise _config_error("preprocess.roi_min and roi_max must be given together")
        if self.roi_min is not None and not (len(self.roi_min) == len(self.roi_max) == 3):
            raise _config_error(f"preprocess.roi_min and roi_max must be three numbers (x, y, z), got {self.roi_min!r}, {self.roi_max!r}")


def _config_error(message):
    from .errors import ConfigError

    return ConfigError(message)


@dataclass(frozen=True)
class Plane:
    """A plane ``normal . p + offset = 0`` in the world frame, normal pointing to the camera side (up)."""

    normal: np.ndarray
    offset: float

    def height(self, points_world: np.ndarray) -> np.ndarray:
        """Signed distance (m) of ``points_world (n, 3)`` above the plane."""
        return points_world @ self.normal + self.offset

    def to_list(self) -> list:
        return [*map(float, self.normal), float(self.offset)]


@dataclass(frozen=True)
class Scene:
    """What later stages need from a pre-processed cloud.

    points_world : (m, 3) every point kept above the table (objects and background), metres
    object_mask : (m,) bool, True for the points of an object (where candidates are sampled); the
        others (a rejected cluster, the background) are obstacles only
    object_ids : (m,) int, the object cluster of each point (-1 for none)
    plane : the table plane, or None when ``table=False``
    roi_min, roi_max : (3,) corners of R_m's bounding box in the world frame
    kept_index : (m,) int, row of each kept point in the input cloud
    table_points_world : (t, 3) the points on the table plane
    counts : the number of points after each step (the stage report)
    neighbours, neighbour_distances : (m, k) the outlier removal's nearest neighbours of each
        kept point among the kept points (rows of points_world, ascending distance in metres,
        -1 and inf where a neighbour was removed), or None; the normals stage reuses them
    free_space : what the single view saw (:class:`~normalgrasp.completion.FreeSpace`), where
        :func:`join_hidden` needed it, else None (completion builds it)
    """

    points_world: np.ndarray
    object_mask: np.ndarray
    object_ids: np.ndarray
    plane: "Plane | None"
    roi_min: np.ndarray
    roi_max: np.ndarray
    kept_index: np.ndarray
    table_points_world: np.ndarray
    counts: dict
    neighbours: "np.ndarray | None" = None
    neighbour_distances: "np.ndarray | None" = None
    free_space: "FreeSpace | None" = None


def preprocess(points_world: np.ndarray, camera_position_world: np.ndarray, params: PreprocessParams, seed: int = 0,
               view=None) -> Scene:
    """Crop, find the table, remove outliers and find the objects of ``points_world (n, 3)``.

    view : for a single view, ``view(up_world, centre_world)`` gives what the camera saw (a
    :class:`~normalgrasp.completion.FreeSpace`, its bins laid out about the table's vertical and
    the line of sight to the points kept above it), for ``params.join_hidden``; None for a cloud
    that is not one view. Where it was built, ``Scene.free_space`` keeps it for completion.

    Raises InputError when there is no plane (with ``table=True``). A scene with a plane and no
    object is returned with an empty ``object_mask``; the pipeline reports it as "no grasp".
    """
    counts = {"in": len(points_world)}
    index = roi_index(points_world, params)
    if params.roi_min is not None:
        counts["after_roi_crop"] = len(index)
    points = points_world[index]

    plane = None
    table_points = np.zeros((0, 3))
    if params.table:
        if len(points) < 3:
            raise InputError(f"only {len(points)} points: too few to find a table plane")
        model, inliers = ransac_plane(points, params.plane_distance, params.plane_iterations, np.random.default_rng(seed))
        scale = np.linalg.norm(model[:3])
        if len(inliers) < params.plane_min_fraction * len(points) or not np.isfinite(scale) or scale == 0:
            raise InputError(
                f"no table plane found ({len(inliers)} of {len(points)} points on the best plane); "
                "for an object-only cloud pass --no-table (and --complete for a complete scan)"
            )
        normal, offset = model[:3] / scale, model[3] / scale
        side = normal @ camera_position_world + offset
        if abs(side) < 0.05:  # camera (nearly) in the plane: objects stand on the side most points are on
            off = points @ normal + offset
            side = np.sum(off > params.plane_distance) - np.sum(off < -params.plane_distance)
        if side < 0:
            normal, offset = -normal, -offset
        plane = Plane(normal, float(offset))
        height = plane.height(points)
        level = params.object_height
        if level is None:
            inlier_height = thinned(height[np.abs(height) <= params.plane_distance])
            sigma = 1.4826 * np.median(np.abs(inlier_height - np.median(inlier_height)))
            level = float(np.clip(4.0 * sigma, MIN_OBJECT_HEIGHT, params.plane_distance))
        counts["object_height"] = round(level, 6)
        on_table = np.abs(height) <= level
        table_points = points[on_table]
        above = height > level
        counts["table_points"] = int(on_table.sum())
        counts["below_table"] = int((height < -level).sum())
        beyond = points[(height < -level) & (height > -params.max_object_size)]  # the far side, within an object's reach
        index, points = index[above], points[above]
        counts["above_table"] = len(index)

    neighbours = neighbour_distances = None
    if params.outlier_neighbors > 0 and len(points) > params.outlier_neighbors:
        neighbours, neighbour_distances = nearest_neighbours(points, params.outlier_neighbors)
        keep = statistical_inliers(neighbour_distances, params.outlier_std_ratio)
        counts["outliers"] = len(points) - len(keep)
        index, points = index[keep], points[keep]
        neighbours, neighbour_distances = _among(keep, neighbours[keep], neighbour_distances[keep])

    object_ids, floating = _objects(points, plane, table_points, params)
    free_space = None
    if floating and params.join_hidden and view is not None:
        free_space = view(plane.normal, points.mean(axis=0))
        joined = join_hidden(points, object_ids, floating, plane, free_space)
        if joined:
            counts["joined_through_hidden_space"] = joined
    object_mask = object_ids >= 0
    if plane is not None:
        _refuse_objects_beyond(beyond, int(object_mask.sum()), plane, table_points, camera_position_world, params)
    counts["objects"] = int(object_ids.max() + 1) if object_mask.any() else 0
    counts["object_points"] = int(object_mask.sum())
    if object_mask.any():  # R_m's box; only the objects' own points are sampled, the rest stay obstacles
        roi_min = points[object_mask].min(axis=0) - params.roi_margin
        roi_max = points[object_mask].max(axis=0) + params.roi_margin
    else:
        roi_min = roi_max = np.zeros(3)
    counts["out"] = int(object_mask.sum())
    return Scene(points, object_mask, object_ids, plane, roi_min, roi_max, index, table_points, counts,
                 neighbours, neighbour_distances, free_space)


def roi_index(points_world: np.ndarray, params: PreprocessParams) -> np.ndarray:
    """Rows of ``points_world (n, 3)`` inside the region of interest box (all rows without one);
    an InputError when none is."""
    if params.roi_min is None:
        return np.arange(len(points_world))
    lo, hi = np.asarray(params.roi_min, float), np.asarray(params.roi_max, float)
    index = np.flatnonzero(np.all((points_world >= lo) & (points_world <= hi), axis=1))
    if len(index) == 0:
        raise InputError("no point lies inside the region of interest box (check roi_min / roi_max and the frame)")
    return index


VIEWPOINT_HINT = "for a cloud in the world frame pass --viewpoint X Y Z (the camera position) or --camera-pose"
MIN_TABLE_ELEVATION_DEG = 5.0  # a camera sees its table from at least this far above the table's plane
MAX_BEHIND = 0.02  # share of the points a camera may hold behind itself (more than 90 degrees off its mean ray)
VIEW_SAMPLE = 10_000  # points the viewpoint checks look at (evenly thinned): enough for a 2% share or a median
FACE_RATIO = 2.0  # a 'table' less than this many times as wide as the widest object beyond it is its face


def check_viewpoint(points_world: np.ndarray, camera_position_world: np.ndarray, plane: "Plane | None" = None,
                    table_points_world: "np.ndarray | None" = None) -> None:
    """Refuse, in one InputError line naming ``--viewpoint``, a viewpoint that cannot have seen the
    single view ``points_world (n, 3)``: one with the points all around it (a cloud in the world
    frame with no viewpoint, or a complete scan centred on its origin), or one in the table
    ``plane``, which a camera there would see edge-on (``table_points_world (t, 3)``)."""
    where = _where(camera_position_world)
    rays = thinned(points_world, VIEW_SAMPLE) - camera_position_world
    rays /= np.maximum(np.linalg.norm(rays, axis=1, keepdims=True), 1e-12)
    behind = float(np.mean(rays @ rays.mean(axis=0) <= 0))
    if behind > MAX_BEHIND:
        raise InputError(f"{100 * behind:.0f}% of the points lie behind the viewpoint {where}, more than 90 degrees "
                         f"off its mean viewing direction: no camera there saw them; {VIEWPOINT_HINT}; for a "
                         "complete scan of an object pass --no-table --complete")
    if plane is None or table_points_world is None or not len(table_points_world):
        return
    height = abs(float(plane.height(camera_position_world[None])[0]))
    table = thinned(table_points_world, VIEW_SAMPLE)
    elevation = np.degrees(np.arcsin(min(1.0, np.median(height / np.linalg.norm(table - camera_position_world, axis=1)))))
    if elevation < MIN_TABLE_ELEVATION_DEG:
        raise InputError(f"the viewpoint {where} lies in the table plane ({1000 * height:.0f} mm from it, the table "
                         f"seen {elevation:.1f} degrees from edge-on): no camera there saw the table; {VIEWPOINT_HINT}")


def _refuse_objects_beyond(beyond: np.ndarray, n_objects: int, plane: "Plane", table_points: np.ndarray,
                           camera_position_world, params: PreprocessParams) -> None:
    """Refuse (InputError) a cloud whose objects stand on the plane's far side from the camera,
    ``beyond (b, 3)``, with more points than the ``n_objects`` on its near side: either the 'table'
    is a face of an object no wider than them (one object and no table), or the viewpoint is under
    the table. A true view sees little beyond its table (its edge, the floor past it)."""
    if len(beyond) < max(params.cluster_min_points, n_objects):  # the common case: nothing to look at
        return
    e1, e2, lo, hi = _footprint(table_points, plane)
    uv = np.stack([beyond @ e1, beyond @ e2], axis=1)
    beyond = beyond[np.all((uv >= lo) & (uv <= hi), axis=1)]  # only these can be objects on the far side
    if len(beyond) < max(params.cluster_min_points, n_objects):
        return
    ids, _ = _objects(beyond, Plane(-plane.normal, -plane.offset), table_points, params)
    n_beyond = int((ids >= 0).sum())
    if n_beyond <= n_objects:
        return
    counts = f"{n_beyond} object points vs {n_objects}"
    table = _width(table_points, plane)
    widest = max(_width(beyond[ids == i], plane) for i in range(int(ids.max()) + 1))
    if table < FACE_RATIO * widest:
        raise InputError(f"more objects lie behind the plane taken for the table than in front of it ({counts}), and "
                         f"it is about as wide as the widest ({table:.2f} m vs {widest:.2f} m): it looks like a face "
                         "of an object, not a table; for a cloud with no table pass --no-table (and --complete for a "
                         f"complete scan); if the viewpoint {_where(camera_position_world)} is under the table, "
                         "pass --viewpoint or --camera-pose")
    raise InputError(f"more objects stand on the far side of the table plane from the viewpoint "
                     f"{_where(camera_position_world)} than on its side ({counts}), as if it were under the table; "
                     f"{VIEWPOINT_HINT}")


def _width(points: np.ndarray, plane: "Plane") -> float:
    """The larger of the extents (m, 2nd to 98th percentile) of ``points (n, 3)`` along the plane."""
    e1, e2 = _plane_basis(plane.normal)
    lo, hi = np.percentile(thinned(np.stack([points @ e1, points @ e2], axis=1)), [2, 98], axis=0)
    return float(np.max(hi - lo))


def _where(point) -> str:
    return "(" + ", ".join(f"{v:.3g}" for v in point) + ")"


def statistical_inliers(distances: np.ndarray, std_ratio: float) -> np.ndarray:
    """Rows kept by the statistical outlier removal (PCL's and Open3D's filter), ascending.

    ``distances (n, k)`` are each point's distances to its k nearest points, itself included
    (the rows of :func:`~normalgrasp.spatial.nearest_neighbours`). A point is kept when its mean
    distance is positive and below the mean over the cloud plus ``std_ratio`` standard
    deviations (with Bessel's correction), as Open3D's ``remove_statistical_outlier(k,
    std_ratio)`` decides; ``tests/test_neighbours.py`` checks that the kept rows are the same.
    """
    mean = distances.mean(axis=1)
    valid = mean > 0
    if valid.sum() < 2:
        return np.flatnonzero(valid)
    spread = mean[valid]
    threshold = spread.mean() + std_ratio * np.std(spread, ddof=1)
    return np.flatnonzero(valid & (mean < threshold))


def _among(keep: np.ndarray, neighbours: np.ndarray, distances: np.ndarray):
    """Neighbour lists of the kept points renumbered to the kept rows: removed neighbours go to
    the end of each row as -1 (distance inf), the kept ones stay in distance order."""
    renumber = np.full(int(neighbours.max()) + 1, -1, dtype=np.int64)
    renumber[keep] = np.arange(len(keep))
    neighbours = renumber[neighbours]
    rows = np.flatnonzero((neighbours < 0).any(axis=1))  # the few rows next to an outlier
    moved = np.argsort(neighbours[rows] < 0, axis=1, kind="stable")
    neighbours[rows] = np.take_along_axis(neighbours[rows], moved, axis=1)
    distances[rows] = np.where(neighbours[rows] < 0, np.inf, np.take_along_axis(distances[rows], moved, axis=1))
    return neighbours, distances


def ransac_plane(points: np.ndarray, distance: float, iterations: int, rng: np.random.Generator, subset: int = 20_000,
                 confidence: float = 0.999):
    """RANSAC plane ``(a, b, c, d)`` and inlier indices of ``points (n, 3)``.

    Hypotheses from point triplets drawn with ``rng`` are scored on a fixed random subset of at
    most ``subset`` points in batches of 64, until ``iterations`` or until the best inlier
    fraction w so far makes an all-inlier triplet likely (``1 - (1 - w^3)^tried >= confidence``,
    the standard adaptive stop). The best (first on ties) is refined by least squares on its
    inliers (at most 50k of them, evenly thinned). Written here instead of calling Open3D's
    ``segment_plane`` because that one runs in parallel threads and, on clouds with equally good
    planes, can return a different plane from run to run.
    """
    n = len(points)
    test = points[rng.choice(n, size=min(n, subset), replace=False)] if n > subset else points
    tri = points[rng.integers(n, size=(iterations, 3))]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-12
    normals = normals[ok] / norm[ok, None]
    offsets = -np.einsum("ij,ij->i", normals, tri[ok, 0])
    if len(normals) == 0:
        return np.array([0.0, 0.0, 1.0, 0.0]), np.zeros(0, dtype=np.int64)
    counts = np.zeros(len(normals), dtype=np.int64)
    for start in range(0, len(normals), 64):
        h = test @ normals[start:start + 64].T + offsets[start:start + 64]
        counts[start:start + 64] = (np.abs(h) <= distance).sum(axis=0)
        w = counts[:start + 64].max() / len(test)
        tried = min(start + 64, len(normals))
        if w >= 1 or (w > 0 and tried * np.log1p(-w ** 3) <= np.log1p(-confidence)):
            break
    best = int(np.argmax(counts))
    normal, offset = normals[best], offsets[best]
    for _ in range(2):  # least-squares refinement on the inliers (at most 50k of them: as good a fit)
        inliers = np.flatnonzero(np.abs(points @ normal + offset) <= distance)
        if len(inliers) < 3:
            break
        fit = points[thinned(inliers)]
        centre = fit.mean(axis=0)
        d = fit - centre
        _, vectors = np.linalg.eigh(d.T @ d)  # the normal: the direction of least spread
        normal = vectors[:, 0] if vectors[:, 0] @ normal >= 0 else -vectors[:, 0]
        offset = -normal @ centre
    inliers = np.flatnonzero(np.abs(points @ normal + offset) <= distance)
    return np.array([*normal, offset]), inliers


def _objects(points: np.ndarray, plane, table_points: np.ndarray, params: PreprocessParams) -> tuple:
    """``(labels, floating)``: each point's object cluster (0, 1, ...) or -1 (background, too
    small), and the rows of each cluster left out only because its lowest point is higher than
    ``max_base_height`` (for :func:`join_hidden`)."""
    import open3d as o3d

    labels = -np.ones(len(points), dtype=np.int64)
    if len(points) < params.cluster_min_points:
        return labels, []
    if plane is None:
        labels[:] = 0
        return labels, []
    # cluster on a voxel grid a third of the cluster distance: DBSCAN cost falls with the voxel count
    voxel = params.cluster_distance / 3.0
    inverse, _, centres = voxel_means(points, voxel)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(centres))
    voxel_labels = np.asarray(pcd.cluster_dbscan(params.cluster_distance, 1))
    point_labels = voxel_labels[inverse]

    e1, e2, lo, hi = _footprint(table_points, plane)
    height = plane.height(points)
    next_id, floating = 0, []
    for label in np.unique(point_labels[point_labels >= 0]):
        members = np.flatnonzero(point_labels == label)
        if len(members) < params.cluster_min_points:
            continue
        pts = points[members]
        extent = pts.max(axis=0) - pts.min(axis=0)
        centre_uv = np.array([pts[:, :] @ e1, pts @ e2]).mean(axis=1)
        if extent.max() > params.max_object_size or np.any(centre_uv < lo) or np.any(centre_uv > hi):
            continue
        if height[members].min() > params.max_base_height:
            floating.append(members)
            continue
        labels[members] = next_id
        next_id += 1
    return labels, floating


JOIN_STEP = 0.002  # m, between the samples of a path through hidden space
JOIN_PATHS = 64  # paths tried per floating cluster, from its points nearest an object
LOWEST = 10  # a floating cluster's lowest points, whose drop to the table is looked at


def join_hidden(points_world: np.ndarray, object_ids: np.ndarray, floating: list, plane: Plane, seen) -> int:
    """Join floating clusters to the objects that hold them, in place; returns how many joined.

    A cluster whose lowest point is higher than ``max_base_height`` above the table does not stand
    on it (``floating``: a list of row arrays of ``points_world``). Nothing floats: where the camera
    saw empty space beneath it (``seen``, a :class:`~normalgrasp.completion.FreeSpace`: the drop
    from its lowest points to the table passes through space the camera saw past, for at least
    half of them), something holds it. It joins the object (``object_ids`` >= 0) it meets along a
    straight path that the camera could not see (every sample of the path hidden): a dumbbell's
    upper plate above the bar it hides, a jug's handle whose arms the handle hides, a lid. A
    cluster whose drop is hidden may stand on the table behind what hides it (a can behind a box)
    and stays background, an obstacle only; so does one that meets no object through hidden space.
    """
    from scipy.spatial import cKDTree

    height = plane.height(points_world)
    joined, pending = 0, list(floating)
    while pending:  # a cluster held by one that joined joins next
        standing = np.flatnonzero(object_ids >= 0)
        if not len(standing):
            break
        tree, still = cKDTree(points_world[standing]), []
        for members in pending:
            owner = _holder(points_world, height, members, standing, tree, object_ids, plane, seen)
            if owner is None:
                still.append(members)
            else:
                object_ids[members] = owner
                joined += 1
        if len(still) == len(pending):
            break
        pending = still
    return joined


def _holder(points_world, height, members, standing, tree, object_ids, plane, seen) -> "int | None":
    """The object holding the floating cluster ``members`` (see :func:`join_hidden`), or None."""
    lowest = members[np.argsort(height[members], kind="stable")[:LOWEST]]
    drops = [points_world[row] - np.arange(JOIN_STEP, height[row] - JOIN_STEP, JOIN_STEP)[:, None] * plane.normal[None, :]
             for row in lowest]
    free = _free_on(seen, [d for d in drops if len(d)])
    if not len(free) or np.mean(free) < 0.5:
        return None  # its drop to the table is hidden: it may stand there, unseen
    distance, nearest = tree.query(points_world[members])
    order = np.argsort(distance, kind="stable")[:JOIN_PATHS]
    paths = []
    for k in order:
        a, b = points_world[members[k]], points_world[standing[nearest[k]]]
        steps = np.arange(1, max(2, int(np.ceil(distance[k] / JOIN_STEP))))
        paths.append(a + (b - a) * (steps / (steps[-1] + 1))[:, None])
    hidden = ~_free_on(seen, paths)
    if not hidden.any():
        return None
    k = order[np.flatnonzero(hidden)[np.argmin(distance[order[hidden]])]]  # the shortest hidden path
    return int(object_ids[standing[nearest[k]]])


def _free_on(seen, paths: list) -> np.ndarray:
    """``(len(paths),)`` bool: True where a path of points ``(s, 3)``, s >= 1, passes through space
    the camera saw empty; one lookup for all of them."""
    if not paths:
        return np.zeros(0, bool)
    lengths = np.array([len(p) for p in paths], np.int64)
    free = ~seen(np.concatenate(paths))
    return np.maximum.reduceat(free, np.cumsum(lengths) - lengths)


def _footprint(table_points: np.ndarray, plane: Plane) -> tuple:
    """``(e1, e2, lo, hi)``: the plane's axes and the table's box along them (1st to 99th percentile
    of ``table_points (t, 3)``), where an object's centre must lie."""
    e1, e2 = _plane_basis(plane.normal)
    table_uv = thinned(np.stack([table_points @ e1, table_points @ e2], axis=1))
    return e1, e2, np.percentile(table_uv, 1, axis=0), np.percentile(table_uv, 99, axis=0)


def _plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from .frames import perpendicular_basis

    u, v = perpendicular_basis(normal[None, :])
    return u[0], v[0]
