"""Multi-view fusion (beyond the thesis; its chapter 6): several depth frames with their camera
poses integrated into one cloud by a TSDF (Open3D's ``UniformTSDFVolume`` over the frames'
bounding box; its ``ScalableTSDFVolume`` returned empty surfaces in Open3D 0.20 here), which
``detect`` then treats as a complete cloud (normals oriented outward).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .frames import check_transform, invert_transform
from .io import intrinsics_tuple


@dataclass(frozen=True)
class Frame:
    """One depth frame: ``depth_m (h, w)`` metres (0 or NaN = missing), ``intrinsics`` (fx, fy,
    cx, cy) pixels, ``camera2world (4, 4)``."""

    depth_m: np.ndarray
    intrinsics: tuple
    camera2world: np.ndarray


MAX_RESOLUTION = 400  # voxels a side: Open3D's volume takes ~49 bytes a voxel: 3.2 GB at 400^3 (6.6 GB at 512^3)
VOXEL_RANGE = (0.0005, 0.1)  # m, the voxel sizes accepted


def fuse(frames, voxel: float = 0.002, truncation: float = 0.008, max_depth: float = 3.0, bounds=None):
    """Integrate ``frames`` (a sequence of :class:`Frame`) into a TSDF with ``voxel`` metre voxels
    in ``VOXEL_RANGE`` (grown if the frames' bounding box would need more than ``MAX_RESOLUTION``
    per side, which bounds the memory at about 3 GB). ``bounds`` =
    ``(lo (3,), hi (3,))`` world-frame box to fuse (default: all that the frames saw).

    Returns ``points_world (n, 3), normals_world (n, 3)``: the fused surface, normals pointing out
    of the surface (towards where the cameras saw it from).
    """
    import open3d as o3d

    from .io import points_from_depth
    from .frames import transform_points

    if not VOXEL_RANGE[0] <= voxel <= VOXEL_RANGE[1]:
        from .errors import ConfigError

        raise ConfigError(f"voxel must be in [{VOXEL_RANGE[0]}, {VOXEL_RANGE[1]}] m, got {voxel}")
    frames = list(frames)
    if len(frames) < 1:
        raise InputError("fuse needs at least one depth frame")
    seen = []
    for n, f in enumerate(frames):
        d = np.asarray(f.depth_m, dtype=float)
        d = np.where(np.isfinite(d) & (d > 0) & (d < max_depth), d, 0.0)
        seen.append(transform_points(check_transform(f.camera2world, f"frame {n} camera2world"), points_from_depth(d, f.intrinsics)))
    seen = np.concatenate(seen)
    if bounds is not None:
        seen = seen[np.all((seen >= bounds[0]) & (seen <= bounds[1]), axis=1)]
    if len(seen) == 0:
        raise InputError("the depth frames hold no valid depth (0 or NaN everywhere, beyond max_depth or out of bounds)")
    lo, hi = seen.min(axis=0) - 2 * truncation, seen.max(axis=0) + 2 * truncation
    length = float(np.max(hi - lo))
    resolution = int(min(MAX_RESOLUTION, np.ceil(length / voxel)))
    volume = o3d.pipelines.integration.UniformTSDFVolume(
        length=length, resolution=resolution, sdf_trunc=max(truncation, 2.0 * length / resolution),
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.NoColor, origin=lo.reshape(3, 1))
    for n, f in enumerate(frames):
        depth = np.asarray(f.depth_m, dtype=np.float32)
        if depth.ndim != 2:
            raise InputError(f"frame {n}: depth must be a 2-D image, got shape {depth.shape}")
        depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
        fx, fy, cx, cy = intrinsics_tuple(f.intrinsics)
        h, w = depth.shape
        intr = o3d.camera.PinholeCameraIntrinsic(w, h, fx, fy, cx, cy)
        depth_image = o3d.geometry.Image(depth)
        color = o3d.geometry.Image(np.zeros((h, w, 3), dtype=np.uint8))
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(color, depth_image, depth_scale=1.0,
                                                                  depth_trunc=max_depth, convert_rgb_to_intensity=False)
        extrinsic = invert_transform(f.camera2world)  # world2camera
        volume.integrate(rgbd, intr, extrinsic)
    mesh = volume.extract_triangle_mesh()
    if bounds is not None:
        mesh = mesh.crop(o3d.geometry.AxisAlignedBoundingBox(np.asarray(bounds[0], float), np.asarray(bounds[1], float)))
    if len(mesh.vertices) == 0:
        raise InputError("the fused volume is empty: check the depth units (metres) and the camera poses")
    mesh.compute_vertex_normals()
    return np.asarray(mesh.vertices).copy(), np.asarray(mesh.vertex_normals).copy()
