"""Multi-view fusion of rendered views of a known box recovers its extents."""

import numpy as np
import open3d as o3d

from normalgrasp import detect, scenes
from normalgrasp.config import DetectorConfig
from normalgrasp.fusion import Frame, fuse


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
    above = points[points[:, 2] > 0.01]
    c, s = np.cos(-0.4), np.sin(-0.4)
    local = above[:, :2] @ np.array([[c, -s], [s, c]]).T  # undo the yaw
    # robust extents (0.5 - 99.5 percentiles): marching cubes leaves a few stray vertices at the edges
    lo, hi = np.percentile(local, 0.5, axis=0), np.percentile(local, 99.5, axis=0)
    extent = np.r_[hi - lo, np.percentile(above[:, 2], 99.5)]
    assert np.all(np.abs(extent - np.array(size)) < 0.005), extent
    # the fused cloud is complete: grasps across the 5 cm, with high scores
    result = detect(points, normals, DetectorConfig().replace(normals={"orientation": "outward"}),
                    viewpoint_world=[0.0, 0.0, 1.0])
    assert len(result) > 0 and result.scores[0] > 0.85


def test_cli_fuse_writes_a_cloud_detect_reads(tmp_path):
    from normalgrasp.cli import main

    box = scenes.box_mesh((0.05, 0.07, 0.09))
    table = o3d.geometry.TriangleMesh.create_box(0.6, 0.6, 0.01).translate((-0.3, -0.3, -0.01))
    args = ["fuse"]
    poses = []
    for k, azimuth in enumerate(np.radians([30, 150, 270])):
        T = scenes.look_at([0.45 * np.cos(azimuth), 0.45 * np.sin(azimuth), 0.4], [0, 0, 0.05])
        depth = scenes.render_depth_image([box, table], T, 320, 240, 260.0, 260.0, rng=k)
        np.save(tmp_path / f"d{k}.npy", depth)
        np.savetxt(tmp_path / f"p{k}.txt", T)
        args.append(str(tmp_path / f"d{k}.npy"))
        poses.append(str(tmp_path / f"p{k}.txt"))
    out = tmp_path / "fused.ply"
    assert main([*args, "--poses", *poses, "--intrinsics", "260", "260", "160", "120", "-o", str(out), "--quiet"]) == 0
    grasps = tmp_path / "g.json"
    assert main(["detect", str(out), "--complete", "-o", str(grasps), "--quiet"]) == 0
    assert main([*args, "--poses", poses[0], "-o", str(out), "--quiet"]) != 0  # one pose for three frames
