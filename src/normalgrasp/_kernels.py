"""Compiled inner loops (numba). Imported only by the stages that run them, so that
``import normalgrasp`` stays light. Each kernel has a plain-numpy twin in
:mod:`normalgrasp.reference` that the tests compare it with."""

from __future__ import annotations

import math

import numpy as np
import numba
from numba import njit, prange

# workqueue: always present and safe to fork (the simulator forks trial workers); GNU OpenMP is not
# after it has run in the parent, and the TBB found here is too old
numba.config.THREADING_LAYER = "workqueue"


@njit(cache=True, inline="always")
def point_score(normal_dot_finger):
    """Thesis eq. 3.2-3.5 for unit normals: phi(n + n_g) / phi(0) = exp(-|n + n_g|^2 / 2)
    = exp(-(1 + n . n_g))."""
    return math.exp(-(1.0 + normal_dot_finger))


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
def _cell_range(lo, hi, origin, cell, dims, d):
    """Cells ``[a, b]`` of axis ``d`` overlapping ``[lo, hi]``, clipped to the grid (a > b: none)."""
    a = int(math.floor((lo - origin[d]) / cell))
    b = int(math.floor((hi - origin[d]) / cell))
    return max(a, 0), min(b, dims[d] - 1)


@njit(cache=True, error_model="numpy")
def poisson_disk_indices(points, origin, cell, dims, start, order, visit, radius):
    """Greedy Poisson-disk samples: visiting rows of ``points (n, 3)`` in the order ``visit``,
    keep each that lies farther than ``radius`` from every kept one. The kept rows are at least
    ``radius`` apart and, the set being maximal, every point lies within ``radius`` of one. The
    grid (cell >= radius) only speeds up the search."""
    n = points.shape[0]
    kept = np.zeros(n, dtype=np.bool_)
    r2 = radius * radius
    for v in range(visit.shape[0]):
        q = visit[v]
        ok = True
        lo0, hi0 = _cell_range(points[q, 0] - radius, points[q, 0] + radius, origin, cell, dims, 0)
        lo1, hi1 = _cell_range(points[q, 1] - radius, points[q, 1] + radius, origin, cell, dims, 1)
        lo2, hi2 = _cell_range(points[q, 2] - radius, points[q, 2] + radius, origin, cell, dims, 2)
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


@njit(cache=True, inline="always")
def _near_segment(ci, cj, ck, origin, cell, p, x, margin, seg, reach2):
    """Is the centre of cell (ci, cj, ck) within sqrt(reach2) of the segment p + s x, s in [-margin, seg - margin]?"""
    dx = origin[0] + (ci + 0.5) * cell - p[0]
    dy = origin[1] + (cj + 0.5) * cell - p[1]
    dz = origin[2] + (ck + 0.5) * cell - p[2]
    s = dx * x[0] + dy * x[1] + dz * x[2]
    s = min(max(s, -margin), seg - margin)
    ex, ey, ez = dx - s * x[0], dy - s * x[1], dz - s * x[2]
    return ex * ex + ey * ey + ez * ez <= reach2


@njit(cache=True, error_model="numpy")
def _tube_cell_bound(p, x, s_lo, s_hi, r, origin, cell, dims):
    """An upper bound on the cells :func:`_tube_cells` can return (those of the tube's box)."""
    reach = r + 0.8661 * cell
    count = 1
    for d in range(3):
        a = p[d] - s_lo * x[d]
        b = p[d] + s_hi * x[d]
        lo, hi = _cell_range(min(a, b) - reach, max(a, b) + reach, origin, cell, dims, d)
        count *= max(hi - lo + 1, 0)
    return count


