"""The closing kernel (:mod:`normalgrasp.contacts`): every candidate's contacts and score in one pass.

Its arguments are small records (named tuples, which numba compiles as structs):
:class:`CloudInCells`, the grid's :class:`~.grid.CellGrid`, the same for the cloud's thinned copy
(:func:`first_in_voxels`), :class:`CandidateFrames`, :class:`ClosingRule`, and the output arrays
:class:`Closings`.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from .grid import cell_range

CloudInCells = namedtuple("CloudInCells", ["points", "normals", "guessed"])
CloudInCells.__doc__ = """The surface in the grid's cell order: ``points``, ``normals`` (n, 3) float (world, m),
``guessed`` (n,) uint8, 1 for a point guessed by completion."""
CandidateFrames = namedtuple("CandidateFrames", ["samples", "closing", "u", "v", "rotations", "widths"])
CandidateFrames.__doc__ = """The candidates: ``samples``, ``closing``, ``u``, ``v`` (s, 3) float, each sample's
point (where the left pad touches), closing axis and footprint basis; ``rotations`` int, turns of the
footprint about the closing axis; ``widths`` (w,) float ascending, the nominal openings, m."""
ClosingRule = namedtuple("ClosingRule", ["half_y", "half_z", "margin", "depth", "min_width", "max_width", "min_points",
                                         "dense"])
ClosingRule.__doc__ = """The pads and the contact rules, m: ``half_y``, ``half_z`` half the pad's face (across the
finger, along the approach); points from ``-margin`` along the closing axis count; a pad touches the points
within ``depth`` of its first one; the contacts must be ``min_width`` to ``max_width`` apart, with at least
``min_points`` points under each pad. A sample is closed on the thinned copy of the cloud when the cells
around its closing segment hold more than ``dense`` points per point of the copy."""
Closings = namedtuple("Closings", ["status", "s_min", "s_max", "score", "n_left", "n_right", "n_guessed", "thinned"])
Closings.__doc__ = """Per candidate (sample, rotation, width), arrays of shape (s, rotations, w): ``status`` int8
(0 grasp, else why not, :data:`normalgrasp.contacts.STATUS`), the left and right contacts' ``s_min``, ``s_max``
(m along the closing axis from the sample), ``score`` (thesis eq. 3.2-3.5), the points under each pad
``n_left``, ``n_right`` and the guessed ones among both, ``n_guessed`` (int32); per sample, ``thinned`` (s,)
uint8, 1 where the sample was closed on the thinned copy of the cloud."""
TubePoints = namedtuple("TubePoints", ["s", "a", "b", "normal_x", "guessed"])
TubePoints.__doc__ = """Work arrays, one entry per point near a sample's closing segment: ``s`` along the closing
axis from the sample, ``a``, ``b`` along the footprint axes u, v (m), ``normal_x`` its normal's component along
the closing axis, ``guessed`` 1.0 for a guessed point."""
ClosingWork = namedtuple("ClosingWork", ["tube", "by_s", "rows", "bins", "in_footprint", "left_score", "right_score"])
ClosingWork.__doc__ = """The work arrays of one chunk of samples: the points near the segment as gathered
(``tube``, with their ``rows`` in the cloud) and sorted by s (``by_s``, with the ``bins`` of the counting
sort); per sorted point, ``in_footprint`` (1.0 inside the turned footprint, else 0.0) and its score under
the left and the right pad."""

N_BINS = 4096
E_MINUS_2 = math.exp(-2.0)  # point_score(c) * point_score(-c)
FACING = math.exp(-0.5)  # point_score of a face turned 60 degrees from its pad: contacts closer than two
# contact depths pinch a wall only where each pad's points are, on average, turned towards it this much


@njit(cache=True, inline="always")
def point_score(normal_dot_finger):
    """Thesis eq. 3.2-3.5 for unit normals: phi(n + n_g) / phi(0) = exp(-|n + n_g|^2 / 2)
    = exp(-(1 + n . n_g))."""
    return math.exp(-(1.0 + normal_dot_finger))


@njit(cache=True, inline="always")
def _near_segment(ci, cj, ck, grid, p, x, margin, seg, reach2):
    """Is the centre of cell (ci, cj, ck) of ``grid`` within sqrt(reach2) of the segment p + s x, s in [-margin, seg - margin]?"""
    origin, cell = grid.origin, grid.cell
    dx = origin[0] + (ci + 0.5) * cell - p[0]
    dy = origin[1] + (cj + 0.5) * cell - p[1]
    dz = origin[2] + (ck + 0.5) * cell - p[2]
    s = dx * x[0] + dy * x[1] + dz * x[2]
    s = min(max(s, -margin), seg - margin)
    ex, ey, ez = dx - s * x[0], dy - s * x[1], dz - s * x[2]
    return ex * ex + ey * ey + ez * ez <= reach2


@njit(cache=True, error_model="numpy")
def first_in_voxels(points, grid, per_cell):
    """``keep`` (n,) bool: the first point, in row order, of every voxel, the voxels being the cells
    of ``grid`` (a :class:`~.grid.CellGrid` whose ``order`` is the identity: ``points`` (n, 3) are in
    its cell order) cut ``per_cell`` times along each axis. Within a cell the points keep their
    order in the cloud, so a voxel holding a seen point keeps a seen one (guessed points come last)."""
    origin, cell, dims, start = grid.origin, grid.cell, grid.dims, grid.start
    keep = np.zeros(points.shape[0], dtype=np.bool_)
    voxel = cell / per_cell
    stamp = np.full(per_cell * per_cell * per_cell, -1, dtype=np.int64)  # the last cell that used each voxel
    for key in range(start.shape[0] - 1):
        if start[key + 1] == start[key]:
            continue
        ck = key % dims[2]
        cj = (key // dims[2]) % dims[1]
        ci = key // (dims[1] * dims[2])
        lo0 = origin[0] + ci * cell
        lo1 = origin[1] + cj * cell
        lo2 = origin[2] + ck * cell
        for t in range(start[key], start[key + 1]):
            a = min(max(int((points[t, 0] - lo0) / voxel), 0), per_cell - 1)
            b = min(max(int((points[t, 1] - lo1) / voxel), 0), per_cell - 1)
            c = min(max(int((points[t, 2] - lo2) / voxel), 0), per_cell - 1)
            v = (a * per_cell + b) * per_cell + c
            if stamp[v] != key:
                stamp[v] = key
                keep[t] = True
    return keep


@njit(cache=True, error_model="numpy")
def _tube_cell_bound(p, x, s_lo, s_hi, r, grid):
    """An upper bound on the cells :func:`_tube_cells` can return (those of the tube's box)."""
    reach = r + 0.8661 * grid.cell
    count = 1
    for d in range(3):
        a = p[d] - s_lo * x[d]
        b = p[d] + s_hi * x[d]
        lo, hi = cell_range(min(a, b) - reach, max(a, b) + reach, grid, d)
        count *= max(hi - lo + 1, 0)
    return count


@njit(cache=True, error_model="numpy")
def _tube_cells(p, x, s_lo, s_hi, r, grid, keys):
    """Fill ``keys`` with the non-empty cells of ``grid`` that may hold points within ``r`` of the
    segment ``p + s x``, ``s`` in ``[-s_lo, s_hi]``; returns how many. The cells are walked slab by
    slab along the segment's dominant axis, each slab only over the segment's cross-section there."""
    origin, cell, dims, start = grid.origin, grid.cell, grid.dims, grid.start
    reach = r + 0.8661 * cell  # a cell's centre within this of the segment may hold such a point
    reach2 = reach * reach
    d0 = 0
    for d in range(1, 3):
        if abs(x[d]) > abs(x[d0]):
            d0 = d
    d1 = (d0 + 1) % 3
    d2 = (d0 + 2) % 3
    a = np.empty(3)
    delta = np.empty(3)
    for d in range(3):
        a[d] = p[d] - s_lo * x[d]
        delta[d] = (s_hi + s_lo) * x[d]
    lo0, hi0 = cell_range(min(a[d0], a[d0] + delta[d0]) - reach, max(a[d0], a[d0] + delta[d0]) + reach, grid, d0)
    n = 0
    seg = s_hi + s_lo
    for c0 in range(lo0, hi0 + 1):
        slab_lo = origin[d0] + c0 * cell - reach
        slab_hi = origin[d0] + (c0 + 1) * cell + reach
        t0 = (slab_lo - a[d0]) / delta[d0]
        t1 = (slab_hi - a[d0]) / delta[d0]
        if t0 > t1:
            t0, t1 = t1, t0
        t0 = max(t0, 0.0)
        t1 = min(t1, 1.0)
        if t0 > t1:
            continue
        lo1, hi1 = cell_range(min(a[d1] + t0 * delta[d1], a[d1] + t1 * delta[d1]) - reach,
                              max(a[d1] + t0 * delta[d1], a[d1] + t1 * delta[d1]) + reach, grid, d1)
        lo2, hi2 = cell_range(min(a[d2] + t0 * delta[d2], a[d2] + t1 * delta[d2]) - reach,
                              max(a[d2] + t0 * delta[d2], a[d2] + t1 * delta[d2]) + reach, grid, d2)
        ijk = np.empty(3, dtype=np.int64)
        ijk[d0] = c0
        for c1 in range(lo1, hi1 + 1):
            ijk[d1] = c1
            for c2 in range(lo2, hi2 + 1):
                ijk[d2] = c2
                key = (ijk[0] * dims[1] + ijk[1]) * dims[2] + ijk[2]
                if start[key + 1] == start[key]:
                    continue
                if _near_segment(ijk[0], ijk[1], ijk[2], grid, p, x, s_lo, seg, reach2):
                    keys[n] = key
                    n += 1
    return n


@njit(cache=True, inline="always")
def _points_in(keys, n_keys, start):
    """How many points the cells ``keys[:n_keys]`` hold (``start`` of a :class:`~.grid.CellGrid`)."""
    total = 0
    for kc in range(n_keys):
        total += start[keys[kc] + 1] - start[keys[kc]]
    return total


@njit(cache=True, error_model="numpy")
def _gather_sorted(p, x, u, v, cloud, grid, margin, w_max, r, keys, n_keys, work, count):
    """The points of ``cloud`` in the cells ``keys[:n_keys]`` (:func:`_tube_cells`) within ``r`` of
    the closing segment of sample ``p``, sorted by ``s`` (along x): written to ``work.by_s``;
    returns how many, or -(needed) when the work arrays are too small.

    A counting sort on ``N_BINS`` bins along the segment, then an insertion sort that only moves
    points within a bin (a few, 25 um wide): several times faster than ``np.argsort`` here."""
    points, normals, guessed = cloud.points, cloud.normals, cloud.guessed
    tube, by_s, rows, bins = work.tube, work.by_s, work.rows, work.bins
    start, order = grid.start, grid.order
    total = _points_in(keys, n_keys, start)
    if total > rows.shape[0]:
        return -total
    r2 = r * r
    inv = N_BINS / (w_max + margin)
    count[:] = 0
    p0, p1, p2 = p[0], p[1], p[2]
    x0, x1, x2 = x[0], x[1], x[2]
    u0, u1, u2 = u[0], u[1], u[2]
    v0, v1, v2 = v[0], v[1], v[2]
    n = 0
    for kc in range(n_keys):  # branch-free compaction: every point is written, the kept advance n
        for t in range(start[keys[kc]], start[keys[kc] + 1]):
            q = order[t]
            dx = points[q, 0] - p0
            dy = points[q, 1] - p1
            dz = points[q, 2] - p2
            s = dx * x0 + dy * x1 + dz * x2
            a = dx * u0 + dy * u1 + dz * u2
            b = dx * v0 + dy * v1 + dz * v2
            tube.s[n] = s
            tube.a[n] = a
            tube.b[n] = b
            rows[n] = q
            n += (s >= -margin) & (s <= w_max) & (a * a + b * b <= r2)
    for t in range(n):
        q = rows[t]
        tube.normal_x[t] = normals[q, 0] * x0 + normals[q, 1] * x1 + normals[q, 2] * x2
        tube.guessed[t] = guessed[q]
        k = min(int((tube.s[t] + margin) * inv), N_BINS - 1)
        bins[t] = k
        count[k + 1] += 1
    for k in range(N_BINS):  # counting sort by bin, then insertion sort within the (few-point) bins
        count[k + 1] += count[k]
    for t in range(n):
        d = count[bins[t]]
        count[bins[t]] += 1
        _put(by_s, d, _row(tube, t))
    for t in range(1, n):
        if by_s.s[t - 1] <= by_s.s[t]:  # in order already: the common case
            continue
        row = _row(by_s, t)
        d = t - 1
        while d >= 0 and by_s.s[d] > row[0]:
            _put(by_s, d + 1, _row(by_s, d))
            d -= 1
        _put(by_s, d + 1, row)
    return n


@njit(cache=True, inline="always")
def _row(tube, i):
    """Point ``i`` of the :class:`TubePoints` ``tube``: ``(s, a, b, normal_x, guessed)``."""
    return tube.s[i], tube.a[i], tube.b[i], tube.normal_x[i], tube.guessed[i]


@njit(cache=True, inline="always")
def _put(tube, i, row):
    """Write ``row`` (as :func:`_row` gives it) as point ``i`` of ``tube``."""
    tube.s[i], tube.a[i], tube.b[i], tube.normal_x[i], tube.guessed[i] = row


@njit(cache=True, inline="always")
def _marked_sums(inside, weights, guessed, first, end):
    """Sum of ``weights``, count and sum of ``guessed`` over rows ``first:end`` where ``inside``
    (0/1 floats) is 1, branch-free with four accumulators (no mispredicted branches, no serial
    add chain)."""
    s0 = s1 = s2 = s3 = 0.0
    c0 = c1 = c2 = c3 = 0.0
    g0 = g1 = g2 = g3 = 0.0
    t = first
    while t + 4 <= end:
        m0, m1, m2, m3 = inside[t], inside[t + 1], inside[t + 2], inside[t + 3]
        s0 += weights[t] * m0
        s1 += weights[t + 1] * m1
        s2 += weights[t + 2] * m2
        s3 += weights[t + 3] * m3
        c0 += m0
        c1 += m1
        c2 += m2
        c3 += m3
        g0 += guessed[t] * m0
        g1 += guessed[t + 1] * m1
        g2 += guessed[t + 2] * m2
        g3 += guessed[t + 3] * m3
        t += 4
    while t < end:
        s0 += weights[t] * inside[t]
        c0 += inside[t]
        g0 += guessed[t] * inside[t]
        t += 1
    return (s0 + s1) + (s2 + s3), int((c0 + c1) + (c2 + c3)), int((g0 + g1) + (g2 + g3))


@njit(cache=True)
def _tube_points(size):
    f = np.empty
    return TubePoints(f(size), f(size), f(size), f(size), f(size))


@njit(cache=True)
def _work(size):
    """The :class:`ClosingWork` of :func:`_close_chunk` for ``size`` points."""
    f = np.empty
    return ClosingWork(_tube_points(size), _tube_points(size), f(size, np.int64), f(size, np.int64), f(size), f(size),
                       f(size))


@njit(cache=True, error_model="numpy")
def _close_chunk(lo_i, hi_i, cloud, grid, thin, thin_grid, frames, rule, out):
    """:func:`close_fingers` for samples ``lo_i`` to ``hi_i - 1``, on work arrays it grows as needed."""
    samples, xaxes, uaxes, vaxes, n_rot, widths = frames
    half_y, half_z, margin, depth, min_width, max_width, min_points, dense = rule
    status, s_min, s_max, score, n_left, n_right, n_guessed, thinned = out
    k_count = widths.shape[0]
    w_max = widths[k_count - 1]
    r = math.sqrt(half_y * half_y + half_z * half_z)
    keys = np.empty(0, dtype=np.int64)
    work = _work(0)
    count = np.empty(N_BINS + 1, dtype=np.int64)
    ends = np.empty(k_count, dtype=np.int64)
    # a footprint turned half a turn covers the same points, and a square one a quarter turn too
    n_distinct = n_rot
    if n_rot % 4 == 0 and half_y == half_z:
        n_distinct = n_rot // 4
    elif n_rot % 2 == 0:
        n_distinct = n_rot // 2
    for i in range(lo_i, hi_i):
        p = samples[i]
        x = xaxes[i]
        u = uaxes[i]
        v = vaxes[i]
        if x[0] * x[0] + x[1] * x[1] + x[2] * x[2] < 0.25:  # no closing axis (normals cancel out)
            for j in range(n_rot):
                for k in range(k_count):
                    status[i, j, k] = 1
            continue
        bound = _tube_cell_bound(p, x, margin, w_max, r, grid)
        if bound > keys.shape[0]:
            keys = np.empty(2 * bound, dtype=np.int64)
        n_keys = _tube_cells(p, x, margin, w_max, r, grid, keys)  # the thinned copy's points are the grid's too
        on, on_grid = cloud, grid
        if _points_in(keys, n_keys, grid.start) > dense * _points_in(keys, n_keys, thin_grid.start):
            on, on_grid = thin, thin_grid  # a dense cloud under the pads: close on its thinned copy
            thinned[i] = 1
        n = _gather_sorted(p, x, u, v, on, on_grid, margin, w_max, r, keys, n_keys, work, count)
        if n < 0:  # grow the work arrays and gather again
            work = _work(-2 * n)
            n = _gather_sorted(p, x, u, v, on, on_grid, margin, w_max, r, keys, n_keys, work, count)
        by_s, inside, left_score, right_score = work.by_s, work.in_footprint, work.left_score, work.right_score
        s_sorted = by_s.s
        e = 0
        for k in range(k_count):  # ends[k]: how many points have s <= widths[k]
            while e < n and s_sorted[e] <= widths[k]:
                e += 1
            ends[k] = e
        for t in range(n):  # each point's score under either pad: exp(-(1 + c)) and exp(-(1 - c)), one exp
            left_score[t] = point_score(by_s.normal_x[t])  # left pad normal is +x
            right_score[t] = E_MINUS_2 / left_score[t]  # right pad normal is -x
        for j in range(n_distinct):
            theta = 2.0 * math.pi * j / n_rot
            c = math.cos(theta)
            sn = math.sin(theta)
            for t in range(n):  # the footprint test of every point at once: branch-free, vectorised
                yy = by_s.a[t] * c + by_s.b[t] * sn
                zz = -by_s.a[t] * sn + by_s.b[t] * c
                inside[t] = 1.0 if (abs(yy) <= half_y) & (abs(zz) <= half_z) else 0.0
            first = -1  # the left pad stops at the first point in the footprint ...
            for t in range(n):
                if inside[t] != 0.0:
                    first = t
                    break
            if first < 0:
                for k in range(k_count):
                    status[i, j, k] = 1
                continue
            low = s_sorted[first]
            e = first  # ... and touches the footprint points within depth of it
            while e < n and s_sorted[e] <= low + depth:
                e += 1
            sum_l, nl, guessed_l = _marked_sums(inside, left_score, by_s.guessed, first, e)
            prev = -1e300
            for k in range(k_count):
                last = -1  # the right pad stops at the last footprint point within the nominal width
                t = ends[k] - 1
                while t >= first:
                    if inside[t] != 0.0:
                        last = t
                        break
                    t -= 1
                if last < 0:
                    status[i, j, k] = 1
                    continue
                high = s_sorted[last]
                s_min[i, j, k] = low
                s_max[i, j, k] = high
                if high == prev:
                    status[i, j, k] = 2
                    continue
                prev = high
                width = high - low
                if width < min_width:
                    status[i, j, k] = 3
                    continue
                if width > max_width:
                    status[i, j, k] = 4
                    continue
                reach = depth  # a wall thinner than two patches: each pad touches its own half
                k_l, k_nl, k_gl = sum_l, nl, guessed_l
                if width < 2.0 * depth:
                    reach = 0.5 * width
                    e2 = first
                    while e2 < n and s_sorted[e2] <= low + reach:
                        e2 += 1
                    k_l, k_nl, k_gl = _marked_sums(inside, left_score, by_s.guessed, first, e2)
                high_floor = high - reach
                b = last
                while b > 0 and s_sorted[b - 1] >= high_floor:
                    b -= 1
                sum_r, nr, guessed_both = _marked_sums(inside, right_score, by_s.guessed, b, last + 1)
                guessed_both += k_gl
                n_left[i, j, k] = k_nl
                n_right[i, j, k] = nr
                n_guessed[i, j, k] = guessed_both
                if k_nl < min_points or nr < min_points:
                    status[i, j, k] = 5
                    continue
                if width < 2.0 * depth and (k_l <= FACING * k_nl or sum_r <= FACING * nr):
                    status[i, j, k] = 6  # a corner or an edge, not a wall: a pad slides off it
                    continue
                status[i, j, k] = 0
                score[i, j, k] = 0.5 * (k_l / k_nl + sum_r / nr)
        for j in range(n_distinct, n_rot):  # the footprint of rotation j is that of j mod n_distinct
            jd = j % n_distinct
            for k in range(k_count):
                status[i, j, k] = status[i, jd, k]
                s_min[i, j, k] = s_min[i, jd, k]
                s_max[i, j, k] = s_max[i, jd, k]
                score[i, j, k] = score[i, jd, k]
                n_left[i, j, k] = n_left[i, jd, k]
                n_right[i, j, k] = n_right[i, jd, k]
                n_guessed[i, j, k] = n_guessed[i, jd, k]


@njit(parallel=True, cache=True, error_model="numpy")
def close_fingers(cloud, grid, thin, thin_grid, frames, rule, out):
    """Close the fingers of every candidate (sample i, rotation j, nominal width k), writing ``out``.

    cloud : :class:`CloudInCells`; grid : :class:`~.grid.CellGrid` of it (``order`` the identity:
    the cloud is in cell order); thin, thin_grid : the same for the cloud's thinned copy, its
    points those :func:`first_in_voxels` keeps, on the same cells; frames : :class:`CandidateFrames`;
    rule : :class:`ClosingRule`; out : :class:`Closings`.

    A sample whose closing segment's cells hold more than ``rule.dense`` points per point of the
    thinned copy is closed on the copy (``out.thinned[i] = 1``): the cost of a sample is then
    bounded by the copy's points, whatever the cloud's density.

    For sample i the closing axis is ``frames.closing[i]`` and the left pad touches ``frames.samples[i]``.
    Rotation j turns the pad footprint about x by ``2 pi j / rotations`` from ``(u, v)``.
    The points in the footprint with ``-margin <= s <= widths[k]`` (s along x from the sample)
    are what the fingers close on: the left contact is the smallest s, the right the largest.
    status: 0 grasp, 1 nothing between the fingers, 2 same contacts as a narrower width,
    3 narrower than min_width, 4 wider than max_width, 5 too few contact points.
    ``n_guessed`` counts the guessed points among the contact points of both pads.

    Rotations whose footprints cover the same points are closed once: turning the pad half a
    turn about x only swaps the signs of its two in-plane coordinates, and turning a square pad
    a quarter turn swaps them, so with 12 rotations a square pad has 3 distinct footprints and
    a rectangular one 6. (The poses still differ: the hand approaches from another side.)
    """
    m = frames.samples.shape[0]
    n_chunks = min(m, 256)  # each chunk of samples reuses its work arrays
    for chunk in prange(n_chunks):
        _close_chunk(chunk * m // n_chunks, (chunk + 1) * m // n_chunks, cloud, grid, thin, thin_grid, frames, rule, out)
