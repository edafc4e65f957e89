"""Stage 3b, completing a single view (beyond the thesis; its sections 4.2 and 4.4).

One camera never sees an object's back, so a pad placed against the back finds no points, and
grasps across the object cannot be scored. Most household objects on a table (boxes, cans,
bottles, bowls) look the same turned half a turn about a vertical axis through their middle.
This stage guesses, for each object, its visible points turned 180 degrees about the vertical axis
through the centre of its footprint (normals turned with them), the symmetry completion of
Bohg et al., "Mind the gap - robotic grasping under incomplete observation", ICRA 2011.

Guessed points the camera could have seen are dropped, and so are guessed points within
``seen_radius`` of a seen point of the object (that surface is known). Of the rest, a point is kept only where the camera's
ray through it ends at an observed point no nearer than the guessed point (minus a margin), or
ends nowhere (missing depth). What the camera saw to be empty stays empty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

METHODS = ("none", "symmetry")


@dataclass(frozen=True)
class CompletionParams:
    """method : 'symmetry' (add each object turned half a turn about its vertical axis) or 'none'.
    free_space_margin : a guessed point this much (m) in front of what the camera saw is dropped.
    angular_bin : angular size (rad) of the viewing-direction bins used for that test.
    voxel : the guessed points are thinned to one per voxel of this size (m): they are a guess,
    and dense guesses only cost time.
    seen_radius : a guessed point this close (m) to a seen point of its object is dropped: that
    part of the surface was seen, and a guessed layer just behind it would take the far pad's
    contact off the real surface.
    edge_pixels : how many pixels a depth camera loses at an object's silhouette (mixed pixels
    at a depth edge are filtered out, and surfaces seen at grazing incidence return nothing):
    the object reaches that far beyond its outermost seen points, across the line of sight and
    beyond its far edge. The pixel's size comes from the cloud's own spacing (see
    :func:`angular_pitch`); 0 takes the seen points' extent as the object's. 2 (the default) makes
    the guessed far side 2-5 mm more accurate on the shared objects (``benchmarks/completion_error.py``,
    docs/method.md departures 25 and 28).
    walls : also guess the object's sides below its seen outline, down to the table (:func:`walls`):
    an object rests on the table, so what lies under a seen top is occupied (the height-map
    assumption of top-down grasp planners); kept only where the camera could not have seen it.
    shells : a seen surface that faces the object's own vertical axis is the inside of a wall (a
    solid's outside faces away from its axis): guess the wall's outside ``shell_thickness``
    behind it, facing the other way, and stand no guessed side (``walls``) under the outline
    next to it. A cup's or a bowl's far wall, seen from inside, is then pinched across the wall
    instead of across a phantom solid (docs/method.md, departure 36). Only where at least 5 % of
    the object's seen points face its axis: fewer are noisy normals.
    shell_thickness : how thick (m) such a wall is guessed: the pads' contact depth (3 mm), so
    that the two faces' noisy points stay apart; a thinner real wall only moves the grasp's
    centre by half the difference, within the pads' room."""

    method: str = "symmetry"
    free_space_margin: float = 0.01
    angular_bin: float = 0.005
    voxel: float = 0.003
    seen_radius: float = 0.006
    edge_pixels: float = 2.0
    walls: bool = True
    shells: bool = True
    shell_thickness: float = 0.003

    def __post_init__(self):
        from .errors import ConfigError

        if self.method not in METHODS:
            raise ConfigError(f"completion.method must be one of {METHODS}, got {self.method!r}")
        if not self.angular_bin > 0 or self.free_space_margin < 0:
            raise ConfigError("completion.angular_bin must be > 0 rad and free_space_margin >= 0 m")
        if not self.shell_thickness > 0:
            raise ConfigError(f"completion.shell_thickness must be > 0 m, got {self.shell_thickness}")


def angular_pitch(points_world, nearest_world, camera_world) -> float:
    """The angle (rad) between neighbouring rays of a depth image: the median, over
    ``points_world (n, 3)``, of the distance to the nearest other point ``nearest_world (n,)``
    over the range from ``camera_world``. 0 when it cannot be told (no finite distance)."""
    ranges = np.linalg.norm(points_world - camera_world, axis=1)
    ok = np.isfinite(nearest_world) & (nearest_world > 0) & (ranges > 0)
    return float(np.median(nearest_world[ok] / ranges[ok])) if ok.any() else 0.0