@njit(cache=True, error_model="numpy")
def _tube_cells(p, x, s_lo, s_hi, r, origin, cell, dims, start, keys):
    """Fill ``keys`` with the non-empty cells that may hold points within ``r`` of the segment
    ``p + s x``, ``s`` in ``[-s_lo, s_hi]``; returns how many. The cells are walked slab by slab
    along the segment's dominant axis, each slab only over the segment's cross-section there."""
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
    lo0, hi0 = _cell_range(min(a[d0], a[d0] + delta[d0]) - reach, max(a[d0], a[d0] + delta[d0]) + reach, origin, cell, dims, d0)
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
        lo1, hi1 = _cell_range(min(a[d1] + t0 * delta[d1], a[d1] + t1 * delta[d1]) - reach,
                               max(a[d1] + t0 * delta[d1], a[d1] + t1 * delta[d1]) + reach, origin, cell, dims, d1)
        lo2, hi2 = _cell_range(min(a[d2] + t0 * delta[d2], a[d2] + t1 * delta[d2]) - reach,
                               max(a[d2] + t0 * delta[d2], a[d2] + t1 * delta[d2]) + reach, origin, cell, dims, d2)
        ijk = np.empty(3, dtype=np.int64)
        ijk[d0] = c0
        for c1 in range(lo1, hi1 + 1):
            ijk[d1] = c1
            for c2 in range(lo2, hi2 + 1):
                ijk[d2] = c2
                key = (ijk[0] * dims[1] + ijk[1]) * dims[2] + ijk[2]
                if start[key + 1] == start[key]:
                    continue
                if _near_segment(ijk[0], ijk[1], ijk[2], origin, cell, p, x, s_lo, seg, reach2):
                    keys[n] = key
                    n += 1
    return n


N_BINS = 4096
E_MINUS_2 = math.exp(-2.0)  # point_score(c) * point_score(-c)


@njit(cache=True, error_model="numpy")
def _gather_sorted(p, x, u, v, points, normals, virtual, origin, cell, dims, start, order, margin, w_max, r, keys,
                   ss, aa, bb, nx, vv, gs, ga, gb, gnx, gv, bins, count):
    """The points within ``r`` of the closing segment of sample ``p``, sorted by ``s`` (along x):
    written to ``gs, ga, gb, gnx, gv``; returns how many, or -(needed) when the buffers are too small.

    A counting sort on ``N_BINS`` bins along the segment, then an insertion sort that only moves
    points within a bin (a few, 25 um wide): several times faster than ``np.argsort`` here."""
    n_keys = _tube_cells(p, x, margin, w_max, r, origin, cell, dims, start, keys)
    total = 0
    for kc in range(n_keys):
        total += start[keys[kc] + 1] - start[keys[kc]]
    if total > ss.shape[0]:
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
            ss[n] = s
            aa[n] = a
            bb[n] = b
            bins[n] = q
            n += (s >= -margin) & (s <= w_max) & (a * a + b * b <= r2)
    for t in range(n):
        q = bins[t]
        nx[t] = normals[q, 0] * x0 + normals[q, 1] * x1 + normals[q, 2] * x2
        vv[t] = virtual[q]
        k = min(int((ss[t] + margin) * inv), N_BINS - 1)
        bins[t] = k
        count[k + 1] += 1
    for k in range(N_BINS):  # counting sort by bin, then insertion sort within the (few-point) bins
        count[k + 1] += count[k]
    for t in range(n):
        d = count[bins[t]]
        count[bins[t]] += 1
        gs[d], ga[d], gb[d], gnx[d], gv[d] = ss[t], aa[t], bb[t], nx[t], vv[t]
    for t in range(1, n):
        if gs[t - 1] <= gs[t]:  # in order already: the common case
            continue
        s, a, b, c, w = gs[t], ga[t], gb[t], gnx[t], gv[t]
        d = t - 1
        while d >= 0 and gs[d] > s:
            gs[d + 1], ga[d + 1], gb[d + 1], gnx[d + 1], gv[d + 1] = gs[d], ga[d], gb[d], gnx[d], gv[d]
            d -= 1
        gs[d + 1], ga[d + 1], gb[d + 1], gnx[d + 1], gv[d + 1] = s, a, b, c, w
    return n


