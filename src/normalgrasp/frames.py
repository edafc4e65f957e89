"""Transforms and the grasp-frame convention, written down once.

Naming follows pytransform3d: ``A2B`` maps coordinates in frame A to frame B, so
``points_world = transform_points(camera2world, points_camera)``. Batches are plural
(``grasps2world`` has shape ``(n, 4, 4)``). Quaternions are always ``(w, x, y, z)``.

The gripper (grasp) frame of normalgrasp
----------------------------------------
* origin: the grasp centre, midway between the two contact surfaces on the closing
  axis, at the centre of the finger pads;
* x: the closing axis, from the left finger (the one placed at the sampled surface
  point) to the right finger;
* z: the approach axis, from the palm towards the fingertips (the direction the hand
  moves to reach the grasp);
* y = z cross x, so that (x, y, z) is right-handed.

A rotation matrix ``R`` of a grasp therefore has the columns ``[closing, y, approach]``.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError


def as_floats(value, name: str) -> np.ndarray:
    """``value`` as a float array, or an InputError naming ``name`` when it does not hold numbers
    (strings, objects, lists of unequal length)."""
    try:
        array = np.asarray(value)
    except ValueError:  # lists of unequal length
        array = None
    if array is None or array.dtype.kind not in "biuf":
        got = f"an array of {array.dtype}" if isinstance(value, np.ndarray) else repr(value)[:60]
        raise InputError(f"{name} must hold numbers, got {got}")
    return array.astype(float)


def check_transform(A2B, name: str = "transform") -> np.ndarray:
    """Return ``A2B`` as a (4, 4) float array, or raise InputError naming what is wrong."""
    T = as_floats(A2B, name)
    if T.shape != (4, 4):
        raise InputError(f"{name} must be a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise InputError(f"{name} contains NaN or inf")
    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-6):
        raise InputError(f"{name} must have last row [0 0 0 1], got {T[3].tolist()}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise InputError(f"{name} rotation part is not a proper rotation (R R^T != I or det < 0)")
    return T


def transform_points(A2B: np.ndarray, points_A: np.ndarray) -> np.ndarray:
    """Map ``points_A : (n, 3)`` into frame B with the (4, 4) transform ``A2B``."""
    return points_A @ A2B[:3, :3].T + A2B[:3, 3]


def rotate_vectors(A2B: np.ndarray, vectors_A: np.ndarray) -> np.ndarray:
    """Rotate direction vectors ``(n, 3)`` from frame A into frame B (no translation)."""
    return vectors_A @ A2B[:3, :3].T


def invert_transform(A2B: np.ndarray) -> np.ndarray:
    """Return ``B2A`` for a rigid transform ``A2B``."""
    B2A = np.eye(4)
    B2A[:3, :3] = A2B[:3, :3].T
    B2A[:3, 3] = -A2B[:3, :3].T @ A2B[:3, 3]
    return B2A


def perpendicular_basis(axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``u, v`` per unit axis ``(n, 3)`` with ``(axis, u, v)`` right-handed.

    Deterministic: ``u`` is built from the world axis least aligned with ``axis``.
    """
    axes = np.atleast_2d(axes)
    helper = np.zeros_like(axes)
    helper[np.arange(len(axes)), np.argmin(np.abs(axes), axis=1)] = 1.0
    u = np.cross(axes, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(axes, u)
    return u, v


def grasps2world_from_axes(centres_world, closing_world, approach_world) -> np.ndarray:
    """Stack (n, 4, 4) poses from grasp centres, closing (x) and approach (z) axes."""
    closing = np.atleast_2d(closing_world)
    approach = np.atleast_2d(approach_world)
    poses = np.zeros((len(closing), 4, 4))
    poses[:, :3, 0] = closing
    poses[:, :3, 1] = np.cross(approach, closing)
    poses[:, :3, 2] = approach
    poses[:, :3, 3] = np.atleast_2d(centres_world)
    poses[:, 3, 3] = 1.0
    return poses


def quaternion_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) ``(w, x, y, z)`` with ``w >= 0`` from rotation matrices ``(..., 3, 3)``."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, dtype=float)
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()  # scipy: (x, y, z, w)
    q = np.concatenate([q[:, 3:], q[:, :3]], axis=1)
    q[q[:, 0] < 0] *= -1
    return q.reshape(R.shape[:-2] + (4,))


def matrix_from_quaternion_wxyz(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from quaternions ``(w, x, y, z)``."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(q, dtype=float)
    flat = q.reshape(-1, 4)
    R = Rotation.from_quat(np.concatenate([flat[:, 1:], flat[:, :1]], axis=1)).as_matrix()
    return R.reshape(q.shape[:-1] + (3, 3))


def graspnet_rotation_from_gripper(R_gripper2world: np.ndarray) -> np.ndarray:
    """GraspNet-1Billion rotation (columns approach, closing, x cross y) from ours.

    Ours has columns ``[closing, y, approach]``; GraspNet's ``[approach, closing, approach x closing]``,
    and approach x closing = y for a right-handed frame, so this is a column permutation.
    """
    R = np.asarray(R_gripper2world)
    return R[..., [2, 0, 1]]


def rotation_matrices(rotvecs: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(k, 3, 3)`` of rotation vectors ``(k, 3)`` (Rodrigues)."""
    angle = np.linalg.norm(rotvecs, axis=1)
    axis = rotvecs / np.where(angle > 0, angle, 1.0)[:, None]
    K = np.zeros((len(rotvecs), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    K -= K.transpose(0, 2, 1)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)
