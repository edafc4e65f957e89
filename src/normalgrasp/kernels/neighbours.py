"""Exact k nearest neighbours on a grid of occupied cells (:func:`normalgrasp.spatial.nearest_neighbours`)."""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit, prange

OccupiedCells = namedtuple("OccupiedCells", ["ijk", "keys", "start", "dims", "cell"])
OccupiedCells.__doc__ = """The occupied cells of a grid over cell-sorted points, in key order: ``ijk`` (c, 3) int64,
sorted ``keys`` (c,) int64 (``(i dims[1] + j) dims[2] + k``), the points of cell ``c`` at places
``start[c]:start[c + 1]`` (c + 1,), ``dims`` (3,) int64 cells per axis, ``cell`` the edge (m)."""
Neighbours = namedtuple("Neighbours", ["index", "d2"])
Neighbours.__doc__ = """The output of the neighbour kernels: per wanted point, ``index`` (m, k) int64 its k nearest
points' rows in the caller's array and ``d2`` (m, k) float their squared distances, ascending by (d2, row)."""


KNN_BUCKETS = 64  # squared-distance buckets of the neighbour selection


@njit(cache=True, inline="always")
def _before(d_a, i_a, d_b, i_b):
    """Order of neighbours: by squared distance, then by row (so ties are broken the same way
    whatever order the cells are visited in)."""
    return d_a < d_b or (d_a == d_b and i_a < i_b)


@njit(cache=True, inline="always")
def _find_key(keys, key):
    """Row of ``key`` in the sorted ``keys``, or -1."""
    lo, hi = 0, keys.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    if lo < keys.shape[0] and keys[lo] == key:
        return lo
    return -1