@njit(cache=True, inline="always")
def _marked_sums(mark, w, gv, a, e):
    """Sum of ``w``, count and sum of ``gv`` over rows ``a:e`` with ``mark`` (0/1 floats),
    branch-free with four accumulators (no mispredicted branches, no serial add chain)."""
    s0 = s1 = s2 = s3 = 0.0
    c0 = c1 = c2 = c3 = 0.0
    v0 = v1 = v2 = v3 = 0.0
    t = a
    while t + 4 <= e:
        m0, m1, m2, m3 = mark[t], mark[t + 1], mark[t + 2], mark[t + 3]
        s0 += w[t] * m0
        s1 += w[t + 1] * m1
        s2 += w[t + 2] * m2
        s3 += w[t + 3] * m3
        c0 += m0
        c1 += m1
        c2 += m2
        c3 += m3
        v0 += gv[t] * m0
        v1 += gv[t + 1] * m1
        v2 += gv[t + 2] * m2
        v3 += gv[t + 3] * m3
        t += 4
    while t < e:
        s0 += w[t] * mark[t]
        c0 += mark[t]
        v0 += gv[t] * mark[t]
        t += 1
    return (s0 + s1) + (s2 + s3), int((c0 + c1) + (c2 + c3)), int((v0 + v1) + (v2 + v3))


@njit(cache=True)
def _buffers(size):
    """Per-point work arrays of :func:`_close_chunk` for ``size`` points."""
    f = np.empty
    return (f(size), f(size), f(size), f(size), f(size, np.int64), f(size), f(size), f(size), f(size),
            f(size, np.int64), f(size, np.int64), f(size), f(size), f(size))