def complete(points_world, normals_world, object_ids, plane, free_space: "FreeSpace | None", params: CompletionParams,
             pitch: float = 0.0):
    """Guessed points and normals ``(m, 3)`` completing each object of ``points_world``.

    object_ids : (n,) object of each point (-1: none). plane : the table plane (its normal is the
    vertical). free_space : what the camera saw (:class:`FreeSpace`), or None for a cloud that is
    not a single view. Returns ``(points, normals, object_ids)`` of the guessed points.

    The vertical axis stands at the centre of the object's footprint as seen from above. Across
    the line of sight that is well measured (the silhouette); along it the far side is hidden, so
    the centre is moved away from the camera as far as the free space allows (the turned points
    must stay hidden), but no farther than would make the footprint as deep as it is wide, nor
    so far that a gap opens between the seen points and their turned copy (a long object lying
    across the view would otherwise get a phantom twin behind it, and grasps between the two).
    A far side guessed too far only widens the grasp; one guessed too near puts a finger inside.

    pitch : the camera's angle between neighbouring pixels (rad, :func:`angular_pitch`). The
    footprint is grown by ``edge_pixels`` of them at the object's range on each side across the
    line of sight and beyond its far edge (there along the table: a pixel seen at elevation e
    covers 1/sin(e) as much of a level top), because the camera loses the silhouette's last
    pixels.
    """
    empty = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64))
    if params.method == "none" or plane is None or free_space is None or not (object_ids >= 0).any():
        return empty
    from .frames import perpendicular_basis

    up = plane.normal
    view = points_world[object_ids >= 0].mean(axis=0) - free_space.camera
    e1 = view - (view @ up) * up  # the horizontal line of sight: the footprint box follows the camera
    if np.linalg.norm(e1) < 1e-6:
        e1 = perpendicular_basis(up[None, :])[0][0]
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    hidden = free_space
    out_p, out_n, out_id = [], [], []
    for obj in np.unique(object_ids[object_ids >= 0]):
        members = object_ids == obj
        p, n = points_world[members], normals_world[members]
        uv = np.stack([p @ e1, p @ e2], axis=1)
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        if pitch > 0 and params.edge_pixels > 0:
            sight = p.mean(axis=0) - free_space.camera
            edge = params.edge_pixels * pitch * np.linalg.norm(sight)
            elevation = max(np.arcsin(min(1.0, -(sight @ up) / np.linalg.norm(sight))), np.radians(20))
            lo, hi = lo - [0.0, edge], hi + [edge / np.sin(elevation), edge]
        centre = 0.5 * (lo[0] + hi[0]) * e1 + 0.5 * (lo[1] + hi[1]) * e2
        m = n - 2 * (n - np.outer(n @ up, up))  # normals turned half a turn about the vertical
        # no deeper than wide, and no gap: the turned copy's nearest point may not lie beyond the
        # farthest point seen (an object's hidden back joins its visible front)
        deepest = min(max(0.0, 0.5 * ((hi[1] - lo[1]) - (hi[0] - lo[0]))), 0.5 * (hi[0] - lo[0]))
        best_q, best_keep = None, None
        for shift in np.arange(0.0, deepest + 1e-9, SHIFT_STEP) if deepest > 0 else [0.0]:
            q = _turn(p, centre + shift * e1, up)
            keep = hidden(q)
            if best_keep is None:
                floor = 1.0 - keep.mean()
            elif 1.0 - keep.mean() > floor + MAX_EXTRA_SEEN:
                break
            best_q, best_keep, axis_world = q, keep, centre + shift * e1
        _drop_seen(p, best_q, best_keep, params.seen_radius)
        out_p.append(best_q[best_keep])
        out_n.append(m[best_keep])
        out_id.append(np.full(int(best_keep.sum()), obj))
        hollow = None  # the inside of a wall, seen: its outside lies just behind it
        if params.shells:
            inner = faces_axis(p, n, axis_world, up)
            if inner.mean() < HOLLOW_SHARE:  # a few noisy normals, not a wall's inside
                inner[:] = False
            hollow = p[inner]
            back, back_n = hollow - params.shell_thickness * n[inner], -n[inner]
            keep = hidden(back)
            _drop_seen(p, back, keep, 0.5 * params.shell_thickness)  # not where another surface was seen
            out_p.append(back[keep])
            out_n.append(back_n[keep])
            out_id.append(np.full(int(keep.sum()), obj))
        if params.walls:
            w, wn = walls(np.concatenate([p, best_q[best_keep]]), plane, e1, e2, params.voxel or WALL_CELL,
                          free_space.camera, hollow)
            keep = hidden(w)
            _drop_seen(p, w, keep, params.seen_radius)
            out_p.append(w[keep])
            out_n.append(wn[keep])
            out_id.append(np.full(int(keep.sum()), obj))
    q, m, ids = np.concatenate(out_p), np.concatenate(out_n), np.concatenate(out_id)
    if params.voxel > 0 and len(q):
        # voxels in the frame of the table and the line of sight, so that moving the scene moves them too
        local = (q - free_space.camera) @ np.stack([e1, e2, up], axis=1)
        ijk = np.floor(local / params.voxel).astype(np.int64)
        ijk -= ijk.min(axis=0)
        dims = ijk.max(axis=0) + 1
        _, first = np.unique((ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2], return_index=True)
        first = np.sort(first)
        q, m, ids = q[first], m[first], ids[first]
    return q, m, ids