@njit(parallel=True, cache=True, error_model="numpy")
def nearest_in_cells(points, rows, cells, k, slot, out):
    """The ``k`` nearest points (the point itself included) of each wanted point, among the
    points within ``cell`` of it: a 3 x 3 x 3 block of cells holds all of those.

    points (n, 3) : sorted by cell; rows (n,) : their rows in the caller's array; cells : their
    :class:`OccupiedCells`; out : :class:`Neighbours`.
    slot (n,) : by caller row, the output row of each wanted point, -1 for the others. Writes
    ``out.index[slot]`` (caller rows) and ``out.d2[slot]`` ascending by (d2, row); a point
    with fewer than ``k`` points within ``cell`` gets ``out.index[slot, 0] = -1``.

    Selection without sorting every candidate: the squared distances in [0, cell^2] are
    counted in KNN_BUCKETS buckets; the buckets below the one holding the k-th are taken
    whole, and only that bucket's few points are compared.
    """
    cell_ijk, cell_keys, cell_start, dims, cell = cells
    out_index, out_d2 = out
    n_cells = cell_keys.shape[0]
    chunks = min(n_cells, 256)
    r2 = cell * cell
    scale = KNN_BUCKETS / r2
    for ch in prange(chunks):
        capacity = 1
        for c in range(ch * n_cells // chunks, (ch + 1) * n_cells // chunks):
            for p in range(cell_start[c], cell_start[c + 1]):
                if slot[rows[p]] >= 0:
                    capacity = max(capacity, _block_size(cell_ijk[c], 1, cells))
                    break
        cx = np.empty(capacity)
        cy = np.empty(capacity)
        cz = np.empty(capacity)
        crow = np.empty(capacity, dtype=np.int64)
        d2 = np.empty(capacity)
        close = np.empty(capacity, dtype=np.int64)
        bucket = np.empty(capacity, dtype=np.int64)
        edge_d2 = np.empty(capacity)
        edge_row = np.empty(capacity, dtype=np.int64)
        count = np.zeros(KNN_BUCKETS, dtype=np.int64)
        for c in range(ch * n_cells // chunks, (ch + 1) * n_cells // chunks):
            a, b = cell_start[c], cell_start[c + 1]
            todo = False
            for p in range(a, b):
                if slot[rows[p]] >= 0:
                    todo = True
                    break
            if not todo:
                continue
            m = 0
            for i in range(max(cell_ijk[c, 0] - 1, 0), min(cell_ijk[c, 0] + 2, dims[0])):
                for j in range(max(cell_ijk[c, 1] - 1, 0), min(cell_ijk[c, 1] + 2, dims[1])):
                    for kk in range(max(cell_ijk[c, 2] - 1, 0), min(cell_ijk[c, 2] + 2, dims[2])):
                        f = _find_key(cell_keys, (i * dims[1] + j) * dims[2] + kk)
                        if f < 0:
                            continue
                        for q in range(cell_start[f], cell_start[f + 1]):
                            cx[m] = points[q, 0]
                            cy[m] = points[q, 1]
                            cz[m] = points[q, 2]
                            crow[m] = rows[q]
                            m += 1
            last = r2  # the k-th squared distance of the cell's previous point
            for p in range(a, b):
                row = slot[rows[p]]
                if row < 0:
                    continue
                px, py, pz = points[p, 0], points[p, 1], points[p, 2]
                for t in range(m):
                    dx, dy, dz = cx[t] - px, cy[t] - py, cz[t] - pz
                    d2[t] = dx * dx + dy * dy + dz * dz
                # fast path: neighbours in a cell are about as far as the previous point's; if at
                # least k candidates lie within 1.5 times its k-th squared distance, the k nearest
                # are among them (the bound is kept within the guaranteed radius)
                guess = min(r2, 1.5 * last)
                few = 0
                for t in range(m):
                    close[few] = t
                    few += d2[t] <= guess
                if k <= few <= 3 * k:
                    n_edge = 0
                    for s in range(few):  # insertion into a sorted list of at most k
                        t = close[s]
                        dt, rt = d2[t], crow[t]
                        if n_edge == k and not _before(dt, rt, edge_d2[k - 1], edge_row[k - 1]):
                            continue
                        u = min(n_edge, k - 1)
                        while u > 0 and _before(dt, rt, edge_d2[u - 1], edge_row[u - 1]):
                            edge_d2[u] = edge_d2[u - 1]
                            edge_row[u] = edge_row[u - 1]
                            u -= 1
                        edge_d2[u] = dt
                        edge_row[u] = rt
                        n_edge = min(n_edge + 1, k)
                    for s in range(k):
                        out_index[row, s] = edge_row[s]
                        out_d2[row, s] = edge_d2[s]
                    last = edge_d2[k - 1]
                    continue
                near = 0
                for t in range(m):  # the candidates within the radius, without branches
                    close[near] = t
                    near += d2[t] <= r2
                if near < k:
                    out_index[row, 0] = -1
                    continue
                count[:] = 0
                for s in range(near):
                    bk = min(int(d2[close[s]] * scale), KNN_BUCKETS - 1)
                    bucket[s] = bk
                    count[bk] += 1
                below, edge = 0, 0
                while below + count[edge] < k:
                    below += count[edge]
                    edge += 1
                taken, n_edge = 0, 0
                for s in range(near):
                    t = close[s]
                    if bucket[s] < edge:
                        out_index[row, taken] = crow[t]
                        out_d2[row, taken] = d2[t]
                        taken += 1
                    elif bucket[s] == edge:
                        edge_d2[n_edge] = d2[t]
                        edge_row[n_edge] = crow[t]
                        n_edge += 1
                for s in range(k - taken):  # the rest from the edge bucket, nearest first
                    best = s
                    for t in range(s + 1, n_edge):
                        if _before(edge_d2[t], edge_row[t], edge_d2[best], edge_row[best]):
                            best = t
                    bd, br = edge_d2[best], edge_row[best]
                    edge_d2[best], edge_row[best] = edge_d2[s], edge_row[s]
                    out_index[row, taken + s] = br
                    out_d2[row, taken + s] = bd
                for s in range(1, taken):  # sort the whole buckets' points (the edge ones are larger)
                    bd, br = out_d2[row, s], out_index[row, s]
                    t = s - 1
                    while t >= 0 and _before(bd, br, out_d2[row, t], out_index[row, t]):
                        out_d2[row, t + 1] = out_d2[row, t]
                        out_index[row, t + 1] = out_index[row, t]
                        t -= 1
                    out_d2[row, t + 1] = bd
                    out_index[row, t + 1] = br
                last = out_d2[row, k - 1]


@njit(cache=True)
def _block_size(ijk, ring, cells):
    """Points in the :class:`OccupiedCells` at most ``ring`` cells from cell ``ijk`` (a (2 ring + 1)^3 block)."""
    cell_keys, cell_start, dims = cells.keys, cells.start, cells.dims
    total = 0
    for i in range(max(ijk[0] - ring, 0), min(ijk[0] + ring + 1, dims[0])):
        for j in range(max(ijk[1] - ring, 0), min(ijk[1] + ring + 1, dims[1])):
            for kk in range(max(ijk[2] - ring, 0), min(ijk[2] + ring + 1, dims[2])):
                f = _find_key(cell_keys, (i * dims[1] + j) * dims[2] + kk)
                if f >= 0:
                    total += cell_start[f + 1] - cell_start[f]
    return total


@njit(parallel=True, cache=True, error_model="numpy")
def nearest_beyond(points, rows, position, cells, k, todo, slot, out):
    """The k nearest points of the rows ``todo`` that :func:`nearest_in_cells` left unsettled
    (same arguments; ``position[row]`` is the row's place in the cell-sorted ``points``): blocks of 5^3, 7^3, ... cells around the
    point until k points lie within the block's guaranteed radius, or the block covers the grid."""
    cell_ijk, cell_keys, cell_start, dims, cell = cells
    out_index, out_d2 = out
    widest = max(dims[0], dims[1], dims[2])
    for t in prange(todo.shape[0]):
        row = slot[todo[t]]
        p = position[todo[t]]
        ijk = cell_ijk[_cell_of(cell_start, p)]
        px, py, pz = points[p, 0], points[p, 1], points[p, 2]
        ring = 2
        while True:
            whole = ring >= widest
            m = _block_size(ijk, ring, cells)
            d2 = np.empty(m)
            crow = np.empty(m, dtype=np.int64)
            m = 0
            for i in range(max(ijk[0] - ring, 0), min(ijk[0] + ring + 1, dims[0])):
                for j in range(max(ijk[1] - ring, 0), min(ijk[1] + ring + 1, dims[1])):
                    for kk in range(max(ijk[2] - ring, 0), min(ijk[2] + ring + 1, dims[2])):
                        f = _find_key(cell_keys, (i * dims[1] + j) * dims[2] + kk)
                        if f < 0:
                            continue
                        for q in range(cell_start[f], cell_start[f + 1]):
                            dx, dy, dz = points[q, 0] - px, points[q, 1] - py, points[q, 2] - pz
                            d2[m] = dx * dx + dy * dy + dz * dz
                            crow[m] = rows[q]
                            m += 1
            r2 = (ring * cell) ** 2
            inside = 0
            for s in range(m):
                inside += d2[s] <= r2
            if inside >= k or whole:
                for s in range(k):  # selection of the k nearest by (d2, row)
                    best = s
                    for u in range(s + 1, m):
                        if _before(d2[u], crow[u], d2[best], crow[best]):
                            best = u
                    bd, br = d2[best], crow[best]
                    d2[best], crow[best] = d2[s], crow[s]
                    d2[s], crow[s] = bd, br
                    out_index[row, s] = br
                    out_d2[row, s] = bd
                break
            ring = min(2 * ring, widest)


@njit(cache=True, inline="always")
def _cell_of(cell_start, p):
    """The occupied cell holding place ``p`` of the cell-sorted points: the last cell starting at
    or before ``p``."""
    lo, hi = 0, cell_start.shape[0] - 1
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if cell_start[mid] <= p:
            lo = mid
        else:
            hi = mid
    return lo
