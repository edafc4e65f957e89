"""Plane normals of neighbourhoods, in closed form (:mod:`normalgrasp.normals`)."""

from __future__ import annotations

import math

from numba import njit, prange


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
