"""Synthetic scenes with known answers: boxes on a table, sampled or seen by a virtual camera.

Used by the tests, the benchmarks and ``normalgrasp demo``. World frame: z up, the table top
at z = 0, metres.
"""

from __future__ import annotations

import numpy as np

from .frames import invert_transform


def look_at(eye_world, target_world, up_world=(0.0, 0.0, 1.0)) -> np.ndarray:
    """camera2world of a camera at ``eye_world`` looking at ``target_world`` (OpenCV axes:
    x right, y down, z forward)."""
    eye, target, up = (np.asarray(a, dtype=float) for a in (eye_world, target_world, up_world))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


def box_surface(size, spacing: float, centre=(0.0, 0.0, 0.0), yaw: float = 0.0, bottom: bool = False):
    """Points and outward normals ``(n, 3)`` on the faces of a box standing on z = centre z.

    size : (sx, sy, sz) metres; the box spans z in [0, sz] above ``centre``; yaw turns it about z.
    """
    sx, sy, sz = size
    half = np.array([sx, sy, sz]) / 2
    pts, nrm = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            if axis == 2 and sign < 0 and not bottom:
                continue
            a, b = [d for d in range(3) if d != axis]
            ga = np.arange(-half[a], half[a] + 1e-12, spacing)
            gb = np.arange(-half[b], half[b] + 1e-12, spacing)
            A, B = np.meshgrid(ga, gb, indexing="ij")
            face = np.zeros((A.size, 3))
            face[:, a], face[:, b], face[:, axis] = A.ravel(), B.ravel(), sign * half[axis]
            normal = np.zeros((A.size, 3))
            normal[:, axis] = sign
            pts.append(face)
            nrm.append(normal)
    pts, nrm = np.concatenate(pts), np.concatenate(nrm)
    pts[:, 2] += half[2]
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return pts @ R.T + np.asarray(centre, dtype=float), nrm @ R.T


def plane_surface(extent: float, spacing: float, z: float = 0.0):
    """A square of side ``extent`` at height ``z``, with normals +z."""
    g = np.arange(-extent / 2, extent / 2 + 1e-12, spacing)
    X, Y = np.meshgrid(g, g, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], axis=1)
    return pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1))


def box_on_table(size=(0.05, 0.07, 0.10), spacing: float = 0.002, yaw: float = 0.0, table: float = 0.4):
    """A complete (every face but the bottom) box on a table, with exact normals.
    Returns ``points_world, normals_world``."""
    bp, bn = box_surface(size, spacing, yaw=yaw)
    tp, tn = plane_surface(table, spacing * 2)
    r = np.max(size[:2]) / 2 * np.sqrt(2) + 0.002
    keep = np.linalg.norm(tp[:, :2], axis=1) > r  # no table under the box
    return np.concatenate([bp, tp[keep]]), np.concatenate([bn, tn[keep]])


def render_depth_image(meshes, camera2world, width: int = 640, height: int = 480, fx: float = 525.0,
                       fy: float = 525.0, noise_at_1m: float = 0.0015, rng=None) -> np.ndarray:
    """Ray-cast Open3D triangle meshes (world frame) from a pinhole camera (principal point at the
    image centre, OpenCV axes). Returns the depth image ``(height, width)`` in metres, 0 where a
    ray hits nothing, with noise ``noise_at_1m * depth^2`` (m)."""
    import open3d as o3d

    rng = np.random.default_rng(rng)
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    K = o3d.core.Tensor([[fx, 0, width / 2], [0, fy, height / 2], [0, 0, 1]], dtype=o3d.core.Dtype.Float64)
    world2camera = o3d.core.Tensor(invert_transform(camera2world))
    rays = scene.create_rays_pinhole(K, world2camera, width, height)
    t = scene.cast_rays(rays)["t_hit"].numpy()
    dirs = rays.numpy()[..., 3:]
    depth = t * (dirs @ camera2world[:3, 2])  # distance along the optical axis
    depth[~np.isfinite(depth)] = 0.0
    hit = depth > 0
    depth[hit] *= 1 + rng.normal(0, 1, int(hit.sum())) * noise_at_1m * depth[hit]
    return depth


def render_depth(meshes, camera2world, width: int = 640, height: int = 480, fx: float = 525.0, fy: float = 525.0,
                 noise_at_1m: float = 0.0015, rng=None) -> np.ndarray:
    """:func:`render_depth_image` back-projected: camera-frame points ``(n, 3)``, misses dropped."""
    from .io import points_from_depth

    depth = render_depth_image(meshes, camera2world, width, height, fx, fy, noise_at_1m, rng)
    return points_from_depth(depth, (fx, fy, width / 2, height / 2))


def box_mesh(size, centre=(0.0, 0.0, 0.0), yaw: float = 0.0):
    """An Open3D box mesh standing on ``centre`` (z up)."""
    import open3d as o3d

    mesh = o3d.geometry.TriangleMesh.create_box(*size)
    mesh.translate((-size[0] / 2, -size[1] / 2, 0.0))
    mesh.rotate(mesh.get_rotation_matrix_from_xyz((0, 0, yaw)), center=(0, 0, 0))
    mesh.translate(centre)
    return mesh


def cup_mesh(radius: float = 0.04, height: float = 0.08, wall: float = 0.002, sections: int = 96):
    """An Open3D mesh of an open cup standing on z = 0 (z up): a cylinder of outer ``radius``
    and ``height`` whose side and bottom are ``wall`` thick, metres."""
    import open3d as o3d

    r_in = radius - wall
    profile = np.array([[0.0, 0.0], [radius, 0.0], [radius, height], [r_in, height], [r_in, wall], [0.0, wall]])
    angles = 2 * np.pi * np.arange(sections) / sections
    rings = np.stack([np.c_[r * np.cos(angles), r * np.sin(angles), np.full(sections, z)] for r, z in profile])
    vertices = rings.reshape(-1, 3)
    faces = []
    for k in range(len(profile) - 1):
        a = k * sections + np.arange(sections)
        b = k * sections + (np.arange(sections) + 1) % sections
        faces += [np.c_[a, b, a + sections], np.c_[b, b + sections, a + sections]]
    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices),
                                     o3d.utility.Vector3iVector(np.concatenate(faces).astype(np.int32)))


def tabletop(seed: int = 0, width: int = 640, height: int = 480, fx: float = 525.0, distance: float = 0.75):
    """A table (1.2 x 1.2 m) with a box, a can and a small box, seen from the front and above.

    Returns ``points_camera (n, 3), camera2world (4, 4)``; about 240,000 points at 640 x 480,
    the size of the thesis's clouds.
    """
    import open3d as o3d

    table = o3d.geometry.TriangleMesh.create_box(1.2, 1.2, 0.02)
    table.translate((-0.6, -0.6, -0.02))
    can = o3d.geometry.TriangleMesh.create_cylinder(0.035, 0.12, resolution=64)
    can.translate((0.10, 0.06, 0.06))
    meshes = [table, box_mesh((0.05, 0.16, 0.21), (-0.08, 0.0, 0.0), 0.3), can, box_mesh((0.06, 0.06, 0.05), (0.08, -0.12, 0.0), -0.5)]
    eye = np.array([-distance * 0.75, 0.05, distance * 0.66])
    camera2world = look_at(eye, (0.0, 0.0, 0.06))
    return render_depth(meshes, camera2world, width, height, fx, fx, rng=seed), camera2world
