"""Stage 6a, closing the fingers: contacts, width at contact and grasp centre.

For each candidate (sample, rotation, nominal width w) the fingers close on the points that
lie in the pad footprint between them: from ``-margin`` (just outside the sampled point) to
``w`` along the closing axis. The left pad stops at the first point, the right pad at the last;
the points within ``contact_depth`` of each are the contact points the score is computed on
(:mod:`normalgrasp.scoring`, fused into the same compiled pass for speed). The grasp centre is
moved to the midpoint of the two contacts, so a symmetric gripper closing from there touches
both at once, and the reported width is the distance between the contacts. Where the far
contact was guessed by completion, the centre moves on towards it by ``centre_offset``: each pad
first gets the room its contact needs (``min_room`` beside a seen surface, ``min_room_guessed``
beside a guessed one) and the rest of the opening is shared equally.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frames import grasps2world_from_axes
from .sampling import rotation_basis

STATUS = {
    0: "grasp",
    1: "nothing between the fingers",
    2: "same contacts as a narrower width",
    3: "contacts closer than min_contact_width",
    4: "contacts wider than the gripper opens",
    5: "too few points under a pad",
    6: "contacts closer than two contact depths on faces not turned to the pads",
}


@dataclass(frozen=True)
class ContactParams:
    """contact_depth : points within this distance (m) of a pad's first contact count as touched.
    min_contact_width : the contacts must be at least this far apart (m): 8 mm, more than two
    ``contact_depth``, so that nothing thinner is pinched across (a thin wall's pinch lost the
    bowl's complete clouds in the benchmark: docs/method.md, departure 36). Set below two contact
    depths, a wall that thin is pinched with each pad on the points of its own half of the gap,
    and only where each pad's face is turned towards it (else a corner or an edge, status 6).
    min_contact_points : each pad must touch at least this many points.
    pregrasp_clearance : the opening before closing is the contact width plus twice this (m),
    capped by the gripper's maximum opening.
    completed_clearance : the same where a pad's contacts include points guessed by completion
    (:mod:`normalgrasp.completion`), whose place is a guess.
    min_room : the opening must leave at least this much room (m) between each pad and its
    contact: the opening is capped by the gripper, and a pad that grazes the surface on its way
    in pushes the object. min_room_guessed : the same where a contact is guessed by completion,
    whose far side may lie farther out than guessed. Each pad gets its own room and the rest of
    the opening is shared equally (:func:`centre_offset`), so the opening must exceed the
    contact width by ``min_room + min_room_guessed`` where the far contact is guessed.
    discount_guessed : weigh guessed contacts as surfaces of unknown normal in the score (see
    :func:`candidates_from_contacts`); False scores them as if seen (sessions 1-4)."""

    contact_depth: float = 0.003
    min_contact_width: float = 0.008
    min_contact_points: int = 3
    pregrasp_clearance: float = 0.01
    completed_clearance: float = 0.025
    min_room: float = 0.003
    min_room_guessed: float = 0.005
    discount_guessed: bool = True

    def __post_init__(self):
        from .errors import ConfigError

        if not self.contact_depth > 0:
            raise ConfigError(f"contacts.contact_depth must be > 0 m, got {self.contact_depth}")
        if not self.min_contact_width > 0:
            raise ConfigError(f"contacts.min_contact_width must be > 0 m, got {self.min_contact_width}")
        if self.min_contact_points < 1:
            raise ConfigError(f"contacts.min_contact_points must be >= 1, got {self.min_contact_points}")
        if self.min_room < 0 or self.min_room_guessed < 0:
            raise ConfigError("contacts.min_room and contacts.min_room_guessed must be >= 0 m")
        if self.pregrasp_clearance < 0:
            raise ConfigError(f"contacts.pregrasp_clearance must be >= 0 m, got {self.pregrasp_clearance}")


@dataclass(frozen=True)
class Candidates:
    """Grasp candidates that closed on two contacts.

    widths : (n,) contact width, m; openings : (n,) pre-grasp opening, m; scores : (n,);
    guessed : (n,) bool, a pad touches points guessed by completion; shift : (n,) how far (m) the grasp centre
    lies from the sample along the closing axis, at the contacts' midpoint; offset : (n,) how far (m)
    the grasp centre lies beyond that midpoint, towards the right pad (+x, :func:`centre_offset`);
    sample, rotation, width_index : (n,) int, where
    each came from; depth : (n,) how far (m) the hand is drawn back along its approach from the
    centred pad (:func:`normalgrasp.sampling.depth_variants`). Poses are built on demand
    (:meth:`poses`): most candidates are never looked at once the best are found.
    """

    widths: np.ndarray
    openings: np.ndarray
    scores: np.ndarray
    guessed: np.ndarray
    shift: np.ndarray
    sample: np.ndarray
    rotation: np.ndarray
    width_index: np.ndarray
    depth: np.ndarray
    offset: np.ndarray
    frames: tuple = ()  # (samples_world, x, u, v, rotations), shared by every candidate

    def __len__(self) -> int:
        return len(self.scores)

    def take(self, index) -> "Candidates":
        fields = [f for f in self.__dataclass_fields__ if f != "frames"]
        return Candidates(*(getattr(self, f)[index] for f in fields), frames=self.frames)

    def concat(self, other: "Candidates") -> "Candidates":
        """These candidates followed by ``other`` (built on the same frames)."""
        fields = [f for f in self.__dataclass_fields__ if f != "frames"]
        return Candidates(*(np.concatenate([getattr(self, f), getattr(other, f)]) for f in fields), frames=self.frames)

    def sample_points(self, index=None) -> np.ndarray:
        """Where each candidate's left pad starts closing, ``(m, 3)`` world: its sample, drawn back
        by ``depth`` along the approach."""
        index = np.arange(len(self)) if index is None else np.asarray(index)
        return self._starts(index)[0]

    def _starts(self, index: np.ndarray):
        """``(starts (m, 3), approach (m, 3))`` world of the candidates ``index``."""
        samples_world, x, u, v, rotations = self.frames
        i = self.sample[index]
        _, approach = rotation_basis(u[i], v[i], rotations, self.rotation[index])
        return samples_world[i] - self.depth[index][:, None] * approach, approach

    def poses(self, index=None) -> np.ndarray:
        """gripper2world ``(m, 4, 4)`` of the candidates ``index`` (default all)."""
        samples_world, x, u, v, rotations = self.frames
        index = np.arange(len(self)) if index is None else np.asarray(index)
        i = self.sample[index]
        starts, approach = self._starts(index)
        return grasps2world_from_axes(starts + (self.shift[index] + self.offset[index])[:, None] * x[i], x[i], approach)

    def rooms(self) -> np.ndarray:
        """``(n, 2)`` room (m) between the left and the right pad, at the opening, and its contact."""
        half = 0.5 * (self.openings - self.widths)
        return np.stack([half - self.offset, half + self.offset], axis=1)

    @property
    def grasps2world(self) -> np.ndarray:
        return self.poses()


VOXELS_PER_DEPTH = 3  # the thinned copy the fingers close on where the cloud is dense: voxels of contact_depth / 3
DENSE_OCCUPANCY = 2.5  # points per voxel of that copy, around a sample's closing segment, above which it is used


def closing_voxel(cell: float, params: ContactParams) -> "tuple[int, float]":
    """``(per_cell, edge)``: the voxels of the thinned copy the fingers close on in dense clouds
    (:func:`close_fingers`), ``per_cell`` to a grid cell of edge ``cell`` (m) along each axis, so that
    they nest in the cells, with an edge (m) of at most ``contact_depth / VOXELS_PER_DEPTH``."""
    per_cell = int(np.ceil(cell * VOXELS_PER_DEPTH / params.contact_depth - 1e-9))
    return per_cell, cell / per_cell


def dense_voxels(points_in_cells, cells, params: ContactParams):
    """The thinned copy of a cloud the fingers close on where it is dense: ``(keep, start)``,
    ``keep`` (n,) bool the first point of every voxel of :func:`closing_voxel` (``points_in_cells``
    (n, 3) in the cell order of the :class:`~normalgrasp.kernels.grid.CellGrid` ``cells``, whose
    cells keep the cloud's row order) and ``start`` the copy's cell starts; or None when no cell
    holds more than ``DENSE_OCCUPANCY`` points per kept one, for then no set of cells does."""
    from .kernels.closing import first_in_voxels

    keep = first_in_voxels(points_in_cells, cells, closing_voxel(cells.cell, params)[0])
    start = np.concatenate([[0], np.cumsum(keep)])[cells.start]
    if not np.any(np.diff(cells.start) > DENSE_OCCUPANCY * np.diff(start)):
        return None
    return keep, start


def max_contact_width(gripper, params: ContactParams) -> float:
    """The widest contact pair the gripper can still close on with a little play."""
    return gripper.max_opening - params.contact_depth


def close_fingers(points_world, normals_world, grid, samples_world, x, u, v, widths, gripper, params: ContactParams,
                  rotations: int, guessed=None):
    """Run the closing kernel; returns its :class:`~normalgrasp.kernels.closing.Closings`, the
    arrays ``(status, s_min, s_max, score, n_left, n_right, n_guessed)``, each of shape
    ``(samples, rotations, widths)``, and ``thinned`` (samples,). ``guessed`` (n,) bool marks the
    points guessed by completion.

    The cost of a sample grows with the points near its closing segment. Where the cloud is
    dense there (more than ``DENSE_OCCUPANCY`` points per voxel of :func:`closing_voxel`, about
    twice the density of a 1 mm depth camera's view), the fingers close on a thinned copy of the
    cloud, the first point of every voxel (``thinned`` says which samples): every dropped point
    lies in the voxel of a kept one, less than ``sqrt(3) contact_depth / 3`` (1.7 mm) from it, so
    a pad's first contact moves by less than the ``contact_depth`` its contact points span, onto
    the same patch of surface, whose normals the score averages. Elsewhere the closing is exact."""
    from .kernels.closing import CandidateFrames, CloudInCells, Closings, ClosingRule, close_fingers as kernel
    from .kernels.grid import CellGrid

    shape = (len(samples_world), rotations, len(widths))
    out = Closings(np.zeros(shape, dtype=np.int8), np.zeros(shape), np.zeros(shape), np.zeros(shape),
                   np.zeros(shape, dtype=np.int32), np.zeros(shape, dtype=np.int32), np.zeros(shape, dtype=np.int32),
                   np.zeros(len(samples_world), dtype=np.uint8))
    guessed = np.zeros(len(points_world), np.uint8) if guessed is None else np.asarray(guessed, np.uint8)
    cloud = CloudInCells(*grid.in_cell_order(points_world, normals_world, guessed))
    cells = grid.arrays()
    dense = dense_voxels(cloud.points, cells, params)
    thin, thin_cells = cloud, cells  # no cell is dense: a copy the kernel would never choose is not made
    if dense is not None:
        keep, start = dense
        thin = CloudInCells(*(np.ascontiguousarray(a[keep]) for a in cloud))
        thin_cells = CellGrid(cells.origin, cells.cell, cells.dims, start, np.arange(len(thin.points), dtype=np.int64))
    frames = CandidateFrames(np.ascontiguousarray(samples_world), x, u, v, rotations, np.asarray(widths, dtype=float))
    rule = ClosingRule(0.5 * gripper.pad_width, 0.5 * gripper.pad_height, params.contact_depth, params.contact_depth,
                       params.min_contact_width, max_contact_width(gripper, params), params.min_contact_points,
                       DENSE_OCCUPANCY)
    kernel(cloud, cells, thin, thin_cells, frames, rule, out)
    return out


def candidates_from_contacts(status, s_min, s_max, score, samples_world, x, u, v, gripper, params: ContactParams,
                             rotations: int, n_guessed=None, n_left=None, n_right=None) -> Candidates:
    """Poses of the candidates with status 0, centred between their contacts.

    Where completion's points are among the contacts, the score counts them as what they are, a
    guess. Samples are seen points, so the guessed points are the right pad's; the share of its
    contacts that were guessed, halved (each pad weighs half the score), is ``f``, and it weighs
    the similarity of a surface whose normal is unknown but faces the pad (uniform over that
    half sphere: ``1 - 1/e``): ``score = (1 - f) score + f (1 - 1/e)``. A mirrored normal matches its mirror image by
    construction; without this a grasp resting on guessed points reads about 0.99.
    """
    flat = np.flatnonzero(status.ravel() == 0)  # one flat index: cheaper than three
    lo, hi = s_min.ravel()[flat], s_max.ravel()[flat]
    i, jk = np.divmod(flat, status.shape[1] * status.shape[2])
    j, k = np.divmod(jk, status.shape[2])
    widths = hi - lo
    scores = score.ravel()[flat]
    fraction = np.zeros(len(flat))
    if n_guessed is not None:
        guessed_count = n_guessed.ravel()[flat].astype(float)
        if n_right is not None:  # the left pad starts at a seen sample: the guessed points are the right pad's
            fraction = 0.5 * np.minimum(1.0, guessed_count / np.maximum(1, n_right.ravel()[flat]))
        else:
            fraction = (guessed_count > 0).astype(float)
        if params.discount_guessed:
            scores = (1.0 - fraction) * scores + fraction * UNKNOWN_SIMILARITY
    guessed = fraction > 0
    clearance = np.where(guessed, params.completed_clearance, params.pregrasp_clearance)
    openings = np.minimum(widths + 2 * clearance, gripper.max_opening)
    return Candidates(widths, openings, scores, guessed, 0.5 * (lo + hi), i, j, k, np.zeros(len(flat)),
                      centre_offset(guessed, params), frames=(samples_world, x, u, v, rotations))


def required_rooms(guessed: np.ndarray, params: ContactParams) -> np.ndarray:
    """``(n, 2)`` the room (m) the left and the right pad need beside their contacts: ``min_room``
    beside a seen surface, ``min_room_guessed`` beside the right pad's guessed one."""
    guessed = np.asarray(guessed, bool)
    return np.stack([np.full(len(guessed), params.min_room),
                     np.where(guessed, params.min_room_guessed, params.min_room)], axis=1)


def centre_offset(guessed: np.ndarray, params: ContactParams) -> np.ndarray:
    """``(n,)`` how far (m) the grasp centre lies beyond the contacts' midpoint towards the right pad.

    Each pad first gets the room its contact needs (:func:`required_rooms`) and the rest of the
    opening is shared equally, so the centre moves by half the difference of the two needs: 1 mm
    with the defaults where the right pad's contact is guessed, 0 where both were seen. The seen
    contact is where the camera put it; the guessed one may lie farther out (completion's far
    side lies inside the object by a median 4.6-8.8 mm, ``benchmarks/completion_error.py``), and
    a symmetric gripper closing from this centre pushes the object by half the difference of the
    two rooms at most before both pads touch.
    """
    need = required_rooms(guessed, params)
    return 0.5 * (need[:, 1] - need[:, 0])


UNKNOWN_SIMILARITY = 1.0 - np.exp(-1.0)  # mean of exp(-(1 + cos t)) over the half sphere facing the pad


def close_at_depths(points_world, normals_world, grid, samples_world, x, u, v, widths, gripper, params: ContactParams,
                    rotations: int, sample, rotation, depth, guessed=None) -> Candidates:
    """Close the fingers of the pairs (``sample``, ``rotation``) with the hand drawn back by
    ``depth`` (m) along the approach; the candidates refer to the original samples and rotations."""
    none = Candidates(*(np.zeros(0, t) for t in (float, float, float, bool, float, np.int64, np.int64, np.int64, float,
                                                  float)),
                      frames=(samples_world, x, u, v, rotations))
    if not len(sample):
        return none
    y, z = rotation_basis(u[sample], v[sample], rotations, rotation)
    starts = np.ascontiguousarray(samples_world[sample] - depth[:, None] * z)
    xs = np.ascontiguousarray(x[sample])
    status, s_min, s_max, score, n_left, n_right, n_guessed, _ = close_fingers(
        points_world, normals_world, grid, starts, xs, np.ascontiguousarray(y), np.ascontiguousarray(z), widths,
        gripper, params, 1, guessed)
    pseudo = candidates_from_contacts(status, s_min, s_max, score, starts, xs, y, z, gripper, params, 1, n_guessed,
                                      n_left, n_right)
    rows = pseudo.sample
    return Candidates(pseudo.widths, pseudo.openings, pseudo.scores, pseudo.guessed, pseudo.shift, sample[rows],
                      rotation[rows], pseudo.width_index, depth[rows], pseudo.offset,
                      frames=(samples_world, x, u, v, rotations))


def close_one(points_world, sample_world, closing, y_axis, approach, width, gripper, params: ContactParams):
    """Close the fingers of one candidate with plain numpy (the kernel's reference twin).

    Returns ``(status, s_min, s_max, left, right)`` where ``left``/``right`` index the contact
    points of each pad in ``points_world``. ``s`` is measured along ``closing`` from the sample.
    """
    d = points_world - sample_world
    s, a, b = d @ closing, d @ y_axis, d @ approach
    inside = (s >= -params.contact_depth) & (s <= width) & (np.abs(a) <= 0.5 * gripper.pad_width) & (np.abs(b) <= 0.5 * gripper.pad_height)
    idx = np.flatnonzero(inside)
    empty = np.zeros(0, np.int64)
    if len(idx) == 0:
        return 1, 0.0, 0.0, empty, empty
    lo, hi = s[idx].min(), s[idx].max()
    reach = min(params.contact_depth, 0.5 * (hi - lo))  # a wall thinner than two patches: each pad its own half
    left = idx[s[idx] <= lo + reach]
    right = idx[s[idx] >= hi - reach]
    if hi - lo < params.min_contact_width:
        return 3, lo, hi, left, right
    if hi - lo > max_contact_width(gripper, params):
        return 4, lo, hi, left, right
    if min(len(left), len(right)) < params.min_contact_points:
        return 5, lo, hi, left, right
    return 0, lo, hi, left, right
