"""Stage 7, the grasp score of thesis section 3.3.4 (eqs. 3.2-3.5).

For a point p touched by a pad with outward surface normal ``n_p`` and the pad's normal
``n_g`` (pointing from the pad towards the grasp centre, so opposite to a matching surface),
the matching error is ``eps = n_p + n_g`` and the point's similarity is the Gaussian density
ratio ``S = phi(eps; 0, I) / phi(0; 0, I) = exp(-|eps|^2 / 2)``: 1 for a perfect match, exp(-2)
~ 0.135 for a surface facing the wrong way. The candidate's score is the mean of S over each
pad's contact points, averaged over the two pads (each pad weighs the same, however many points
it touches: a pad resting on three stray points cannot hide behind a well-matched one). In the gripper frame the left pad's normal is +x and the right
pad's -x (thesis: the normal is the difference of the two finger boxes' centres).

The compiled detector uses the closed form ``exp(-(1 + n_p . n_g))`` for unit vectors
(:func:`normalgrasp.kernels.closing.point_score`); the functions here evaluate the formula as the
thesis writes it and serve the reference implementation and the tests.
"""

from __future__ import annotations

import numpy as np


def gaussian_density(x: np.ndarray, mean: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Eq. 3.3: the multivariate normal density of rows ``x (n, d)``."""
    d = x.shape[-1]
    diff = x - mean
    inv = np.linalg.inv(covariance)
    norm = 1.0 / np.sqrt((2 * np.pi) ** d * np.linalg.det(covariance))
    return norm * np.exp(-0.5 * np.einsum("ni,ij,nj->n", diff, inv, diff))


def similarity(normals_world: np.ndarray, finger_normal_world: np.ndarray) -> np.ndarray:
    """Eq. 3.2 with eq. 3.4: ``phi(n_p + n_g) / max phi`` per point, for ``normals_world (n, 3)``."""
    eps = np.asarray(normals_world, dtype=float) + np.asarray(finger_normal_world, dtype=float)
    zero, identity = np.zeros(3), np.eye(3)
    return gaussian_density(eps, zero, identity) / gaussian_density(zero[None], zero, identity)[0]


def grasp_score(left_normals_world: np.ndarray, right_normals_world: np.ndarray, closing_world: np.ndarray) -> float:
    """Mean similarity of each pad's contact points, averaged over the two pads; the left pad's
    normal is +closing, the right pad's -closing."""
    left = similarity(left_normals_world, closing_world).mean()
    right = similarity(right_normals_world, -closing_world).mean()
    return float(0.5 * (left + right))