SHIFT_STEP = 0.002  # m, steps of the search for the far side
MAX_EXTRA_SEEN = 0.02  # fraction of turned points allowed to fall in seen-empty space beyond the first guess
WALL_CELL = 0.003  # m, the height map's cell where completion.voxel is 0


def walls(points_world, plane, e1, e2, cell: float, origin_world=np.zeros(3), hollow_world=None):
    """Points and outward normals ``(m, 3)`` of the sides under an object's outline, down to the table.

    The object's points (seen and guessed) are binned on the table in cells of ``cell`` m along
    the horizontal axes ``e1``, ``e2`` from ``origin_world`` (the camera: moving the scene moves
    the cells with it); a cell is the object's where a point stands more than a
    cell above the table. At every edge of the footprint (a cell of the object beside one that is
    not), a column of points is guessed from a cell above the table up to the cell's highest point,
    at the outermost point of the cell on that side, every ``cell`` m. Its normal is horizontal,
    away from the footprint's neighbouring empty cells. What stands on a table rests on it: a
    seen top hides the sides beneath it when the camera looks along them (a box's long sides seen
    end-on), and a pad placed there meets them. No column stands at an edge cell within
    HOLLOW_REACH cells of a point of ``hollow_world`` (k, 3), the seen inside of a wall: what is
    under such an outline is the wall's outside, guessed behind it, not a solid.
    """
    up = plane.normal
    heights = plane.height(points_world)
    standing = heights > cell
    if not standing.any():
        return np.zeros((0, 3)), np.zeros((0, 3))
    p, h = points_world[standing], heights[standing]
    uv = np.stack([(p - origin_world) @ e1, (p - origin_world) @ e2], axis=1)
    ij = np.floor(uv / cell).astype(np.int64)
    origin = ij.min(axis=0) - 1
    ij -= origin
    dims = ij.max(axis=0) + 2
    flat = ij[:, 0] * dims[1] + ij[:, 1]
    top = np.full(dims[0] * dims[1], -np.inf)
    np.maximum.at(top, flat, h)
    occupied = np.isfinite(top).reshape(dims)
    cells = np.argwhere(occupied)
    inside_wall = np.zeros(dims, bool)  # cells near a wall seen from inside: no solid under them
    if hollow_world is not None and len(hollow_world):
        from scipy.ndimage import binary_dilation

        hij = np.floor(np.stack([(hollow_world - origin_world) @ e1, (hollow_world - origin_world) @ e2], axis=1)
                       / cell).astype(np.int64) - origin
        hij = hij[(hij >= 0).all(axis=1) & (hij < dims).all(axis=1)]
        inside_wall[hij[:, 0], hij[:, 1]] = True
        inside_wall = binary_dilation(inside_wall, iterations=HOLLOW_REACH)
    out_p, out_n = [], []
    order = np.argsort(flat, kind="stable")
    sorted_flat = flat[order]
    steps = [(1, 0), (-1, 0), (0, 1), (0, -1)]
    sides = [cells[~occupied[cells[:, 0] + di, cells[:, 1] + dj]] for di, dj in steps]
    outline = Outline(np.unique(np.concatenate(sides), axis=0))
    for (di, dj), edge in zip(steps, sides):
        if not len(edge):
            continue
        ids = edge[:, 0] * dims[1] + edge[:, 1]
        # the outermost point of each edge cell on this side, and the cell's mean across it
        axis = 0 if di else 1
        sign = di or dj
        starts = np.searchsorted(sorted_flat, ids)
        ends = np.searchsorted(sorted_flat, ids, side="right")
        normal_2d = _outline_normals(edge, outline, np.array([di, dj], float))
        for c in range(len(edge)):
            if inside_wall[edge[c, 0], edge[c, 1]]:
                continue  # the wall's outside is guessed behind its seen inside instead
            members = order[starts[c]:ends[c]]
            at = uv[members].mean(axis=0)
            at[axis] = sign * np.max(sign * uv[members, axis])
            levels = np.arange(cell, top[ids[c]] - 0.5 * cell, cell)
            if not len(levels):
                continue
            base = origin_world + at[0] * e1 + at[1] * e2
            base = base - plane.height(base[None])[0] * up  # on the table
            out_p.append(base[None] + levels[:, None] * up[None])
            out_n.append(np.repeat((normal_2d[c, 0] * e1 + normal_2d[c, 1] * e2)[None], len(levels), axis=0))
    if not out_p:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(out_p), np.concatenate(out_n)


