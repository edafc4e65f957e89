"""Stage 3b, completing a single view (beyond the thesis; its sections 4.2 and 4.4).

One camera never sees an object's back, so a pad placed against the back finds no points, and
grasps across the object cannot be scored. Most household objects on a table (boxes, cans,
bottles, bowls) look the same turned half a turn about a vertical axis through their middle.
This stage adds, for each object, its visible points turned 180 degrees about the vertical axis
through the centre of its footprint (normals turned with them), the symmetry completion of
Bohg et al., "Mind the gap - robotic grasping under incomplete observation", ICRA 2011.

Added points the camera could have seen are dropped: a point is kept only where the camera's
ray through it ends at an observed point no nearer than the added point (minus a margin), or
ends nowhere (missing depth). What the camera saw to be empty stays empty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

METHODS = ("none", "symmetry")


@dataclass(frozen=True)
class CompletionParams:
    """method : 'symmetry' (add each object turned half a turn about its vertical axis) or 'none'.
    free_space_margin : an added point this much (m) in front of what the camera saw is dropped.
    angular_bin : angular size (rad) of the viewing-direction bins used for that test."""

    method: str = "symmetry"
    free_space_margin: float = 0.01
    angular_bin: float = 0.005

    def __post_init__(self):
        from .errors import ConfigError

        if self.method not in METHODS:
            raise ConfigError(f"completion.method must be one of {METHODS}, got {self.method!r}")
        if not self.angular_bin > 0 or self.free_space_margin < 0:
            raise ConfigError("completion.angular_bin must be > 0 rad and free_space_margin >= 0 m")


def complete(points_world, normals_world, object_ids, plane, camera_position_world, observed_world, params: CompletionParams):
    """Virtual points and normals ``(m, 3)`` completing each object of ``points_world``.

    object_ids : (n,) object of each point (-1: none). plane : the table plane (its normal is the
    vertical). observed_world : (k, 3) every point the camera saw (table included), for the
    free-space test. Returns ``(points, normals, object_ids)`` of the added points.
    """
    empty = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64))
    if params.method == "none" or plane is None or not (object_ids >= 0).any():
        return empty
    from .frames import perpendicular_basis

    up = plane.normal
    view = points_world[object_ids >= 0].mean(axis=0) - camera_position_world
    e1 = view - (view @ up) * up  # the horizontal viewing direction: the footprint box follows the camera
    if np.linalg.norm(e1) < 1e-6:
        e1 = perpendicular_basis(up[None, :])[0][0]
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    out_p, out_n, out_id = [], [], []
    for obj in np.unique(object_ids[object_ids >= 0]):
        members = object_ids == obj
        p, n = points_world[members], normals_world[members]
        uv = np.stack([p @ e1, p @ e2], axis=1)
        centre_uv = 0.5 * (uv.min(axis=0) + uv.max(axis=0))
        centre = centre_uv[0] * e1 + centre_uv[1] * e2
        # half a turn about the vertical through the centre: horizontal components flip
        horizontal = (p - centre) - np.outer((p - centre) @ up, up)
        q = p - 2 * horizontal
        m = n - 2 * (n - np.outer(n @ up, up))
        out_p.append(q)
        out_n.append(m)
        out_id.append(np.full(len(q), obj))
    q, m, ids = np.concatenate(out_p), np.concatenate(out_n), np.concatenate(out_id)
    keep = _not_seen_through(q, camera_position_world, observed_world, params)
    return q[keep], m[keep], ids[keep]


def _not_seen_through(points_world, camera_world, observed_world, params: CompletionParams) -> np.ndarray:
    """True where the camera's ray through a point does not end clearly behind it."""
    axis = observed_world.mean(axis=0) - camera_world
    axis /= np.linalg.norm(axis)
    from .frames import perpendicular_basis

    a, b = (v[0] for v in perpendicular_basis(axis[None, :]))

    def bins(p):
        d = p - camera_world
        r = np.linalg.norm(d, axis=1)
        f = d @ axis
        return np.floor(np.arctan2(d @ a, f) / params.angular_bin).astype(np.int64), \
            np.floor(np.arctan2(d @ b, f) / params.angular_bin).astype(np.int64), r

    oi, oj, orange = bins(observed_world)
    vi, vj, vrange = bins(points_world)
    lo_i, lo_j = min(oi.min(), vi.min()), min(oj.min(), vj.min())
    width = max(oj.max(), vj.max()) - lo_j + 1
    okey = (oi - lo_i) * width + (oj - lo_j)
    vkey = (vi - lo_i) * width + (vj - lo_j)
    order = np.argsort(okey, kind="stable")
    okey_sorted = okey[order]
    uniq, first = np.unique(okey_sorted, return_index=True)
    near = np.minimum.reduceat(orange[order], first)  # where each bin's rays stop
    pos = np.searchsorted(uniq, vkey)
    pos_c = np.minimum(pos, len(uniq) - 1)
    seen = (pos < len(uniq)) & (uniq[pos_c] == vkey)
    seen_through = seen & (near[pos_c] > vrange + params.free_space_margin)
    return ~seen_through
