"""Our grid k-NN, outlier removal and normals against Open3D's, on the real captures.

    python benchmarks/bench_neighbours.py [--repeat 5]

For each capture in ../shared/data/real, on the points above its table (what the detector's
outlier removal sees), times Open3D's ``remove_statistical_outlier(20, 2.0)`` followed by
``estimate_normals`` (hybrid 0.1 m / 12) on the kept points, against normalgrasp's
``nearest_neighbours`` + ``statistical_inliers`` + ``estimate_normals`` reusing the lists, and
prints whether the kept points are the same and how far the normals are apart (and how many of
the differing ones have a tie between their 12th and 13th neighbour distances, where any
KD-tree may pick either point).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from normalgrasp import load_cloud
from normalgrasp.config import DetectorConfig
from normalgrasp.normals import estimate_normals
from normalgrasp.preprocess import _among, preprocess, statistical_inliers
from normalgrasp.spatial import nearest_neighbours

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"


def median_time(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    if not REAL.is_dir():
        print(f"no captures: {REAL} is missing", file=sys.stderr)
        return 1
    import open3d as o3d

    config = DetectorConfig()
    p = config.preprocess
    params = config.normals
    files = sorted(f for f in REAL.rglob("*") if f.suffix in (".pcd", ".npy", ".ply"))
    print(f"{'capture':<42} {'points':>7}  open3d  ours   same kept  normals >1e-4 deg (tied)  >1 deg")
    for path in files:
        cloud = load_cloud(path)
        above = preprocess(cloud.points_world, cloud.camera_position_world,
                           p.__class__(**{**p.__dict__, "outlier_neighbors": 0}))
        points = np.ascontiguousarray(above.points_world)
        camera = cloud.camera_position_world
        if len(points) <= p.outlier_neighbors:
            continue

        def theirs():
            pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
            _, keep = pcd.remove_statistical_outlier(p.outlier_neighbors, p.outlier_std_ratio)
            kept = pcd.select_by_index(keep)
            kept.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=params.radius, max_nn=params.max_nn))
            kept.orient_normals_towards_camera_location(camera)
            return np.sort(np.asarray(keep)), np.asarray(kept.normals)

        def ours():
            index, distance = nearest_neighbours(points, p.outlier_neighbors)
            keep = statistical_inliers(distance, p.outlier_std_ratio)
            index, distance = _among(keep, index[keep], distance[keep])
            return keep, estimate_normals(points[keep], camera, params, index, distance)

        theirs()
        ours()  # warm-up (kernel loading)
        t_theirs, (keep_theirs, n_theirs) = median_time(theirs, args.repeat)
        t_ours, (keep_ours, n_ours) = median_time(ours, args.repeat)
        same = np.array_equal(keep_theirs, keep_ours)
        line = f"{str(path.relative_to(REAL)):<42} {len(points):>7}  {t_theirs:6.3f} {t_ours:6.3f}  {str(same):<9}"
        if same:
            angle = np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", n_theirs, n_ours)), 0, 1)))
            kept = points[keep_ours]
            _, d = nearest_neighbours(kept, min(params.max_nn + 1, len(kept)))
            tied = np.abs(d[:, -1] - d[:, -2]) <= 1e-9 * np.maximum(d[:, -2], 1e-12)
            differ = angle > 1e-4
            flipped = np.einsum("ij,ij->i", n_theirs, n_ours) < 0
            line += (f"  {differ.sum():>6} ({(differ & tied).sum():>6})  {np.sum(angle > 1):>6}"
                     f"  opposite signs {flipped.sum()}")
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