@njit(cache=True, error_model="numpy")
def _close_chunk(lo_i, hi_i, points, normals, virtual, origin, cell, dims, start, order,
                samples, xaxes, uaxes, vaxes, n_rot, widths,
                half_y, half_z, margin, depth, min_width, max_width, min_points,
                status, s_min, s_max, score, n_left, n_right, n_virtual):
    """:func:`close_fingers` for samples ``lo_i`` to ``hi_i - 1``, on buffers it grows as needed."""
    k_count = widths.shape[0]
    w_max = widths[k_count - 1]
    r = math.sqrt(half_y * half_y + half_z * half_z)
    keys = np.empty(0, dtype=np.int64)
    ss, aa, bb, nx, vv, gs, ga, gb, gnx, gv, bins, mark, left_score, right_score = _buffers(0)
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
        bound = _tube_cell_bound(p, x, margin, w_max, r, origin, cell, dims)
        if bound > keys.shape[0]:
            keys = np.empty(2 * bound, dtype=np.int64)
        n = _gather_sorted(p, x, u, v, points, normals, virtual, origin, cell, dims, start, order, margin, w_max, r, keys,
                           ss, aa, bb, nx, vv, gs, ga, gb, gnx, gv, bins, count)
        if n < 0:  # grow the buffers and gather again
            ss, aa, bb, nx, vv, gs, ga, gb, gnx, gv, bins, mark, left_score, right_score = _buffers(-2 * n)
            n = _gather_sorted(p, x, u, v, points, normals, virtual, origin, cell, dims, start, order, margin, w_max, r,
                               keys, ss, aa, bb, nx, vv, gs, ga, gb, gnx, gv, bins, count)
        e = 0
        for k in range(k_count):  # ends[k]: how many points have s <= widths[k]
            while e < n and gs[e] <= widths[k]:
                e += 1
            ends[k] = e
        for t in range(n):  # each point's score under either pad: exp(-(1 + c)) and exp(-(1 - c)), one exp
            left_score[t] = point_score(gnx[t])  # left pad normal is +x
            right_score[t] = E_MINUS_2 / left_score[t]  # right pad normal is -x
        for j in range(n_distinct):
            theta = 2.0 * math.pi * j / n_rot
            c = math.cos(theta)
            sn = math.sin(theta)
            for t in range(n):  # the footprint test of every point at once: branch-free, vectorised
                yy = ga[t] * c + gb[t] * sn
                zz = -ga[t] * sn + gb[t] * c
                mark[t] = 1.0 if (abs(yy) <= half_y) & (abs(zz) <= half_z) else 0.0
            first = -1  # the left pad stops at the first point in the footprint ...
            for t in range(n):
                if mark[t] != 0.0:
                    first = t
                    break
            if first < 0:
                for k in range(k_count):
                    status[i, j, k] = 1
                continue
            low = gs[first]
            e = first  # ... and touches the footprint points within depth of it
            while e < n and gs[e] <= low + depth:
                e += 1
            sum_l, nl, virt_l = _marked_sums(mark, left_score, gv, first, e)
            prev = -1e300
            for k in range(k_count):
                last = -1  # the right pad stops at the last footprint point within the nominal width
                t = ends[k] - 1
                while t >= first:
                    if mark[t] != 0.0:
                        last = t
                        break
                    t -= 1
                if last < 0:
                    status[i, j, k] = 1
                    continue
                high = gs[last]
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
                high_floor = high - depth
                b = last
                while b > 0 and gs[b - 1] >= high_floor:
                    b -= 1
                sum_r, nr, virt = _marked_sums(mark, right_score, gv, b, last + 1)
                virt += virt_l
                n_left[i, j, k] = nl
                n_right[i, j, k] = nr
                n_virtual[i, j, k] = virt
                if nl < min_points or nr < min_points:
                    status[i, j, k] = 5
                    continue
                status[i, j, k] = 0
                score[i, j, k] = 0.5 * (sum_l / nl + sum_r / nr)
        for j in range(n_distinct, n_rot):  # the footprint of rotation j is that of j mod n_distinct
            jd = j % n_distinct
            for k in range(k_count):
                status[i, j, k] = status[i, jd, k]
                s_min[i, j, k] = s_min[i, jd, k]
                s_max[i, j, k] = s_max[i, jd, k]
                score[i, j, k] = score[i, jd, k]
                n_left[i, j, k] = n_left[i, jd, k]
                n_right[i, j, k] = n_right[i, jd, k]
                n_virtual[i, j, k] = n_virtual[i, jd, k]


@njit(parallel=True, cache=True, error_model="numpy")
def close_fingers(points, normals, virtual, origin, cell, dims, start, order,
                  samples, xaxes, uaxes, vaxes, n_rot, widths,
                  half_y, half_z, margin, depth, min_width, max_width, min_points,
                  status, s_min, s_max, score, n_left, n_right, n_virtual):
    """Close the fingers of every candidate (sample i, rotation j, nominal width k).

    For sample i the closing axis is ``xaxes[i]`` and the left pad touches ``samples[i]``.
    Rotation j turns the pad footprint about x by ``2 pi j / n_rot`` from ``(uaxes, vaxes)``.
    The points in the footprint with ``-margin <= s <= widths[k]`` (s along x from the sample)
    are what the fingers close on: the left contact is the smallest s, the right the largest.
    status: 0 grasp, 1 nothing between the fingers, 2 same contacts as a narrower width,
    3 narrower than min_width, 4 wider than max_width, 5 too few contact points.
    ``virtual`` (n,) uint8 marks points added by completion; ``n_virtual`` counts them among the
    contact points of both pads.

    Rotations whose footprints cover the same points are closed once: turning the pad half a
    turn about x only swaps the signs of its two in-plane coordinates, and turning a square pad
    a quarter turn swaps them, so with 12 rotations a square pad has 3 distinct footprints and
    a rectangular one 6. (The poses still differ: the hand approaches from another side.)
    """
    m = samples.shape[0]
    n_chunks = min(m, 256)  # each chunk of samples reuses its buffers
    for chunk in prange(n_chunks):
        _close_chunk(chunk * m // n_chunks, (chunk + 1) * m // n_chunks, points, normals, virtual, origin, cell, dims,
                     start, order, samples, xaxes, uaxes, vaxes, n_rot, widths, half_y, half_z, margin, depth,
                     min_width, max_width, min_points, status, s_min, s_max, score, n_left, n_right, n_virtual)


