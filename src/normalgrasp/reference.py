"""A straightforward implementation of candidate evaluation, one candidate at a time.

Written for clarity, not speed: every candidate transforms the whole cloud into its gripper
frame. It is the correctness oracle of the compiled path (tests and ``benchmarks/`` compare
the two) and shares no code with the kernels in :mod:`normalgrasp._kernels`.
"""

from __future__ import annotations

import itertools

import numpy as np

from .collision import hand_boxes, plane_clearances
from .contacts import close_one
from .frames import grasps2world_from_axes
from .scoring import grasp_score


def box_corners(centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The 8 corners ``(8, 3)`` of an axis-aligned box in its own frame."""
    signs = np.array(list(itertools.product((-1, 1), repeat=3)), dtype=float)
    return centre + signs * half


def evaluate(points_world, normals_world, samples_world, x, u, v, widths, gripper, contact_params,
             collision_params, plane, rotations: int, pairs=None) -> dict:
    """Evaluate candidates (sample i, rotation j, every width k) for each ``(i, j)`` in ``pairs``
    (default: all). Returns arrays over the candidates that closed on two contacts: ``index``
    (n, 3) = (i, j, k), ``grasps2world``, ``widths``, ``openings``, ``scores``, ``hand_points``
    (points inside the hand) and ``above_plane``; plus ``status`` ``(len(pairs), len(widths))``.
    """
    if pairs is None:
        pairs = [(i, j) for i in range(len(samples_world)) for j in range(rotations)]
    out = {key: [] for key in ("index", "grasps2world", "widths", "openings", "scores", "hand_points", "above_plane")}
    status_all = np.zeros((len(pairs), len(widths)), dtype=np.int8)
    for row, (i, j) in enumerate(pairs):
        theta = 2.0 * np.pi * j / rotations
        y = np.cos(theta) * u[i] + np.sin(theta) * v[i]
        z = -np.sin(theta) * u[i] + np.cos(theta) * v[i]
        previous = None
        for k, w in enumerate(widths):
            status, lo, hi, left, right = close_one(points_world, samples_world[i], x[i], y, z, w, gripper, contact_params)
            if status == 1:
                status_all[row, k] = 1
                continue
            if previous is not None and hi == previous:
                status_all[row, k] = 2
                continue
            previous = hi
            status_all[row, k] = status
            if status != 0:
                continue
            width = hi - lo
            opening = min(width + 2 * contact_params.pregrasp_clearance, gripper.max_opening)
            pose = grasps2world_from_axes(samples_world[i] + 0.5 * (lo + hi) * x[i], x[i], z)[0]
            score = grasp_score(normals_world[left], normals_world[right], x[i])
            centres, halves = hand_boxes(gripper, np.array([width]), np.array([opening]), collision_params)
            bare_centres, bare_halves = hand_boxes(gripper, np.array([width]), np.array([opening]), collision_params,
                                                   margins=False)
            local = (points_world - pose[:3, 3]) @ pose[:3, :3]
            inside = 0  # a point counts once per box it is in (the grown boxes overlap), as in the kernel
            clear = True
            for c, h in zip(centres[0], halves[0]):
                inside += int(np.all(np.abs(local - c) <= h, axis=1).sum())
            for c, h, need in zip(bare_centres[0], bare_halves[0], plane_clearances(collision_params)):
                if plane is not None:
                    corners_world = box_corners(c, h) @ pose[:3, :3].T + pose[:3, 3]
                    clear &= bool(plane.height(corners_world).min() >= need)
            out["index"].append((i, j, k))
            out["grasps2world"].append(pose)
            out["widths"].append(width)
            out["openings"].append(opening)
            out["scores"].append(score)
            out["hand_points"].append(inside)
            out["above_plane"].append(clear)
    result = {key: np.array(val) for key, val in out.items()}
    result["status"] = status_all
    return result
