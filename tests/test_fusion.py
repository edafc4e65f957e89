"""Multi-view fusion of rendered views of a known box recovers its extents."""

import numpy as np
import open3d as o3d

from normalgrasp import detect, scenes
from normalgrasp.config import DetectorConfig
from normalgrasp.fusion import Frame, fuse


def in_box_frame(vectors, yaw):
    """``vectors (n, 3)`` world turned by ``-yaw`` about z: in the frame of a box turned by ``yaw``."""
    c, s = np.cos(-yaw), np.sin(-yaw)
    return vectors @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T


def robust_extent(points, yaw=0.0):
    """Extent along the box's x and y and the top's height of the points above the table (0.5 - 99.5
    percentiles: marching cubes leaves a few stray vertices at the edges)."""
    above = in_box_frame(points[points[:, 2] > 0.01], yaw)
    lo, hi = np.percentile(above[:, :2], 0.5, axis=0), np.percentile(above[:, :2], 99.5, axis=0)
    return np.r_[hi - lo, np.percentile(above[:, 2], 99.5)]


def thickness_across(closing, size, yaw=0.0):
    """The box's thickness along each closing axis ``(n, 3)``; each must be normal to a side face."""
    local = np.abs(in_box_frame(closing, yaw))
    assert np.all(local[:, :2].max(axis=1) > 0.99), local
    return np.where(local[:, 0] > 0.99, size[0], size[1])


def test_fused_views_recover_box_extents():
    size = (0.05, 0.08, 0.10)
    box = scenes.box_mesh(size, yaw=0.4)
    table = o3d.geometry.TriangleMesh.create_box(0.6, 0.6, 0.01).translate((-0.3, -0.3, -0.01))
    frames = []
    for k, azimuth in enumerate(np.radians([0, 120, 240])):
        eye = [0.45 * np.cos(azimuth), 0.45 * np.sin(azimuth), 0.4]
        T = scenes.look_at(eye, [0, 0, 0.05])
        depth = scenes.render_depth_image([box, table], T, 320, 240, 260.0, 260.0, noise_at_1m=0.001, rng=k)
        frames.append(Frame(depth, (260.0, 260.0, 160.0, 120.0), T))
    points, normals = fuse(frames)
    extent = robust_extent(points, yaw=0.4)
    assert np.all(np.abs(extent - np.array(size)) < 0.005), extent
    # the fused cloud is complete: grasps across its side faces, with high scores
    result = detect(points, normals, DetectorConfig().replace(normals={"orientation": "outward"}),
                    viewpoint_world=[0.0, 0.0, 1.0])
    assert len(result) == 10 and np.all(result.scores > 0.85) and not result.guessed_contacts.any()
    assert np.all(np.abs(result.widths - thickness_across(result.grasps2world[:, :3, 0], size, yaw=0.4)) < 0.005)


def test_cli_fuse_writes_the_fused_cloud_and_detect_grasps_it_across_its_faces(tmp_path):
    import json

    from normalgrasp.cli import main
    from normalgrasp.errors import ConfigError
    from normalgrasp.io import load_cloud

    size = (0.05, 0.07, 0.09)
    box = scenes.box_mesh(size)
    table = o3d.geometry.TriangleMesh.create_box(0.6, 0.6, 0.01).translate((-0.3, -0.3, -0.01))
    args, poses, frames = ["fuse"], [], []
    for k, azimuth in enumerate(np.radians([30, 150, 270])):
        T = scenes.look_at([0.45 * np.cos(azimuth), 0.45 * np.sin(azimuth), 0.4], [0, 0, 0.05])
        depth = scenes.render_depth_image([box, table], T, 320, 240, 260.0, 260.0, rng=k)
        np.save(tmp_path / f"d{k}.npy", depth)
        np.savetxt(tmp_path / f"p{k}.txt", T)
        args.append(str(tmp_path / f"d{k}.npy"))
        poses.append(str(tmp_path / f"p{k}.txt"))
        frames.append(Frame(depth, (260.0, 260.0, 160.0, 120.0), T))
    out = tmp_path / "fused.ply"
    assert main([*args, "--poses", *poses, "--intrinsics", "260", "260", "160", "120", "-o", str(out), "--quiet"]) == 0
    cloud = load_cloud(out)
    points, normals = fuse(frames)  # what the library fuses from the same frames, written as float32
    np.testing.assert_allclose(cloud.points_world, points, atol=1e-6)
    np.testing.assert_allclose(cloud.normals_world, normals, atol=1e-6)
    assert np.all(np.abs(robust_extent(cloud.points_world) - size) < 0.005)
    grasps = tmp_path / "g.json"
    assert main(["detect", str(out), "--complete", "-o", str(grasps), "--quiet"]) == 0
    found = json.loads(grasps.read_text())["grasps"]
    thickness = thickness_across(np.array([g["closing"] for g in found]), size)  # across its side faces
    assert len(found) == 10 and np.all(np.abs(np.array([g["width"] for g in found]) - thickness) < 0.005)
    assert all(not g["guessed_contacts"] and g["score"] > 0.85 for g in found)  # complete: both faces seen
    before = out.read_bytes()
    assert main([*args, "--poses", poses[0], "-o", str(out), "--quiet"]) == ConfigError.exit_code  # one pose, three frames
    assert out.read_bytes() == before
