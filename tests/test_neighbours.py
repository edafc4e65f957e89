"""Nearest neighbours, the statistical outlier removal and the normals against the libraries
they replace (scipy's KD-tree, Open3D's filter and normal estimation)."""

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree

from normalgrasp.normals import NormalParams, estimate_normals
from normalgrasp.preprocess import statistical_inliers
from normalgrasp.spatial import nearest_neighbours


def wavy_surface(n=6000, seed=0, outliers=0):
    """A curved, noisy surface patch 10 cm across with ~1.5 mm spacing (metres), a few outliers
    scattered above it: no two distances tie."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.05, 0.05, size=(n, 2))
    z = 0.01 * np.sin(40 * xy[:, 0]) * np.cos(30 * xy[:, 1]) + rng.normal(0, 2e-4, n)
    points = np.column_stack([xy, z])
    if outliers:
        points = np.vstack([points, rng.uniform([-0.05, -0.05, 0.02], [0.05, 0.05, 0.06], size=(outliers, 3))])
    return points


@pytest.mark.parametrize("scale, k", [(1.0, 20), (1.0, 1), (30.0, 12), (0.02, 12)])
def test_nearest_neighbours_match_a_kd_tree(scale, k):
    # dense (1.5 mm), sparse (4.5 cm) and very dense (30 um) clouds: the grid adapts its cell
    points = wavy_surface(4000, outliers=40) * scale
    distance, index = cKDTree(points).query(points, k)
    distance, index = distance.reshape(len(points), k), index.reshape(len(points), k)
    got_index, got_distance = nearest_neighbours(points, k)
    np.testing.assert_allclose(got_distance, distance, rtol=0, atol=1e-12 * scale)
    assert np.array_equal(got_index, index)
    assert np.array_equal(got_index[:, 0], np.arange(len(points)))  # each point first: itself


def test_nearest_neighbours_of_some_rows_and_of_duplicates():
    points = wavy_surface(3000)
    points = np.vstack([points, points[:50]])  # 50 exact duplicates: distance 0, ties broken by row
    rows = np.arange(0, len(points), 7)
    index, distance = nearest_neighbours(points, 8, rows=rows)
    full_index, full_distance = nearest_neighbours(points, 8)
    assert index.shape == (len(rows), 8)
    assert np.array_equal(index, full_index[rows]) and np.array_equal(distance, full_distance[rows])
    assert np.array_equal(full_index[:50, 1], np.arange(3000, 3050))  # the duplicate, at distance 0
    assert np.all(full_distance[:50, 1] == 0)
    with pytest.raises(ValueError, match="k must be"):
        nearest_neighbours(points[:5], 6)


def test_statistical_outlier_removal_keeps_what_open3d_keeps():
    points = wavy_surface(6000, seed=1, outliers=120)
    _, distance = nearest_neighbours(points, 20)
    kept = statistical_inliers(distance, 2.0)
    _, expected = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)).remove_statistical_outlier(20, 2.0)
    assert np.array_equal(kept, np.sort(np.asarray(expected)))
    assert np.sum(kept >= 6000) < 10  # the scattered points are the ones removed


def test_normals_match_open3d_and_face_the_camera():
    points = wavy_surface(6000, seed=2)
    camera = np.array([0.02, -0.01, 0.5])
    params = NormalParams()
    normals = estimate_normals(points, camera, params)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=params.radius, max_nn=params.max_nn))
    pcd.orient_normals_towards_camera_location(camera)
    angle = np.arccos(np.clip(np.einsum("ij,ij->i", normals, np.asarray(pcd.normals)), -1, 1))
    assert angle.max() < 1e-6  # rad
    assert np.all(np.einsum("ij,ij->i", normals, camera - points) > 0)
    # a plane's normal is its axis, whatever the tilt; neighbour lists given or found agree
    tilted = np.column_stack([points[:, :2], 0.3 * points[:, 0]])
    index, distance = nearest_neighbours(tilted, 20)
    given = estimate_normals(tilted, camera, params, index, distance)
    found = estimate_normals(tilted, camera, params)
    axis = np.array([-0.3, 0.0, 1.0]) / np.hypot(0.3, 1.0)
    assert np.allclose(given, axis, atol=1e-9) and np.array_equal(given, found)
