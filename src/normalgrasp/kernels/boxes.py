"""Points in oriented boxes (:mod:`normalgrasp.collision`): the hand's checked volumes per candidate."""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit, prange

from .grid import cell_range

OrientedBoxes = namedtuple("OrientedBoxes", ["rotations", "centres", "halves"])
OrientedBoxes.__doc__ = """Boxes per candidate, world frame: ``rotations`` (n, 3, 3) their axes (the gripper2world
rotation), ``centres`` and ``halves`` (n, b, 3) their centres and half extents, m."""


@njit(cache=True, error_model="numpy")
def _count_in_box(points, grid, R, c, h, budget):
    """Points inside the box of centre ``c``, axes ``R``'s columns and half extents ``h``;
    counting stops once past ``budget``. Each column of cells (fixed x and y cell) is walked
    only over the z cells where it can meet the box: the z interval that keeps every box
    coordinate within its half extent, widened by the column's half width."""
    origin, cell, dims, start, order = grid
    lo0, hi0 = 0, -1
    lo1, hi1 = 0, -1
    for d in range(2):
        e = abs(R[d, 0]) * h[0] + abs(R[d, 1]) * h[1] + abs(R[d, 2]) * h[2]
        lo, hi = cell_range(c[d] - e, c[d] + e, grid, d)
        if d == 0:
            lo0, hi0 = lo, hi
        else:
            lo1, hi1 = lo, hi
    total = 0
    for ci in range(lo0, hi0 + 1):
        xc = origin[0] + (ci + 0.5) * cell - c[0]
        for cj in range(lo1, hi1 + 1):
            yc = origin[1] + (cj + 0.5) * cell - c[1]
            z_lo = -np.inf
            z_hi = np.inf
            for d in range(3):  # |R[0, d] x + R[1, d] y + R[2, d] z| <= h[d] over the column
                a = R[0, d] * xc + R[1, d] * yc
                reach = h[d] + 0.5 * cell * (abs(R[0, d]) + abs(R[1, d]))
                r2 = R[2, d]
                if abs(r2) < 1e-12:
                    if abs(a) > reach:
                        z_hi = -np.inf
                    continue
                t0 = (-reach - a) / r2
                t1 = (reach - a) / r2
                z_lo = max(z_lo, min(t0, t1))
                z_hi = min(z_hi, max(t0, t1))
            if z_lo > z_hi:
                continue
            lo2, hi2 = cell_range(c[2] + z_lo, c[2] + z_hi, grid, 2)
            if lo2 > hi2:
                continue
            base = (ci * dims[1] + cj) * dims[2]
            for t in range(start[base + lo2], start[base + hi2 + 1]):
                q = order[t]
                dx = points[q, 0] - c[0]
                dy = points[q, 1] - c[1]
                dz = points[q, 2] - c[2]
                if abs(dx * R[0, 0] + dy * R[1, 0] + dz * R[2, 0]) > h[0]:
                    continue
                if abs(dx * R[0, 1] + dy * R[1, 1] + dz * R[2, 1]) > h[1]:
                    continue
                if abs(dx * R[0, 2] + dy * R[1, 2] + dz * R[2, 2]) > h[2]:
                    continue
                total += 1
                if total > budget:
                    return total
    return total


@njit(parallel=True, cache=True, error_model="numpy")
def count_in_boxes(points, grid, boxes, limit, counts):
    """Count the points (``grid`` : their :class:`~.grid.CellGrid`) inside each candidate's
    :class:`OrientedBoxes` ``boxes``, into ``counts (n,)``; stop counting past ``limit``.
    A box with a non-positive half extent is skipped.
    """
    rotations, centres, halves = boxes
    n = rotations.shape[0]
    for i in prange(n):
        total = 0
        for b in range(centres.shape[1]):
            h = halves[i, b]
            if h[0] <= 0.0 or h[1] <= 0.0 or h[2] <= 0.0 or total > limit:
                continue
            total += _count_in_box(points, grid, rotations[i], centres[i, b], h, limit - total)
        counts[i] = total
