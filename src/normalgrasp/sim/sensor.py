"""A virtual depth camera like a Kinect v2, ray cast with Open3D.

Camera frame: OpenCV convention (x right, y down, z forward), metres. The camera stands
``distance`` from the object's centre, ``elevation`` above the horizontal and ``azimuth`` around
the front direction (world -x towards +x), looking at the object.

Noise model (per pixel, along the ray): Gaussian depth noise with standard deviation
``sigma_1m * (z / 1 m)^2``; pixels are dropped where the ray meets the surface at more than
``max_incidence`` from its normal (grazing) and where the depth jumps by more than
``edge_jump`` to a 4-neighbour (depth edges, where a real time-of-flight camera returns mixed pixels).

What the camera sees: ``surface = "collision"`` (default) ray casts the union of the convex parts
the physics collides with, so the cloud shows the surface the hand will touch, as a real camera
does; ``"render"`` casts the scanned mesh, which the parts enclose 1-2 mm out (up to 5 mm).

Modes: ``partial`` is one view; ``complete`` replaces the view's object points by points sampled
on the whole seen surface (``complete_spacing`` apart, same noise at the camera's
distance), keeping the table points as the camera sees them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, require
from ..frames import invert_transform, transform_points
from ..scenes import look_at

MODES = ("partial", "complete", "multiview")
SURFACES = ("collision", "render")
MULTIVIEW_AZIMUTHS_DEG = (0.0, 120.0, 240.0)  # the extra cameras turn about the object by these
MULTIVIEW_REACH = np.array([0.3, 0.3, 0.35])  # m, the fused box around the object


@dataclass(frozen=True)
class SensorParams:
    """Depth camera parameters; pixels, metres, degrees."""

    width: int = 512
    height: int = 424
    fx: float = 365.0
    fy: float = 365.0
    cx: float = 256.0
    cy: float = 212.0
    distance: tuple = (0.7, 1.0)
    elevation_deg: tuple = (30.0, 60.0)
    azimuth_deg: tuple = (-45.0, 45.0)
    sigma_1m: float = 0.0015
    max_incidence_deg: float = 78.0
    edge_jump: float = 0.02
    complete_spacing: float = 0.003
    complete_max_points: int = 30_000
    surface: str = "collision"

    def __post_init__(self):
        if self.width < 8 or self.height < 8 or self.fx <= 0 or self.fy <= 0:
            raise ConfigError("sensor width/height must be >= 8 px and fx, fy > 0")
        if not 0 < self.distance[0] <= self.distance[1]:
            raise ConfigError(f"sensor distance must be an increasing pair of positive metres, got {self.distance}")
        if self.surface not in SURFACES:
            raise ConfigError(f"sensor surface must be one of {', '.join(SURFACES)}, got {self.surface!r}")

    @property
    def intrinsic(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


@dataclass
class SensedCloud:
    """A sensed cloud.

    points_camera : (n, 3) float, metres, camera frame.
    camera2world : (4, 4).
    object_mask : (n,) bool, True where the point comes from an object, not the table (ground truth, for reports).
    """

    points_camera: np.ndarray
    camera2world: np.ndarray
    object_mask: np.ndarray
    mode: str
    normals_camera: "np.ndarray | None" = None  # multiview: the fused surface's normals
    seconds: float = 0.0  # time spent making the cloud that a robot would also spend (fusion)

    @property
    def points_world(self) -> np.ndarray:
        return transform_points(self.camera2world, self.points_camera)


def random_camera(target_world: np.ndarray, params: SensorParams, rng: np.random.Generator) -> np.ndarray:
    """``camera2world`` at a random distance, elevation and azimuth in front of ``target_world``."""
    d = rng.uniform(*params.distance)
    el = np.radians(rng.uniform(*params.elevation_deg))
    az = np.radians(rng.uniform(*params.azimuth_deg))
    offset = d * np.array([-np.cos(el) * np.cos(az), -np.cos(el) * np.sin(az), np.sin(el)])
    return look_at(target_world + offset, target_world)


def _table_mesh(half_extent: tuple):
    import open3d as o3d

    sx, sy, sz = (2 * h for h in half_extent)
    box = o3d.geometry.TriangleMesh.create_box(sx, sy, sz)
    box.translate((-half_extent[0], -half_extent[1], -sz))
    return o3d.t.geometry.TriangleMesh.from_legacy(box)


def mesh_scene(render_meshes, objects2world: np.ndarray):
    """An Open3D ``RaycastingScene`` holding the render meshes (trimeshes, object frames) posed at
    ``objects2world (k, 4, 4)``; geometry id j is mesh j."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for mesh, object2world in zip(render_meshes, objects2world):
        verts_world = transform_points(object2world, np.asarray(mesh.vertices, dtype=float))
        tmesh = o3d.t.geometry.TriangleMesh()
        tmesh.vertex.positions = o3d.core.Tensor(verts_world.astype(np.float32))
        tmesh.triangle.indices = o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.int32))
        scene.add_triangles(tmesh)
    return scene


