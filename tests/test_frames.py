"""Frame conventions: quaternion round trips, the GraspNet permutation, transform checks."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from normalgrasp.errors import InputError
from normalgrasp.frames import (check_transform, graspnet_rotation_from_gripper, grasps2world_from_axes,
                                invert_transform, matrix_from_quaternion_wxyz, quaternion_wxyz_from_matrix)


def test_quaternion_round_trip_is_w_first_and_w_positive(rng):
    R = Rotation.random(50, random_state=0).as_matrix()
    q = quaternion_wxyz_from_matrix(R)
    assert np.all(q[:, 0] >= 0) and np.allclose(np.linalg.norm(q, axis=1), 1)
    np.testing.assert_allclose(matrix_from_quaternion_wxyz(q), R, atol=1e-12)
    np.testing.assert_allclose(quaternion_wxyz_from_matrix(np.eye(3)), [1, 0, 0, 0])


def test_grasp_frame_is_right_handed_and_graspnet_permutes_columns():
    pose = grasps2world_from_axes([[0.1, 0.2, 0.3]], [[1.0, 0.0, 0.0]], [[0.0, 0.0, -1.0]])[0]
    R = pose[:3, :3]
    assert np.isclose(np.linalg.det(R), 1) and np.allclose(R[:, 1], np.cross(R[:, 2], R[:, 0]))
    G = graspnet_rotation_from_gripper(R)
    assert np.allclose(G[:, 0], R[:, 2]) and np.allclose(G[:, 1], R[:, 0])  # approach, closing
    assert np.isclose(np.linalg.det(G), 1)


def test_check_transform_names_the_problem():
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", 0.3).as_matrix()
    np.testing.assert_allclose(invert_transform(T) @ T, np.eye(4), atol=1e-12)
    with pytest.raises(InputError, match="4x4"):
        check_transform(np.eye(3), "camera2world")
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(InputError, match="rotation"):
        check_transform(bad, "camera2world")
