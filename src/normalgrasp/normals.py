"""Stage 3, surface normals (thesis 3.3.1, Algorithm 1 line 4).

Open3D's hybrid KD-tree search: up to ``max_nn`` neighbours within ``radius`` (the thesis's
12 and 0.1 m). A single-view cloud's normals point towards the camera; a complete
(reconstructed or fused) cloud's normals are oriented consistently and then outward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ORIENTATIONS = ("camera", "outward")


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
        if self.max_nn < 3:
            raise ConfigError(f"normals.max_nn must be >= 3, got {self.max_nn}")
        if self.orientation not in ORIENTATIONS:
            raise ConfigError(f"normals.orientation must be one of {ORIENTATIONS}, got {self.orientation!r}")


def estimate_normals(points_world: np.ndarray, camera_position_world: np.ndarray, params: NormalParams) -> np.ndarray:
    """Unit normals ``(n, 3)`` of ``points_world (n, 3)``, oriented per ``params.orientation``."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_world))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=params.radius, max_nn=params.max_nn))
    if params.orientation == "camera":
        pcd.orient_normals_towards_camera_location(np.asarray(camera_position_world, dtype=float))
        return np.asarray(pcd.normals).copy()
    return orient_outward(points_world, np.asarray(pcd.normals).copy(), params.max_nn)


def orient_outward(points_world: np.ndarray, normals: np.ndarray, k: int = 12) -> np.ndarray:
    """Orient the normals of a closed surface consistently (Open3D's tangent-plane propagation),
    then flip them all if most point towards the centroid rather than away from it."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points_world))
    pcd.normals = o3d.utility.Vector3dVector(normals)
    if len(points_world) > k:
        pcd.orient_normals_consistent_tangent_plane(k)
    normals = np.asarray(pcd.normals).copy()
    outward = np.einsum("ij,ij->i", points_world - points_world.mean(axis=0), normals)
    if np.sum(outward > 0) < np.sum(outward < 0):
        normals = -normals
    return normals
