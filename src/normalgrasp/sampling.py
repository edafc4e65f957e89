"""Stage 5, candidate sampling (thesis 3.3.3, Algorithm 1 lines 5-11).

Farthest-point samples of the main region of interest R_m; at each sample the "desired
normal" is the mean surface normal of the points under a pad placed there, the closing axis
x is aligned against it, and the footprint is turned about x in ``rotations`` steps (12 x 30
degrees), starting from a random phase per sample (the thesis's random initial orientation).
Each (sample, rotation) is evaluated at every nominal width of the sweep by
:mod:`normalgrasp.contacts`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frames import perpendicular_basis
from .spatial import build_grid, voxel_index, voxel_means

METHODS = ("auto", "fps", "voxel")
EXACT_FPS_BUDGET = 3e8  # points x samples above which 'auto' uses the voxel sampler
MAX_SAMPLES = 100_000  # samples of one run (1.3 GB peak measured at 100k samples, 12M candidates, on 1M points)
MAX_CANDIDATES = 30_000_000  # samples x rotations x widths: about 75 bytes each, 2.2 GB at this limit


@dataclass(frozen=True)
class SamplingParams:
    """samples : number of samples; None (default) samples R_m every ``spacing`` instead.
    spacing : with ``samples = None``, Poisson-disk samples of R_m: no two closer than
    ``spacing`` (m) and every point of R_m within ``spacing`` of one (as farthest-point sampling
    stopped at that radius guarantees, at a fraction of its cost), at most ``max_samples``. The thesis instead sampled a
    fixed ratio, 19,200 per 243,292 input points: on dense clouds nearly every object point.
    max_per_object : with ``samples = None``, an object that would get more samples than this
    is sampled again with a spacing grown to give at most this many (the cheese-cracker box of
    the real captures, seen at about 1.2 mm: about 2.7 mm), so that time stays bounded on large
    objects; 0 disables.
    method : how an explicit ``samples`` count is drawn: 'fps' (exact farthest-point), 'voxel'
    (one point per voxel of a grid sized to give ``samples`` voxels), or 'auto' (exact while
    points x samples <= 3e8).
    widths : nominal opening sweep in metres, or None for 0.02, 0.03, ... up to the gripper's
    maximum opening (thesis: 2 ... 10 cm).
    rotations : steps about the closing axis (thesis: 12 of 30 degrees).
    level_below : samples lower than this (m) above the table whose surface is tilted also get a
    level closing axis (the desired normal made horizontal): a closing axis tilted like the
    surface of a low object would put the lower finger through the table (0 disables).
    search_depth : where a centred pad would put the fingertips into the table, also try the hand
    drawn back along its approach (:func:`depth_variants`); False is the thesis's centred pad.
    tip_clearance : the fingertips' height (m) above the table that the depth search aims for:
    5 mm, so that a few millimetres of execution error along the approach do not put them on
    the table. Where a centred pad would put them lower than ``collision.plane_clearance`` (the
    least the hand may keep, 3 mm), the hand is also tried at that height: a low object (an 8 mm
    wrench) may need the pads' lowest 2 mm. The robustness pass, which moves the hand by up to
    5 mm, chooses between them (docs/method.md departure 35). A value below
    ``collision.plane_clearance`` aims at that clearance.
    outline_axes : a sample within half a pad of guessed surface whose normal is level (an
    object's side guessed under its seen outline, :func:`normalgrasp.completion.walls`) also gets
    that side's closing axis (:func:`outline_duplicates`): a top seen edge on gives a pad no
    normal to close along, and a hand closing across the object from above needs one."""

    samples: "int | None" = None
    spacing: float = 0.002
    max_samples: int = 20_000
    max_per_object: int = 3000
    method: str = "auto"
    widths: "tuple | None" = None
    rotations: int = 12
    level_below: float = 0.04
    search_depth: bool = True
    tip_clearance: float = 0.005
    outline_axes: bool = True

    def __post_init__(self):
        from .errors import ConfigError

        if self.samples is not None and self.samples < 1:
            raise ConfigError(f"sampling.samples must be >= 1, got {self.samples}")
        if self.max_per_object < 0 or self.max_samples < 1:
            raise ConfigError("sampling.max_per_object must be >= 0 (0: no limit) and max_samples >= 1")
        if not self.spacing > 0:
            raise ConfigError(f"sampling.spacing must be > 0 m, got {self.spacing}")
        if not 0 <= self.tip_clearance <= 0.05:
            raise ConfigError(f"sampling.tip_clearance must be 0-0.05 m, got {self.tip_clearance}")
        if self.method not in METHODS:
            raise ConfigError(f"sampling.method must be one of {METHODS}, got {self.method!r}")
        if not 1 <= self.rotations <= 360:
            raise ConfigError(f"sampling.rotations must be in [1, 360], got {self.rotations}")
        if self.widths is not None and (len(self.widths) == 0 or min(self.widths) <= 0):
            raise ConfigError("sampling.widths must be a non-empty list of positive openings in metres")
        for name in ("samples", "max_samples"):
            if (getattr(self, name) or 0) > MAX_SAMPLES:
                raise ConfigError(f"sampling.{name} must be at most {MAX_SAMPLES} (each sample costs about 9 kB), "
                                  f"got {getattr(self, name)}")
        candidates = (self.samples or self.max_samples) * self.rotations * (len(self.widths) if self.widths else 10)
        if candidates > MAX_CANDIDATES:
            raise ConfigError(f"sampling: {self.samples or self.max_samples} samples x {self.rotations} rotations x "
                              f"{len(self.widths) if self.widths else 10} widths can make {candidates} candidates, more "
                              f"than {MAX_CANDIDATES} (about 75 bytes each); lower samples, max_samples, rotations or widths")

    def resolved_widths(self, max_opening: float) -> np.ndarray:
        if self.widths is not None:
            widths = np.array(sorted(self.widths), dtype=float)
        else:
            widths = np.round(np.arange(0.02, max_opening + 1e-9, 0.01), 6)
        widths = widths[widths <= max_opening + 1e-9]
        if len(widths) == 0:
            widths = np.array([max_opening])
        return widths

    def sample(self, points_world: np.ndarray, rng: np.random.Generator, objects: "np.ndarray | None" = None) -> np.ndarray:
        """Sorted row indices of the samples among ``points_world (n, 3)`` (R_m's points).
        ``objects (n,)``: the object of each point (-1: none), for ``max_per_object``."""
        if self.samples is not None:
            return sample_points(points_world, self.samples, self.method, rng)
        chosen = poisson_disk(points_world, self.spacing, rng)
        if self.max_per_object and objects is not None:
            counts = np.bincount(objects[chosen] + 1)
            for obj in np.flatnonzero(counts[1:] > self.max_per_object):
                members = np.flatnonzero(objects == obj)
                spacing, again = self.spacing, chosen[objects[chosen] == obj]
                grow = np.sqrt(len(again) / self.max_per_object)  # samples per area fall as the spacing squared
                while len(again) > self.max_per_object:
                    spacing *= grow
                    again = members[poisson_disk(points_world[members], spacing, rng)]
                    grow = 1.03
                chosen = np.sort(np.concatenate([chosen[objects[chosen] != obj], again]))
        if len(chosen) > self.max_samples:
            chosen = np.sort(rng.choice(chosen, size=self.max_samples, replace=False))
        return chosen


def poisson_disk(points_world: np.ndarray, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """Sorted rows of greedy Poisson-disk samples of ``points_world (n, 3)`` ``spacing`` (m)
    apart, the points visited in a random order drawn from ``rng``."""
    from .kernels.sampling import poisson_disk_indices

    grid = build_grid(points_world, spacing)
    # the kernel reads points_world as given, through the grid's order (not in cell order)
    return poisson_disk_indices(points_world, grid.arrays()._replace(order=grid.order), rng.permutation(len(points_world)),
                                spacing)


def sample_points(points_world: np.ndarray, count: int, method: str, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``count`` well-spread rows of ``points_world (n, 3)``.

    'fps' is exact farthest-point sampling from a random first point. 'voxel' bisects a voxel
    size whose occupied voxels number at least ``count``, keeps the point nearest each voxel's
    centroid, and drops a random surplus; its spread is compared with exact FPS in
    ``benchmarks/``.
    """
    n = len(points_world)
    count = min(count, n)
    if count == n:
        return np.arange(n)
    if method == "auto":
        method = "fps" if n * count <= EXACT_FPS_BUDGET else "voxel"
    if method == "fps":
        from .kernels.sampling import farthest_point_indices

        return np.sort(farthest_point_indices(np.ascontiguousarray(points_world), count, int(rng.integers(n))))
    return _voxel_sample(points_world, count, rng)


def _voxel_sample(points: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    extent = float(np.max(points.max(axis=0) - points.min(axis=0))) + 1e-9
    lo, hi = 1e-6, extent  # voxel edge: hi gives one voxel, lo one per point
    best = None
    for _ in range(40):
        size = np.sqrt(lo * hi)
        occupied = voxel_index(points, size)[1]
        if occupied >= count:
            best, lo = size, size
            if occupied <= 1.05 * count:
                break
        else:
            hi = size
    first = _voxel_representatives(points, best)
    keep = rng.choice(len(first), size=count, replace=False) if len(first) > count else np.arange(len(first))
    return np.sort(first[keep])


def _voxel_representatives(points: np.ndarray, size: float) -> np.ndarray:
    """Sorted row indices: in each occupied voxel of edge ``size``, the point nearest its centroid."""
    inverse, _, centroids = voxel_means(points, size)
    d = np.linalg.norm(points - centroids[inverse], axis=1)
    order = np.lexsort((d, inverse))  # by voxel, nearest to the centroid first
    return np.sort(order[np.r_[0, np.flatnonzero(np.diff(inverse[order])) + 1]])


def desired_normals(grid, points_world: np.ndarray, normals_world: np.ndarray, samples_world: np.ndarray,
                    radius: float) -> np.ndarray:
    """Mean unit normal of the points within ``radius`` of each sample: the surface a pad placed
    there would touch (thesis 3.3.3: "the average of the surface normals of the point cloud points
    inside the fingers"). ``grid`` is a :class:`normalgrasp.spatial.Grid` of ``points_world``."""
    from .kernels.sampling import sum_in_balls

    total = np.zeros((len(samples_world), 3))
    sum_in_balls(*grid.in_cell_order(points_world, normals_world), grid.arrays(),
                 np.ascontiguousarray(samples_world, dtype=float), float(radius), total)
    norm = np.linalg.norm(total, axis=1, keepdims=True)
    return total / np.where(norm > 0, norm, 1.0)


def level_duplicates(samples_world, desired_normals_world, plane, below: float) -> np.ndarray:
    """Indices of the samples to try again with a level closing axis (see ``level_below``)."""
    if plane is None or below <= 0:
        return np.zeros(0, dtype=np.int64)
    tilt = np.abs(desired_normals_world @ plane.normal)
    return np.flatnonzero((plane.height(samples_world) < below) & (tilt > 0.05) & (tilt < 0.95))


def outline_duplicates(samples_world, desired_normals_world, points_world, normals_world, guessed, up_world,
                       radius: float, exclude=()):
    """``(indices (d,), normals (d, 3))``: the samples to try again closing along a side guessed beside them.

    The guessed points whose normal is level (``|n . up| < 0.05``: sides under a seen outline)
    are averaged within ``radius`` of each sample; a sample whose own surface is not level (a
    top, a shoulder) and that has such a side within reach gets that side's mean normal, made
    level, as its desired normal. ``exclude``: samples already tried level (:func:`level_duplicates`).
    """
    from .spatial import build_grid

    none = np.zeros(0, np.int64), np.zeros((0, 3))
    side = np.flatnonzero(np.asarray(guessed, bool) & (np.abs(normals_world @ up_world) < 0.05))
    if not len(side) or not len(samples_world):
        return none
    wall_points = np.ascontiguousarray(points_world[side])
    mean = desired_normals(build_grid(wall_points, radius), wall_points, np.ascontiguousarray(normals_world[side]),
                           samples_world, radius)
    reach = (np.linalg.norm(mean, axis=1) > 0.5) & (np.abs(desired_normals_world @ up_world) > 0.05)
    reach[np.asarray(exclude, np.int64)] = False
    idx = np.flatnonzero(reach)
    return idx, level(mean[idx], up_world)


def level(normals_world: np.ndarray, up_world: np.ndarray) -> np.ndarray:
    """Unit vectors: ``normals_world`` with their component along ``up_world`` removed."""
    h = normals_world - np.outer(normals_world @ up_world, up_world)
    return h / np.linalg.norm(h, axis=1, keepdims=True)


def candidate_frames(desired_normals_world: np.ndarray, up_world: np.ndarray, rotations: int, rng: np.random.Generator):
    """Closing axes and footprint bases of every sample.

    Returns ``x, u, v`` each ``(m, 3)``: x = -desired normal (the left pad's normal +x then faces
    the surface), and (u, v) a basis of the plane normal to x turned by a random phase in
    ``[0, 2 pi / rotations)``; rotation j of the sweep turns it further by ``2 pi j / rotations``.
    ``u`` starts from ``up_world (3,)`` (the table normal) projected normal to x, so that moving the
    cloud moves the candidates with it; where x is parallel to up, from a fixed world axis.
    """
    x = -desired_normals_world
    u0 = up_world[None, :] - (x @ up_world)[:, None] * x
    norm = np.linalg.norm(u0, axis=1)
    flat = norm < 1e-3
    if flat.any():
        u0[flat] = perpendicular_basis(x[flat])[0]
        norm[flat] = 1.0
    u0 /= norm[:, None]
    v0 = np.cross(x, u0)
    phase = rng.uniform(0.0, 2.0 * np.pi / rotations, size=len(x))[:, None]
    u = np.cos(phase) * u0 + np.sin(phase) * v0
    v = np.cross(x, u)
    return np.ascontiguousarray(x), np.ascontiguousarray(u), np.ascontiguousarray(v)


def rotation_basis(u: np.ndarray, v: np.ndarray, rotations: int, j: np.ndarray):
    """The footprint axes ``(y, z)`` of rotation ``j`` (int array) of each row of ``(u, v)``.

    Matches the kernels: a point at footprint coordinates (a, b) in (u, v) is at
    ``y = a cos t + b sin t``, ``z = -a sin t + b cos t``, so ``y = cos t u + sin t v`` and
    ``z = -sin t u + cos t v`` with ``t = 2 pi j / rotations``.
    """
    theta = (2.0 * np.pi * np.asarray(j) / rotations)[:, None]
    y = np.cos(theta) * u + np.sin(theta) * v
    z = -np.sin(theta) * u + np.cos(theta) * v
    return y, z


def depth_variants(samples_world, x, u, v, rotations: int, plane, gripper, clearance: float, contact_depth: float,
                   least: "float | None" = None):
    """Hand depths for the (sample, rotation) pairs whose fingertips come near the table (beyond
    the thesis, which centres the pad on the sampled contact; GPD searches the depth too).

    For an approach from above (at least 15 degrees down), with the fingertips' lowest edge at
    height ``tip`` above the table when the pad is centred on the sample:

    * ``tip < clearance``: the fingertips would be in the table (a contact less than half a pad
      above it) or nearer it than ``clearance`` (m). The hand is drawn back along its approach
      just far enough that they stay ``clearance`` above it;
    * ``clearance + 2 mm < tip < pad_height`` (along the approach): the hand is also tried
      pushed in until the fingertips are ``clearance`` above the table. A low object is held
      below its widest section; pads that close above it (a marker, a can lying down) squeeze it
      out downwards;
    * ``least`` (m, below ``clearance``; None: no such pairs): where ``tip < least``, the hand is
      also tried drawn back only until they are ``least`` above the table, the least the
      collision test allows: the lowest objects need the pads' lowest millimetres.

    Each ends half a millimetre above its height, by at most ``pad_height / 2 - contact_depth``,
    so that the sample stays on the pad. (Until session 15 a hand pushed in went half a
    millimetre below ``clearance`` where the pad let it, and the collision test refused it.)
    Returns ``(sample, rotation, depth)``: int, int and float (m) arrays over the pairs; the hand
    of pair (i, j) is moved by ``-depth`` along its approach (negative: further in).
    """
    none = np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    deepest = 0.5 * gripper.pad_height - contact_depth
    if plane is None or len(samples_world) == 0 or deepest <= 0:
        return none
    up = plane.normal
    height = plane.height(samples_world)
    near = np.flatnonzero(height < gripper.pad_height + 0.5 * gripper.pad_height)  # fingertips can come near the table
    if not len(near):
        return none
    half_y = 0.5 * max(gripper.finger_depth, gripper.pad_width)
    reach = 0.5 * gripper.max_opening + gripper.finger_thickness
    i = np.repeat(near, rotations)
    j = np.tile(np.arange(rotations), len(near))
    y, z = rotation_basis(u[i], v[i], rotations, j)
    down = -(z @ up)  # how steeply the approach points at the table
    tip = height[i] - 0.5 * gripper.pad_height * down - half_y * np.abs(y @ up) - reach * np.abs(x[i] @ up)
    steep = np.maximum(down, 1e-9)
    move = (clearance - tip) / steep  # > 0: back out of the table; < 0: further in, to it
    keep = np.flatnonzero((down > 0.25) & (tip < gripper.pad_height) & ((move > 0) | (move < -0.002)))
    depth = np.clip(move[keep] + 0.0005, -deepest, deepest)  # half a millimetre over the height, either way
    if least is not None and least < clearance:
        low = (least - tip) / steep
        lowest = np.flatnonzero((down > 0.25) & (low > 0))  # also drawn back to the least height only
        depth_low = np.clip(low[lowest] + 0.0005, -deepest, deepest)
        aimed = depth[np.searchsorted(keep, lowest)]  # every such pair is drawn back to clearance too
        other = np.flatnonzero(depth_low < aimed - 1e-6)  # not the same clipped depth
        keep, depth = np.concatenate([keep, lowest[other]]), np.concatenate([depth, depth_low[other]])
    return i[keep], j[keep], depth