def sense(render_mesh, object2world: np.ndarray, table_half: tuple, camera2world: np.ndarray, mode: str,
          params: SensorParams, rng: np.random.Generator) -> SensedCloud:
    """Ray cast the object's render mesh (a trimesh, object frame) posed at ``object2world`` and the
    table, add the noise model, and back-project to camera-frame points.

    Several objects (``partial`` mode only): ``render_mesh`` a list of k meshes and
    ``object2world (k, 4, 4)``; ``object_mask`` marks the points of any of them."""
    import open3d as o3d

    if mode not in MODES:
        raise ConfigError(f"sensor mode must be one of {', '.join(MODES)}, got '{mode}'")
    meshes = list(render_mesh) if isinstance(render_mesh, (list, tuple)) else [render_mesh]
    if len(meshes) > 1 and mode != "partial":
        raise ConfigError(f"several objects are sensed in partial mode only, got mode '{mode}'")
    if mode == "multiview":
        return _multiview(render_mesh, object2world, table_half, camera2world, params, rng)
    scene = mesh_scene(meshes, np.reshape(object2world, (-1, 4, 4)))
    scene.add_triangles(_table_mesh(table_half))
    world2camera = invert_transform(camera2world)
    rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
        o3d.core.Tensor(params.intrinsic), o3d.core.Tensor(world2camera), params.width, params.height)
    hit = scene.cast_rays(rays)
    r = rays.numpy().reshape(-1, 6)
    t = hit["t_hit"].numpy().ravel()
    gid = hit["geometry_ids"].numpy().ravel()
    normals = hit["primitive_normals"].numpy().reshape(-1, 3)
    ok = np.isfinite(t)
    dirs = r[:, 3:] / np.linalg.norm(r[:, 3:], axis=1, keepdims=True)
    points_world = r[:, :3] + r[:, 3:] * np.where(ok, t, 0)[:, None]
    points_camera = transform_points(world2camera, points_world)
    z = np.where(ok, points_camera[:, 2], np.inf)
    cos_inc = np.abs(np.sum(normals * dirs, axis=1))
    ok &= cos_inc > np.cos(np.radians(params.max_incidence_deg))
    depth = z.reshape(params.height, params.width)
    jump = np.zeros_like(depth, dtype=bool)
    for axis in (0, 1):
        with np.errstate(invalid="ignore"):
            d = np.abs(np.diff(depth, axis=axis))
        d = np.where(np.isfinite(d), d, np.inf) > params.edge_jump
        if axis == 0:
            jump[1:] |= d
            jump[:-1] |= d
        else:
            jump[:, 1:] |= d
            jump[:, :-1] |= d
    ok &= ~jump.ravel()
    pts = points_camera[ok]
    zn = pts[:, 2]
    noisy = zn + rng.normal(0.0, params.sigma_1m * zn ** 2)
    pts = pts * (noisy / zn)[:, None]
    is_object = gid[ok] < len(meshes)
    if mode == "complete":
        pts, is_object = _complete(render_mesh, object2world, world2camera, pts, is_object, params, rng)
    return SensedCloud(np.ascontiguousarray(pts), camera2world, is_object, mode)


