"""Stage 3, surface normals (thesis 3.3.1, Algorithm 1 line 4).

The plane through each point's ``max_nn`` nearest neighbours within ``radius`` (the thesis's
12 and 0.1 m, as Open3D's hybrid search), reusing the neighbour lists of the outlier removal.
A single-view cloud's normals point towards the camera; a complete (reconstructed or fused)
cloud's normals are oriented consistently and then outward. Normals that come with the cloud
are used as given, unless most of them point into the objects: those are flipped, and the
result says so (:func:`orient_input`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ORIENTATIONS = ("camera", "outward")
INWARD_SHARE = 0.75  # input normals point into the objects when more than this share of theirs do
MAX_NN = 100  # neighbours a point: an (n, max_nn) table of indices and distances is kept


@dataclass(frozen=True)
class NormalParams:
    """radius : search radius, m. max_nn : neighbours. orientation : 'camera' or 'outward'.
    use_input : use normals that came with the cloud, as given, instead of estimating them."""

    radius: float = 0.1
    max_nn: int = 12
    orientation: str = "camera"
    use_input: bool = True

    def __post_init__(self):
        from .errors import ConfigError

        if not self.radius > 0:
            raise ConfigError(f"normals.radius must be > 0 m, got {self.radius}")
        if not 3 <= self.max_nn <= MAX_NN:
            raise ConfigError(f"normals.max_nn must be in [3, {MAX_NN}] (each neighbour costs 16 bytes a point), "
                              f"got {self.max_nn}")
        if self.orientation not in ORIENTATIONS:
            raise ConfigError(f"normals.orientation must be one of {ORIENTATIONS}, got {self.orientation!r}")


def estimate_normals(points_world: np.ndarray, camera_position_world: np.ndarray, params: NormalParams,
                     neighbours: "np.ndarray | None" = None, distances: "np.ndarray | None" = None) -> np.ndarray:
    """Unit normals ``(n, 3)`` of ``points_world (n, 3)``, oriented per ``params.orientation``.

    Each normal is the least-spread direction of the point's ``max_nn`` nearest points within
    ``radius`` (itself included), as Open3D's ``estimate_normals`` with a hybrid search computes
    it (the same closed-form eigenvector; ``tests/test_neighbours.py`` compares the two).
    ``neighbours, distances (n, k)``: nearest-neighbour lists already found (the outlier
    removal's, ascending, -1 where missing); rows with fewer than ``max_nn`` are searched again.
    """
    from .kernels.normals import plane_normals
    from .spatial import nearest_neighbours

    points_world = np.ascontiguousarray(points_world, dtype=float)
    n = len(points_world)
    k = min(params.max_nn, n)
    if neighbours is None or neighbours.shape[1] < k:
        index, dist = nearest_neighbours(points_world, k)
    else:
        index, dist = neighbours[:, :k].copy(), distances[:, :k].copy()
        short = np.flatnonzero(index[:, -1] < 0)
        if len(short):
            index[short], dist[short] = nearest_neighbours(points_world, k, rows=short)
    counts = np.sum(dist <= params.radius, axis=1)
    normals = np.empty((n, 3))
    plane_normals(points_world, np.ascontiguousarray(index), counts, normals)
    if params.orientation == "camera":
        towards = np.asarray(camera_position_world, dtype=float) - points_world
        flip = np.einsum("ij,ij->i", normals, towards) < 0
        normals[flip] *= -1.0
        return normals
    return orient_outward(points_world, normals, params.max_nn)


def orient_outward(points_world: np.ndarray, normals: np.ndarray, k: int = 12) -> np.ndarray:
    """Orient the normals of a closed surface consistently (Open3D's tangent-plane propagation),
    then flip them all if most point towards the centroid rather than away from it. Points on a
    line or a circle, which Open3D's Qhull refuses, keep the centroid rule alone."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_world))
    pcd.normals = o3d.utility.Vector3dVector(normals)
    if len(points_world) > k:
        try:
            pcd.orient_normals_consistent_tangent_plane(k)
        except RuntimeError:  # "QH6239 Qhull precision error: initial Delaunay input sites are cocircular"
            pass
    normals = np.asarray(pcd.normals).copy()
    outward = np.einsum("ij,ij->i", points_world - points_world.mean(axis=0), normals)
    if np.sum(outward > 0) < np.sum(outward < 0):
        normals = -normals
    return normals


def orient_input(points_world: np.ndarray, normals_world: np.ndarray, camera_position_world: np.ndarray,
                 object_ids: np.ndarray, params: NormalParams) -> tuple:
    """Input normals ``(n, 3)`` of ``points_world (n, 3)`` as given, or all flipped when more than
    :data:`INWARD_SHARE` of the objects' normals (``object_ids >= 0``) point into them: away from
    the camera for a single view (whose every seen surface faces it), towards their object's
    centroid for a complete cloud (``params.orientation == 'outward'``).

    Returns ``(normals_world, warning)``: warning is None, or one line saying they were flipped.
    """
    on = object_ids >= 0
    if not on.any():
        return normals_world, None
    if params.orientation == "camera":
        outward = camera_position_world - points_world[on]
        against = f"away from the viewpoint ({', '.join(f'{v:.3g}' for v in camera_position_world)})"
    else:
        ids = object_ids[on]
        sums = np.stack([np.bincount(ids, weights=points_world[on, c]) for c in range(3)], axis=1)
        outward = points_world[on] - sums[ids] / np.bincount(ids)[ids, None]  # from each point's own object's centroid
        against = "towards their object's centroid"
    share = float(np.mean(np.einsum("ij,ij->i", normals_world[on], outward) < 0))
    if share <= INWARD_SHARE:
        return normals_world, None
    return -normals_world, (f"{100 * share:.0f}% of the input normals point into the objects ({against}): "
                            "they were flipped; give outward normals, or set [normals] use_input = false")
