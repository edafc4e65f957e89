"""Grid helpers the kernels share: the grid as a record, the cells a coordinate interval covers,
the bounds of a cloud.

A kernel of another module that inlines :func:`cell_range` keeps its own cached copy: numba's
cache checks only the file a kernel is defined in, so after a change here clear the caches (see
:mod:`normalgrasp.kernels`)."""

from __future__ import annotations

import math
from collections import namedtuple

from numba import njit

CellGrid = namedtuple("CellGrid", ["origin", "cell", "dims", "start", "order"])
CellGrid.__doc__ = """A uniform grid as the kernels take it (:meth:`normalgrasp.spatial.Grid.arrays`):
``origin`` (3,) float, its lowest corner (m); ``cell`` float, the cell's edge (m); ``dims`` (3,) int64
cells per axis; the points of cell ``c`` (key ``(i dims[1] + j) dims[2] + k``) are the rows
``order[start[c]:start[c + 1]]`` of the points array the kernel reads."""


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
def cell_range(lo, hi, grid, d):
    """Cells ``[a, b]`` of axis ``d`` overlapping ``[lo, hi]``, clipped to the :class:`CellGrid` (a > b: none)."""
    a = int(math.floor((lo - grid.origin[d]) / grid.cell))
    b = int(math.floor((hi - grid.origin[d]) / grid.cell))
    return max(a, 0), min(b, grid.dims[d] - 1)