OUTLINE_RADIUS = 3  # cells, the reach of the line fitted to an outline to give its sides' normals


class Outline:
    """Every edge cell ``cells (k, 2)`` of a footprint, with their KD-tree, built once for its four sides."""

    def __init__(self, cells):
        from scipy.spatial import cKDTree

        self.cells, self.tree = cells, cKDTree(cells)


def _outline_normals(edge, outline: Outline, side):
    """Horizontal outward normals ``(m, 2)`` of the footprint's edge cells ``edge (m, 2)`` on the
    side ``side`` (a unit step between cells): across the line through the edge cells of the same
    side within OUTLINE_RADIUS cells, where there are at least three; else across the line
    through every cell of the footprint's ``outline`` there; oriented towards ``side``.
    A box's side keeps its face normal up to the corner (the corner's other side is another
    face: a pad there meets an edge, not a face), a can's outline gets its radius (a staircase
    of cells, of whichever side, follows the circle)."""
    from scipy.spatial import cKDTree

    normals = np.tile(side, (len(edge), 1))
    for c, near in enumerate(cKDTree(edge).query_ball_point(edge, OUTLINE_RADIUS)):
        pts = edge[near] if len(near) >= 3 else outline.cells[outline.tree.query_ball_point(edge[c], OUTLINE_RADIUS)]
        if len(pts) < 3:
            continue
        d = pts - pts.mean(axis=0)
        _, vectors = np.linalg.eigh(d.T @ d)
        n = vectors[:, 0]  # across the line: the least spread direction
        if abs(n @ side) < 1e-9:
            continue  # the cells run along the side: no line across it to trust
        normals[c] = n if n @ side > 0 else -n
    return normals


HOLLOW_REACH = 2  # cells: a seen wall's inside this near an outline cell stands no guessed side under it
HOLLOW_SHARE = 0.05  # an object is seen from inside where this share of its seen points faces its axis:
# about ten times what noisy normals give on real box captures (0.4-0.6 %; a cup seen from above 25 %)
FACES_LEVEL = 0.7  # a surface faces its axis when it is steeper than 45 degrees (a top's noisy normals are not) ...
FACES_COS = 0.5  # ... and its level part within 60 degrees of the direction to the axis


def faces_axis(points_world, normals_world, axis_world, up):
    """``(n,)`` True where a surface (points and normals ``(n, 3)``) faces the vertical line
    through ``axis_world`` (``up`` the vertical): the inside of a wall around it. A solid's
    outside faces away from its axis, and a level top faces neither way."""
    d = points_world - axis_world
    d -= np.outer(d @ up, up)
    nh = normals_world - np.outer(normals_world @ up, up)
    dn, nn = np.linalg.norm(d, axis=1), np.linalg.norm(nh, axis=1)
    return (nn > FACES_LEVEL) & (np.einsum("ij,ij->i", d, nh) < -FACES_COS * dn * nn)


