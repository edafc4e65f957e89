"""A uniform grid over a cloud: the spatial index the candidate kernels walk.

Points are sorted by cell; ``start[c]:start[c + 1]`` are the rows of ``order`` in cell ``c``.
A dense grid suits the compact clouds left after the table is removed; the cell count is
capped by growing the cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_CELLS = 4_000_000


@dataclass(frozen=True)
class Grid:
    origin: np.ndarray  # (3,) float, world frame, m
    cell: float  # m
    dims: np.ndarray  # (3,) int64
    start: np.ndarray  # (cells + 1,) int64
    order: np.ndarray  # (n,) int64

    def arrays(self) -> tuple:
        """The grid for kernels that read point arrays in cell order (see :meth:`in_cell_order`)."""
        return self.origin, self.cell, self.dims, self.start, np.arange(len(self.order), dtype=np.int64)

    def in_cell_order(self, *arrays):
        """The rows of each array in cell order: kernels then read memory front to back."""
        return tuple(np.ascontiguousarray(a[self.order]) for a in arrays)


def build_grid(points_world: np.ndarray, cell: float) -> Grid:
    """Index ``points_world (n, 3)`` on a grid of ``cell`` metres (grown if it would be too large)."""
    if len(points_world) == 0:
        return Grid(np.zeros(3), cell, np.ones(3, np.int64), np.zeros(2, np.int64), np.zeros(0, np.int64))
    origin = points_world.min(axis=0)
    extent = points_world.max(axis=0) - origin
    while np.prod(np.floor(extent / cell) + 1) > MAX_CELLS:
        cell *= 1.5
    ijk = np.floor((points_world - origin) / cell).astype(np.int64)
    dims = ijk.max(axis=0) + 1
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    order = np.argsort(key, kind="stable").astype(np.int64)
    counts = np.bincount(key, minlength=int(np.prod(dims)))
    start = np.zeros(len(counts) + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    return Grid(origin.astype(float), float(cell), dims.astype(np.int64), start, order)


def voxel_keys(points_world: np.ndarray, size: float) -> np.ndarray:
    """One int64 key per point: its voxel of edge ``size`` (m) on a grid from the points' minimum.
    Keys sort like the voxels' (i, j, k) rows."""
    ijk = np.floor((points_world - points_world.min(axis=0)) / size).astype(np.int64)
    dims = ijk.max(axis=0) + 1
    return (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]


def voxel_means(points_world: np.ndarray, size: float, *values: np.ndarray):
    """Group ``points_world (n, 3)`` by voxel of edge ``size`` (m): returns ``inverse`` (n,), the
    voxel of each point (voxels in key order), ``counts`` (v,), and the per-voxel mean of the
    points and of each of ``values`` (n, k)."""
    inverse, _ = voxel_index(points_world, size)
    counts = np.bincount(inverse)
    means = []
    for array in (points_world, *values):
        total = np.stack([np.bincount(inverse, array[:, d], len(counts)) for d in range(array.shape[1])], axis=1)
        means.append(total / counts[:, None])
    return inverse, counts, *means


def voxel_index(points_world: np.ndarray, size: float):
    """``(inverse, v)``: the voxel of each point, numbered 0 to v - 1 in key order (as
    ``np.unique(voxel_keys(...), return_inverse=True)`` numbers them), and the voxel count.
    A table of the key range when it is at most 8 keys a point (linear time), else a sort."""
    keys = voxel_keys(points_world, size)
    if len(keys) and keys.max() < 8 * len(keys) + 4096:
        occupied = np.zeros(int(keys.max()) + 1, dtype=bool)
        occupied[keys] = True
        rank = np.cumsum(occupied) - 1
        return rank[keys], int(rank[-1]) + 1
    unique, inverse = np.unique(keys, return_inverse=True)
    return inverse.ravel(), len(unique)


def thinned(values: np.ndarray, at_most: int = 50_000) -> np.ndarray:
    """Every k-th row, at most ``at_most``: enough for a median or a percentile, and faster."""
    return values[:: max(1, -(-len(values) // at_most))]