@njit(cache=True, error_model="numpy")
def _count_in_box(points, origin, cell, dims, start, order, R, c, h, budget):
    """Points inside the box of centre ``c``, axes ``R``'s columns and half extents ``h``;
    counting stops once past ``budget``. Each column of cells (fixed x and y cell) is walked
    only over the z cells where it can meet the box: the z interval that keeps every box
    coordinate within its half extent, widened by the column's half width."""
    lo0, hi0 = 0, -1
    lo1, hi1 = 0, -1
    for d in range(2):
        e = abs(R[d, 0]) * h[0] + abs(R[d, 1]) * h[1] + abs(R[d, 2]) * h[2]
        lo, hi = _cell_range(c[d] - e, c[d] + e, origin, cell, dims, d)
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
            lo2, hi2 = _cell_range(c[2] + z_lo, c[2] + z_hi, origin, cell, dims, 2)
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
def count_in_boxes(points, origin, cell, dims, start, order, rotations, centres, halves, limit, counts):
    """Count points inside oriented boxes, per candidate; stop counting past ``limit``.

    rotations : (n, 3, 3) box axes (gripper2world rotation); centres, halves : (n, b, 3).
    A box with a non-positive half extent is skipped.
    """
    n = rotations.shape[0]
    for i in prange(n):
        total = 0
        for b in range(centres.shape[1]):
            h = halves[i, b]
            if h[0] <= 0.0 or h[1] <= 0.0 or h[2] <= 0.0 or total > limit:
                continue
            total += _count_in_box(points, origin, cell, dims, start, order, rotations[i], centres[i, b], h, limit - total)
        counts[i] = total


@njit(parallel=True, cache=True, error_model="numpy")
def sum_in_balls(points, values, origin, cell, dims, start, order, centres, radius, sums):
    """``sums[i]`` = the sum of ``values`` (n, 3) over the points within ``radius`` of ``centres[i]``."""
    r2 = radius * radius
    for i in prange(centres.shape[0]):
        c = centres[i]
        lo0, hi0 = _cell_range(c[0] - radius, c[0] + radius, origin, cell, dims, 0)
        lo1, hi1 = _cell_range(c[1] - radius, c[1] + radius, origin, cell, dims, 1)
        lo2, hi2 = _cell_range(c[2] - radius, c[2] + radius, origin, cell, dims, 2)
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