def _drop_seen(seen_world, guessed_world, keep, radius: float) -> None:
    """Where the surface was seen, nothing is guessed: clear ``keep`` (m,) bool, in place, for the
    points of ``guessed_world`` (m, 3) within ``radius`` (m) of a point of ``seen_world``."""
    if radius > 0 and keep.any():
        keep[np.flatnonzero(keep)[_near(seen_world, guessed_world[keep], radius)]] = False


def _near(points_world, queries_world, radius: float) -> np.ndarray:
    """``(m,)`` True where a query has a point of ``points_world`` within ``radius`` (m)."""
    from .kernels.sampling import sum_in_balls
    from .spatial import build_grid

    grid = build_grid(points_world, radius)
    counts = np.zeros((len(queries_world), 3))
    sum_in_balls(*grid.in_cell_order(points_world, np.ones_like(points_world)), grid.arrays(),
                 np.ascontiguousarray(queries_world, dtype=float), float(radius), counts)
    return counts[:, 0] > 0


def _turn(points_world, centre_world, up):
    """Points turned half a turn about the vertical line through ``centre_world``."""
    d = points_world - centre_world
    horizontal = d - np.outer(d @ up, up)
    return points_world - 2 * horizontal


class FreeSpace:
    """Which points the camera could not have seen: those whose ray does not end clearly behind
    them. Rays are binned by direction (``angular_bin`` rad) and each bin keeps its nearest
    observed range."""

    def __init__(self, camera_world, observed_world, params: CompletionParams, up_world=None, centre_world=None):
        from .frames import perpendicular_basis

        self.camera, self.params = camera_world, params
        # the bins' axis: towards ``centre_world`` (the detector passes its objects' mean), else every point's mean
        axis = (observed_world.mean(axis=0) if centre_world is None else np.asarray(centre_world, float)) - camera_world
        self.axis = axis / np.linalg.norm(axis)
        # the bins' rows follow the table's vertical (``up_world``) where there is one, so that
        # moving the scene and the camera together moves the bins with them
        up = np.zeros(3) if up_world is None else np.asarray(up_world, float)
        a = up - (up @ self.axis) * self.axis
        if np.linalg.norm(a) < 1e-3:  # no table, or looking straight down its vertical
            self.a, self.b = (v[0] for v in perpendicular_basis(self.axis[None, :]))
        else:
            self.a = a / np.linalg.norm(a)
            self.b = np.cross(self.axis, self.a)
        i, j, ranges = self._bins(observed_world)
        self.i0, self.j0 = int(i.min()), int(j.min())
        self.shape = (int(i.max()) - self.i0 + 1, int(j.max()) - self.j0 + 1)
        self.near = np.full(self.shape[0] * self.shape[1], np.inf)  # where each bin's rays stop
        np.minimum.at(self.near, (i - self.i0) * self.shape[1] + (j - self.j0), ranges)

    def _bins(self, p):
        """Each point's bin ``(i, j)`` and range from the camera, m."""
        from .kernels.view import view_bins

        p = np.ascontiguousarray(p, dtype=float)
        i, j, ranges = np.empty(len(p), np.int64), np.empty(len(p), np.int64), np.empty(len(p))
        view_bins(p, np.asarray(self.camera, dtype=float), self.axis, self.a, self.b, self.params.angular_bin, i, j, ranges)
        return i, j, ranges

    def _lookup(self, points_world):
        i, j, ranges = self._bins(points_world)
        i, j = i - self.i0, j - self.j0
        inside = (i >= 0) & (i < self.shape[0]) & (j >= 0) & (j < self.shape[1])
        near = np.full(len(ranges), np.inf)
        near[inside] = self.near[i[inside] * self.shape[1] + j[inside]]
        return np.isfinite(near), near, ranges

    def __call__(self, points_world) -> np.ndarray:
        """True where the camera did not see past the point (hidden, or on a surface)."""
        seen, near, ranges = self._lookup(points_world)
        return ~(seen & (near > ranges + self.params.free_space_margin))

    def occluded(self, points_world, margin: float) -> np.ndarray:
        """True where the camera's ray stopped at a surface more than ``margin`` in front of the point."""
        seen, near, ranges = self._lookup(points_world)
        return seen & (near < ranges - margin)
