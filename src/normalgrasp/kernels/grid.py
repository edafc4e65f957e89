"""Grid helpers the kernels share: the cells a coordinate interval covers, the bounds of a cloud.

A kernel of another module that inlines :func:`cell_range` keeps its own cached copy: numba's
cache checks only the file a kernel is defined in, so after a change here touch the callers
(``kernels/boxes.py``, ``closing.py``, ``sampling.py``) or clear their ``__pycache__``."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def bounds(points):
    """``(lo (3,), hi (3,))``: the per-axis minimum and maximum of ``points (n, 3)``, n >= 1, in
    one pass (numpy's ``min(axis=0)`` and ``max(axis=0)`` walk the array once each, strided)."""
    lo = points[0].copy()
    hi = points[0].copy()
    for i in range(1, points.shape[0]):
        for d in range(3):
            v = points[i, d]
            if v < lo[d]:
                lo[d] = v
            if v > hi[d]:
                hi[d] = v
    return lo, hi


@njit(cache=True, inline="always")
def cell_range(lo, hi, origin, cell, dims, d):
    """Cells ``[a, b]`` of axis ``d`` overlapping ``[lo, hi]``, clipped to the grid (a > b: none)."""
    a = int(math.floor((lo - origin[d]) / cell))
    b = int(math.floor((hi - origin[d]) / cell))
    return max(a, 0), min(b, dims[d] - 1)