@njit(parallel=True, cache=True, error_model="numpy")
def view_bins(points, camera, axis, a, b, angular_bin, i_out, j_out, ranges):
    """Per point of ``points (n, 3)``: its bin of viewing directions from ``camera`` (angles
    about ``b`` and ``a`` off ``axis``, in steps of ``angular_bin`` rad) and its range, m."""
    for t in prange(points.shape[0]):
        dx = points[t, 0] - camera[0]
        dy = points[t, 1] - camera[1]
        dz = points[t, 2] - camera[2]
        f = dx * axis[0] + dy * axis[1] + dz * axis[2]
        i_out[t] = int(math.floor(math.atan2(dx * a[0] + dy * a[1] + dz * a[2], f) / angular_bin))
        j_out[t] = int(math.floor(math.atan2(dx * b[0] + dy * b[1] + dz * b[2], f) / angular_bin))
        ranges[t] = math.sqrt(dx * dx + dy * dy + dz * dz)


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
def nearest_in_cells(points, rows, cell_ijk, cell_keys, cell_start, dims, cell, k, slot, out_index, out_d2):
    """The ``k`` nearest points (the point itself included) of each wanted point, among the
    points within ``cell`` of it: a 3 x 3 x 3 block of cells holds all of those.

    points (n, 3) : sorted by cell; rows (n,) : their rows in the caller's array; the occupied
    cells: ``cell_ijk`` (c, 3), sorted ``cell_keys`` (c,), points ``cell_start[c]:cell_start[c+1]``.
    slot (n,) : by caller row, the output row of each wanted point, -1 for the others. Writes
    ``out_index[slot]`` (caller rows) and ``out_d2[slot]`` ascending by (d2, row); a point
    with fewer than ``k`` points within ``cell`` gets ``out_index[slot, 0] = -1``.

    Selection without sorting every candidate: the squared distances in [0, cell^2] are
    counted in KNN_BUCKETS buckets; the buckets below the one holding the k-th are taken
    whole, and only that bucket's few points are compared.
    """
    n_cells = cell_keys.shape[0]
    chunks = min(n_cells, 256)
    r2 = cell * cell
    scale = KNN_BUCKETS / r2
    for ch in prange(chunks):
        capacity = 1
        for c in range(ch * n_cells // chunks, (ch + 1) * n_cells // chunks):
            for p in range(cell_start[c], cell_start[c + 1]):
                if slot[rows[p]] >= 0:
                    capacity = max(capacity, _block_size(cell_ijk[c], 1, cell_keys, cell_start, dims))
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
def _block_size(ijk, ring, cell_keys, cell_start, dims):
    """Points in the cells at most ``ring`` cells from cell ``ijk`` (a (2 ring + 1)^3 block)."""
    total = 0
    for i in range(max(ijk[0] - ring, 0), min(ijk[0] + ring + 1, dims[0])):
        for j in range(max(ijk[1] - ring, 0), min(ijk[1] + ring + 1, dims[1])):
            for kk in range(max(ijk[2] - ring, 0), min(ijk[2] + ring + 1, dims[2])):
                f = _find_key(cell_keys, (i * dims[1] + j) * dims[2] + kk)
                if f >= 0:
                    total += cell_start[f + 1] - cell_start[f]
    return total


@njit(parallel=True, cache=True, error_model="numpy")
def nearest_beyond(points, rows, position, cell_ijk, cell_keys, cell_start, dims, cell, k, todo, slot, out_index, out_d2):
    """The k nearest points of the rows ``todo`` that :func:`nearest_in_cells` left unsettled
    (same arguments; ``position[row]`` is the row's place in the cell-sorted ``points``): blocks of 5^3, 7^3, ... cells around the
    point until k points lie within the block's guaranteed radius, or the block covers the grid."""
    widest = max(dims[0], dims[1], dims[2])
    for t in prange(todo.shape[0]):
        row = slot[todo[t]]
        p = position[todo[t]]
        ijk = cell_ijk[_cell_of(cell_start, p)]
        px, py, pz = points[p, 0], points[p, 1], points[p, 2]
        ring = 2
        while True:
            whole = ring >= widest
            m = _block_size(ijk, ring, cell_keys, cell_start, dims)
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


@njit(cache=True, inline="always")
def _eigenvector0(a00, a01, a02, a11, a12, a22, value):
    """Eigenvector of the symmetric 3 x 3 matrix ``a`` for a simple eigenvalue: the largest cross
    product of two rows of ``a - value I``."""
    r0 = (a00 - value, a01, a02)
    r1 = (a01, a11 - value, a12)
    r2 = (a02, a12, a22 - value)
    c01 = (r0[1] * r1[2] - r0[2] * r1[1], r0[2] * r1[0] - r0[0] * r1[2], r0[0] * r1[1] - r0[1] * r1[0])
    c02 = (r0[1] * r2[2] - r0[2] * r2[1], r0[2] * r2[0] - r0[0] * r2[2], r0[0] * r2[1] - r0[1] * r2[0])
    c12 = (r1[1] * r2[2] - r1[2] * r2[1], r1[2] * r2[0] - r1[0] * r2[2], r1[0] * r2[1] - r1[1] * r2[0])
    d01 = c01[0] * c01[0] + c01[1] * c01[1] + c01[2] * c01[2]
    d02 = c02[0] * c02[0] + c02[1] * c02[1] + c02[2] * c02[2]
    d12 = c12[0] * c12[0] + c12[1] * c12[1] + c12[2] * c12[2]
    if d01 >= d02 and d01 >= d12:
        s = 1.0 / math.sqrt(d01)
        return c01[0] * s, c01[1] * s, c01[2] * s
    if d02 >= d12:
        s = 1.0 / math.sqrt(d02)
        return c02[0] * s, c02[1] * s, c02[2] * s
    s = 1.0 / math.sqrt(d12)
    return c12[0] * s, c12[1] * s, c12[2] * s


@njit(cache=True, inline="always")
def _unit_pair(a, b):
    """``(a, b)`` scaled to unit length without overflow, the larger entry made positive."""
    if abs(a) >= abs(b):
        b /= a
        a = 1.0 / math.sqrt(1.0 + b * b)
        b *= a
    else:
        a /= b
        b = 1.0 / math.sqrt(1.0 + a * a)
        a *= b
    return a, b


@njit(cache=True, inline="always")
def _eigenvector1(a00, a01, a02, a11, a12, a22, w0, w1, w2, value):
    """Eigenvector for ``value`` orthogonal to the unit eigenvector ``w``: solved in the plane
    orthogonal to ``w`` (robust when two eigenvalues are close)."""
    if abs(w0) > abs(w1):
        s = 1.0 / math.sqrt(w0 * w0 + w2 * w2)
        u0, u1, u2 = -w2 * s, 0.0, w0 * s
    else:
        s = 1.0 / math.sqrt(w1 * w1 + w2 * w2)
        u0, u1, u2 = 0.0, w2 * s, -w1 * s
    v0, v1, v2 = w1 * u2 - w2 * u1, w2 * u0 - w0 * u2, w0 * u1 - w1 * u0
    au0, au1, au2 = a00 * u0 + a01 * u1 + a02 * u2, a01 * u0 + a11 * u1 + a12 * u2, a02 * u0 + a12 * u1 + a22 * u2
    av0, av1, av2 = a00 * v0 + a01 * v1 + a02 * v2, a01 * v0 + a11 * v1 + a12 * v2, a02 * v0 + a12 * v1 + a22 * v2
    m00 = u0 * au0 + u1 * au1 + u2 * au2 - value
    m01 = u0 * av0 + u1 * av1 + u2 * av2
    m11 = v0 * av0 + v1 * av1 + v2 * av2 - value
    if abs(m00) >= abs(m11):
        if max(abs(m00), abs(m01)) > 0.0:
            a, b = _unit_pair(m00, m01)
            return b * u0 - a * v0, b * u1 - a * v1, b * u2 - a * v2
    elif max(abs(m11), abs(m01)) > 0.0:
        a, b = _unit_pair(m11, m01)
        return a * u0 - b * v0, a * u1 - b * v1, a * u2 - b * v2
    return u0, u1, u2


@njit(cache=True, inline="always")
def _least_eigenvector(a00, a01, a02, a11, a12, a22):
    """Unit eigenvector of the smallest eigenvalue of a symmetric 3 x 3 matrix, in closed form
    (D. Eberly's robust method, the one Open3D uses for its normals); (0, 0, 1) for a zero or
    an isotropic matrix with no preferred direction."""
    big = max(abs(a00), abs(a01), abs(a02), abs(a11), abs(a12), abs(a22))
    if big == 0.0:
        return 0.0, 0.0, 1.0
    a00, a01, a02, a11, a12, a22 = a00 / big, a01 / big, a02 / big, a11 / big, a12 / big, a22 / big
    off = a01 * a01 + a02 * a02 + a12 * a12
    if off == 0.0:  # diagonal
        if a00 < a11 and a00 < a22:
            return 1.0, 0.0, 0.0
        if a11 < a00 and a11 < a22:
            return 0.0, 1.0, 0.0
        return 0.0, 0.0, 1.0
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off) / 6.0)
    c00 = b11 * b22 - a12 * a12
    c01 = a01 * b22 - a12 * a02
    c02 = a01 * a12 - b11 * a02
    half_det = min(max(0.5 * (b00 * c00 - a01 * c01 + a02 * c02) / (p * p * p), -1.0), 1.0)
    angle = math.acos(half_det) / 3.0
    beta2 = 2.0 * math.cos(angle)
    beta0 = 2.0 * math.cos(angle + 2.0 * math.pi / 3.0)
    beta1 = -(beta0 + beta2)
    if half_det >= 0.0:  # the largest eigenvalue is the well separated one: solve it first
        e2 = _eigenvector0(a00, a01, a02, a11, a12, a22, q + p * beta2)
        e1 = _eigenvector1(a00, a01, a02, a11, a12, a22, e2[0], e2[1], e2[2], q + p * beta1)
        return e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]
    return _eigenvector0(a00, a01, a02, a11, a12, a22, q + p * beta0)


