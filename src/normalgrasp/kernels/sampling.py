"""Sampling kernels: farthest-point and Poisson-disk samples, sums over balls (:mod:`normalgrasp.sampling`,
:mod:`normalgrasp.completion`)."""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .grid import cell_range


@njit(cache=True)
def farthest_point_indices(points, k, first):
    """Exact farthest-point sampling: ``k`` row indices of ``points (n, 3)``, starting at ``first``."""
    n = points.shape[0]
    out = np.empty(k, dtype=np.int64)
    dist = np.full(n, np.inf)
    current = first
    for i in range(k):
        out[i] = current
        px, py, pz = points[current, 0], points[current, 1], points[current, 2]
        best, best_d = 0, -1.0
        for j in range(n):
            dx, dy, dz = points[j, 0] - px, points[j, 1] - py, points[j, 2] - pz
            d = dx * dx + dy * dy + dz * dz
            if d < dist[j]:
                dist[j] = d
            if dist[j] > best_d:
                best_d = dist[j]
                best = j
        current = best
    return out


@njit(cache=True, error_model="numpy")
def poisson_disk_indices(points, grid, visit, radius):
    """Greedy Poisson-disk samples: visiting rows of ``points (n, 3)`` in the order ``visit``,
    keep each that lies farther than ``radius`` from every kept one. The kept rows are at least
    ``radius`` apart and, the set being maximal, every point lies within ``radius`` of one. The
    :class:`~.grid.CellGrid` of ``points`` (cell >= radius; ``order`` rows of ``points``) only
    speeds up the search."""
    dims, start, order = grid.dims, grid.start, grid.order
    n = points.shape[0]
    kept = np.zeros(n, dtype=np.bool_)
    r2 = radius * radius
    for v in range(visit.shape[0]):
        q = visit[v]
        ok = True
        lo0, hi0 = cell_range(points[q, 0] - radius, points[q, 0] + radius, grid, 0)
        lo1, hi1 = cell_range(points[q, 1] - radius, points[q, 1] + radius, grid, 1)
        lo2, hi2 = cell_range(points[q, 2] - radius, points[q, 2] + radius, grid, 2)
        for ci in range(lo0, hi0 + 1):
            for cj in range(lo1, hi1 + 1):
                base = (ci * dims[1] + cj) * dims[2]
                for t in range(start[base + lo2], start[base + hi2 + 1]):
                    w = order[t]
                    if kept[w]:
                        dx = points[w, 0] - points[q, 0]
                        dy = points[w, 1] - points[q, 1]
                        dz = points[w, 2] - points[q, 2]
                        if dx * dx + dy * dy + dz * dz <= r2:
                            ok = False
                            break
                if not ok:
                    break
            if not ok:
                break
        kept[q] = ok
    return np.flatnonzero(kept)


@njit(parallel=True, cache=True, error_model="numpy")
def sum_in_balls(points, values, grid, centres, radius, sums):
    """``sums[i]`` = the sum of ``values`` (n, 3) over the points within ``radius`` of ``centres[i]``
    (``grid`` : the :class:`~.grid.CellGrid` of ``points``)."""
    dims, start, order = grid.dims, grid.start, grid.order
    r2 = radius * radius
    for i in prange(centres.shape[0]):
        c = centres[i]
        lo0, hi0 = cell_range(c[0] - radius, c[0] + radius, grid, 0)
        lo1, hi1 = cell_range(c[1] - radius, c[1] + radius, grid, 1)
        lo2, hi2 = cell_range(c[2] - radius, c[2] + radius, grid, 2)
        sx = sy = sz = 0.0
        if lo2 <= hi2:
            for ci in range(lo0, hi0 + 1):
                for cj in range(lo1, hi1 + 1):
                    base = (ci * dims[1] + cj) * dims[2]
                    for t in range(start[base + lo2], start[base + hi2 + 1]):
                        q = order[t]
                        dx = points[q, 0] - c[0]
                        dy = points[q, 1] - c[1]
                        dz = points[q, 2] - c[2]
                        if dx * dx + dy * dy + dz * dz <= r2:
                            sx += values[q, 0]
                            sy += values[q, 1]
                            sz += values[q, 2]
        sums[i, 0] = sx
        sums[i, 1] = sy
        sums[i, 2] = sz
