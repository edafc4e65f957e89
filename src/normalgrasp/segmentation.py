"""Stage 4, object segmentation: split clusters of touching objects along concave creases.

Pre-processing groups points into objects by distance (DBSCAN), so objects that touch are one
cluster. Where two objects touch, their surfaces meet at a concave crease; a single object's
faces meet at convex edges or blend smoothly. Following the locally-convex-connected-patches
idea (Stein et al., CVPR 2014), each cluster is cut into voxel patches, neighbouring patches are
connected when their joint is convex or smooth, and the connected parts are the objects. A part
becomes its own object only if it is large, reaches down to the table and stands beside, not
inside, the others (a mug's handle or the inside of its cavity stays with the mug). Objects
whose touching faces are flush (coplanar) or whose base the camera cannot see stay together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frames import perpendicular_basis
from .spatial import voxel_means


@dataclass(frozen=True)
class SegmentationParams:
    """split : cut clusters along concave creases (False keeps the DBSCAN clusters).
    voxel : patch size, m. concave_angle : neighbouring patches whose normals differ by more
    than this (radians) across a concave joint are cut apart. min_fraction : a part must hold
    at least this fraction of its cluster's points (and ``min_points``) to become an object.
    max_overlap : a part whose table footprint lies more than this fraction inside a larger
    part's footprint stays with it. base_height : a part whose lowest point is higher than this
    above the table (m) does not stand on it and stays with its neighbours."""

    split: bool = True
    voxel: float = 0.005
    concave_angle: float = 0.5236
    min_fraction: float = 0.15
    min_points: int = 50
    max_overlap: float = 0.5
    base_height: float = 0.015

    def __post_init__(self):
        from .errors import ConfigError

        if not self.voxel > 0:
            raise ConfigError(f"segmentation.voxel must be > 0 m, got {self.voxel}")
        if not 0 < self.concave_angle < np.pi:
            raise ConfigError(f"segmentation.concave_angle must be in (0, pi) radians, got {self.concave_angle}")
        if not 0 < self.min_fraction < 0.5:
            raise ConfigError(f"segmentation.min_fraction must be in (0, 0.5), got {self.min_fraction}")


def split_touching(points_world: np.ndarray, normals_world: np.ndarray, object_ids: np.ndarray, plane,
                   params: SegmentationParams) -> np.ndarray:
    """New object ids (n,) for ``points_world``: each cluster of ``object_ids`` (-1: none) split
    into the objects it holds. ``plane`` is the table (:class:`normalgrasp.preprocess.Plane`;
    None: no split); normals must point out of the surface (towards the camera for a single view)."""
    if not params.split or plane is None or not (object_ids >= 0).any():
        return object_ids
    out = np.full_like(object_ids, -1)
    next_id = 0
    for obj in np.unique(object_ids[object_ids >= 0]):
        members = np.flatnonzero(object_ids == obj)
        parts = _parts(points_world[members], normals_world[members], plane, params)
        out[members] = parts + next_id
        next_id += int(parts.max()) + 1
    return out


def _parts(points: np.ndarray, normals: np.ndarray, plane, params: SegmentationParams) -> np.ndarray:
    """Part label (0, 1, ...) of each point of one cluster."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    whole = np.zeros(len(points), np.int64)  # the answer whenever the cluster does not split
    inverse, size, centre, normal = voxel_means(points, params.voxel, normals)
    n_vox = len(size)
    if n_vox < 2:
        return whole
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    pairs = cKDTree(centre).query_pairs(1.8 * params.voxel, output_type="ndarray")
    if len(pairs) == 0:
        return whole
    a, b = pairs[:, 0], pairs[:, 1]
    d = centre[a] - centre[b]
    convex = np.einsum("ij,ij->i", normal[a] - normal[b], d) >= 0
    smooth = np.einsum("ij,ij->i", normal[a], normal[b]) >= np.cos(params.concave_angle)
    # patches on a concave crease are left out of the graph: at a corner where a crease meets a
    # convex edge, a pair across the corner can look convex and would bridge the two objects
    crease = np.zeros(n_vox, bool)
    crease[a[~convex & ~smooth]] = True
    crease[b[~convex & ~smooth]] = True
    keep = ~crease[a] & ~crease[b]
    graph = coo_matrix((np.ones(int(keep.sum())), (a[keep], b[keep])), shape=(n_vox, n_vox))
    n_parts, voxel_part = connected_components(graph, directed=False)
    if n_parts == 1:
        return whole
    part_points = np.bincount(voxel_part, weights=np.where(crease, 0, size), minlength=n_parts)
    base = np.full(n_parts, np.inf)
    np.minimum.at(base, voxel_part[inverse], plane.height(points))
    big = (part_points >= max(params.min_points, params.min_fraction * len(points))) & (base <= params.base_height)
    big_ids = np.flatnonzero(big)
    if len(big_ids) < 2:
        return whole
    # a big part whose footprint lies inside a bigger one's stays with it (a cavity's floor)
    e1, e2 = (w[0] for w in perpendicular_basis(plane.normal[None, :]))
    flat = np.stack([centre @ e1, centre @ e2], axis=1)
    for p in sorted(big_ids, key=lambda q: part_points[q]):
        others = [q for q in big_ids if q != p and big[q] and part_points[q] >= part_points[p]]
        for q in others:
            if _inside_fraction(flat[voxel_part == p], flat[voxel_part == q]) > params.max_overlap:
                big[p] = False
                voxel_part[voxel_part == p] = q
                break
    big_ids = np.flatnonzero(big)
    if len(big_ids) < 2:
        return whole
    # every crease patch and small part joins the big part nearest to it
    owner = np.isin(voxel_part, big_ids) & ~crease
    _, nearest = cKDTree(centre[owner]).query(centre[~owner])
    voxel_part[~owner] = voxel_part[owner][nearest]
    relabel = np.full(n_parts, -1)
    relabel[big_ids] = np.arange(len(big_ids))
    return relabel[voxel_part][inverse].astype(np.int64)


def _inside_fraction(flat_a: np.ndarray, flat_b: np.ndarray) -> float:
    """Fraction of the 2-D points ``flat_a`` inside the convex hull of ``flat_b``."""
    from scipy.spatial import Delaunay, QhullError

    try:
        return float(np.mean(Delaunay(flat_b).find_simplex(flat_a) >= 0))
    except (QhullError, ValueError):  # b is a line or too few points: it contains nothing
        return 0.0