@njit(parallel=True, cache=True, error_model="numpy")
def plane_normals(points, neighbours, counts, out):
    """``out[i]``: the unit normal of the plane fitted to the points ``neighbours[i, :counts[i]]``
    (the eigenvector of their covariance with the smallest eigenvalue); (0, 0, 1) with fewer
    than three points."""
    for i in prange(points.shape[0]):
        m = counts[i]
        if m < 3:
            out[i, 0], out[i, 1], out[i, 2] = 0.0, 0.0, 1.0
            continue
        mx = my = mz = 0.0
        for t in range(m):
            q = neighbours[i, t]
            mx += points[q, 0]
            my += points[q, 1]
            mz += points[q, 2]
        mx, my, mz = mx / m, my / m, mz / m
        xx = xy = xz = yy = yz = zz = 0.0
        for t in range(m):
            q = neighbours[i, t]
            dx, dy, dz = points[q, 0] - mx, points[q, 1] - my, points[q, 2] - mz
            xx += dx * dx
            xy += dx * dy
            xz += dx * dz
            yy += dy * dy
            yz += dy * dz
            zz += dz * dz
        out[i, 0], out[i, 1], out[i, 2] = _least_eigenvector(xx / m, xy / m, xz / m, yy / m, yz / m, zz / m)


