"""Viewing-direction bins of points seen from a camera (:class:`normalgrasp.completion.FreeSpace`)."""

from __future__ import annotations

import math

from numba import njit, prange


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