def _complete(render_mesh, object2world, world2camera, pts, is_object, params: SensorParams, rng):
    """Object points sampled on the whole seen surface plus noise; the view's table points kept.
    On a union of parts, samples inside another part are dropped and as many drawn again."""
    from .scene import outside_other_parts

    trimesh = require("trimesh", "sim")
    seed = int(rng.integers(2**31))
    if "hulls" not in render_mesh.metadata:  # one closed mesh: every sample is on the outside
        count = int(min(params.complete_max_points, max(500, float(render_mesh.area) / params.complete_spacing ** 2)))
        samples, _ = trimesh.sample.sample_surface(render_mesh, count, seed=seed)
    else:
        samples, count = np.zeros((0, 3)), None
        for draw in range(8):
            batch, _ = trimesh.sample.sample_surface(render_mesh, params.complete_max_points, seed=seed + draw)
            batch = np.asarray(batch, dtype=float)
            keep = outside_other_parts(render_mesh, batch)
            if count is None:  # the outer area, from the first draw's kept share
                area = float(render_mesh.area) * keep.mean()
                count = int(min(params.complete_max_points, max(500, area / params.complete_spacing ** 2)))
            samples = np.vstack([samples, batch[keep]])
            if len(samples) >= count:
                break
        samples = samples[:count]
    samples_camera = transform_points(world2camera @ object2world, np.asarray(samples, dtype=float))
    sigma = params.sigma_1m * float(np.median(samples_camera[:, 2])) ** 2
    samples_camera = samples_camera + rng.normal(0.0, sigma, samples_camera.shape)
    table = pts[~is_object]
    out = np.vstack([table, samples_camera])
    mask = np.r_[np.zeros(len(table), bool), np.ones(len(samples_camera), bool)]
    return out, mask


def _multiview(render_mesh, object2world, table_half, camera2world, params: SensorParams, rng):
    """Partial views from ``camera2world`` and from cameras turned about the vertical through the
    object by :data:`MULTIVIEW_AZIMUTHS_DEG`, each with its own noise, fused by a TSDF
    (:func:`normalgrasp.fusion.fuse`). The cloud is returned in the world frame (identity pose)."""
    import time

    from ..fusion import Frame, fuse

    centre = object2world[:3, 3]
    frames, t_fuse = [], 0.0
    for az in np.radians(MULTIVIEW_AZIMUTHS_DEG):
        c, s = np.cos(az), np.sin(az)
        turn = np.eye(4)
        turn[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        turn[:3, 3] = centre - turn[:3, :3] @ centre
        cam = turn @ camera2world
        view = sense(render_mesh, object2world, table_half, cam, "partial", params, rng)
        frames.append(Frame(_depth_image(view.points_camera, params), (params.fx, params.fy, params.cx, params.cy), cam))
    t0 = time.perf_counter()
    points_world, normals_world = fuse(frames, voxel=0.002, bounds=(centre - MULTIVIEW_REACH, centre + MULTIVIEW_REACH))
    t_fuse += time.perf_counter() - t0
    is_object = points_world[:, 2] > 0.005
    return SensedCloud(points_world, np.eye(4), is_object, "multiview", normals_world, t_fuse)


def _depth_image(points_camera: np.ndarray, params: SensorParams) -> np.ndarray:
    """The sensor's depth image (m, 0 = missing) from its back-projected points."""
    depth = np.zeros((params.height, params.width))
    z = points_camera[:, 2]
    u = np.round(params.fx * points_camera[:, 0] / z + params.cx).astype(int)
    v = np.round(params.fy * points_camera[:, 1] / z + params.cy).astype(int)
    ok = (u >= 0) & (u < params.width) & (v >= 0) & (v < params.height)
    depth[v[ok], u[ok]] = z[ok]
    return depth