@njit(cache=True)
def lzf_decompress(data, out):
    """Unpack the LZF bytes ``data (m,) uint8`` (liblzf's format, as binary_compressed PCD files hold
    it) into ``out (n,) uint8``. Returns the bytes written, or -1 when ``data`` is corrupt or would
    overrun ``out``: every read and write is bounds-checked, as the data is untrusted."""
    m, n = data.shape[0], out.shape[0]
    i = o = 0
    while i < m:
        ctrl = np.int64(data[i])
        i += 1
        if ctrl < 32:  # a run of ctrl + 1 literal bytes
            length = ctrl + 1
            if i + length > m or o + length > n:
                return -1
            out[o:o + length] = data[i:i + length]
            i += length
            o += length
        else:  # a back-reference: length and distance packed in ctrl and the next one or two bytes
            length = ctrl >> 5
            if length == 7:
                if i >= m:
                    return -1
                length += np.int64(data[i])
                i += 1
            if i >= m:
                return -1
            ref = o - ((ctrl & 0x1F) << 8) - np.int64(data[i]) - 1
            i += 1
            length += 2
            if ref < 0 or o + length > n:
                return -1
            for t in range(length):  # byte by byte: the source may overlap what is being written
                out[o + t] = out[ref + t]
            o += length
    return o


from .warmup import announce_if_cold  # noqa: E402  (after the kernels it inspects)

announce_if_cold(close_fingers)
