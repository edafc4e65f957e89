"""An independent oracle of candidate evaluation: the hand's boxes, closing, score and collision
test, one candidate at a time, in plain numpy.

Written from the documentation (docs/method.md "The gripper frame and the boxes", departures
1-5 and 14; :mod:`normalgrasp.collision`'s module docstring and ``CollisionParams``), from the
gripper's raw dimensions, for clarity, not speed: every candidate transforms the whole cloud
into its gripper frame. It imports none of the geometry it checks (``collision``, ``contacts``,
``kernels``, ``gripper.Hand``), so the tests that compare the two (``tests/
test_reference.py``, ``tests/test_detect.py``, ``benchmarks/``) test the production code against a
second reading of the same rules, not against itself.

A box is ``(lo, hi)``, two ``(3,)`` arrays: its lowest and highest corner in the gripper frame
(origin midway between the contacts, at the centre of the pads; x closing, from the left pad to
the right; z approach, from the palm to the fingertips; metres). A point is inside when
``lo <= p <= hi`` on every axis (the faces belong to the box).
"""

from __future__ import annotations

import itertools

import numpy as np

SIDES = {"left": -1.0, "right": 1.0}
VOLUMES = ("palm", "finger_left", "finger_right")  # the collision volumes, in the order production uses


def box_corners(centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The 8 corners ``(8, 3)`` of an axis-aligned box of ``centre`` and half sizes ``half``, in its own frame."""
    signs = np.array(list(itertools.product((-1, 1), repeat=3)), dtype=float)
    return centre + signs * half


def parts(gripper, opening: float) -> dict:
    """The five boxes of the hand with the pads' inner faces ``opening`` (m) apart:
    ``name -> (lo, hi)``, gripper frame (docs/method.md, thesis 3.3.2).

    Each pad is ``finger_thickness`` thick along x, outward from its inner face at
    ``+-opening / 2``, ``pad_width`` across (y) and ``pad_height`` along the approach (z), centred
    on the origin. Each finger body has the pad's x extent, is ``finger_depth`` across and runs
    ``finger_length`` back from the pad to the palm. The palm, ``palm_size``, stands behind
    the finger bodies, centred on the approach axis.
    """
    t = gripper.finger_thickness
    tip = 0.5 * gripper.pad_height  # the pads' front edge
    pad_back = -tip
    palm_face = pad_back - gripper.finger_length
    px, py, pz = gripper.palm_size
    boxes = {"palm": (np.array([-0.5 * px, -0.5 * py, palm_face - pz]), np.array([0.5 * px, 0.5 * py, palm_face]))}
    for side, sign in SIDES.items():
        inner, outer = sign * 0.5 * opening, sign * (0.5 * opening + t)
        x_lo, x_hi = min(inner, outer), max(inner, outer)
        boxes[f"pad_{side}"] = (np.array([x_lo, -0.5 * gripper.pad_width, pad_back]),
                                np.array([x_hi, 0.5 * gripper.pad_width, tip]))
        boxes[f"finger_{side}"] = (np.array([x_lo, -0.5 * gripper.finger_depth, palm_face]),
                                   np.array([x_hi, 0.5 * gripper.finger_depth, pad_back]))
    return boxes


def hull(*boxes) -> tuple:
    """The smallest box holding every box of ``boxes``."""
    return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)


def collision_volumes(gripper, width: float, opening: float, params, margins: bool = True, offset: float = 0.0) -> dict:
    """What the collision test keeps free of points for a grasp of contact ``width`` commanded
    to ``opening`` (m), the grasp centre ``offset`` (m) beyond the contacts' midpoint towards the
    right pad: ``name -> (lo, hi)`` for :data:`VOLUMES`, gripper frame.

    * ``palm``: the palm and the path behind it the hand comes in along, ``approach_distance``
      back (departure 4);
    * ``finger_left``, ``finger_right``: the finger (body and pad, one box holding both) swept
      from the open hand in to the contact, whose inner face stops ``sweep_tolerance`` outside
      the contact (points there are the contact, not an obstacle);
    * with ``margins`` (departure 14): the palm grown by ``palm_margin`` on every side (it
      keeps that clearance from every point, ``CollisionParams``); each finger grown by
      ``finger_margin`` beside it (y) and ahead of the fingertip (z), and by ``pad_back_margin``
      behind the pad (outward x); never on its inner face, nor behind it towards the palm.
    """
    open_hand, closed = parts(gripper, opening), parts(gripper, width)
    palm_lo, palm_hi = open_hand["palm"]
    palm_lo = palm_lo - [0.0, 0.0, params.approach_distance]
    volumes = {"palm": (palm_lo, palm_hi.copy())}
    for side, sign in SIDES.items():
        lo, hi = hull(open_hand[f"pad_{side}"], open_hand[f"finger_{side}"], closed[f"pad_{side}"], closed[f"finger_{side}"])
        contact = sign * 0.5 * width - offset  # this pad's contact on the closing axis
        if sign > 0:
            lo[0] = contact + params.sweep_tolerance
        else:
            hi[0] = contact - params.sweep_tolerance
        volumes[f"finger_{side}"] = (lo, hi)
    if margins:
        m = params.palm_margin
        volumes["palm"] = (palm_lo - m, palm_hi + m)
        for side, sign in SIDES.items():
            lo, hi = volumes[f"finger_{side}"]
            lo, hi = lo - [0.0, params.finger_margin, 0.0], hi + [0.0, params.finger_margin, params.finger_margin]
            if sign > 0:
                hi[0] += params.pad_back_margin
            else:
                lo[0] -= params.pad_back_margin
            volumes[f"finger_{side}"] = (lo, hi)
    return volumes


def open_hand_volumes(gripper, opening: float, params) -> dict:
    """The hand on its way in (the robustness stage's test, departure 19): the palm extended
    back by ``approach_distance`` and each finger (body and pad) held open at ``opening``, no margins."""
    hand = parts(gripper, opening)
    palm_lo, palm_hi = hand["palm"]
    volumes = {"palm": (palm_lo - [0.0, 0.0, params.approach_distance], palm_hi)}
    for side in SIDES:
        volumes[f"finger_{side}"] = hull(hand[f"pad_{side}"], hand[f"finger_{side}"])
    return volumes


def table_clearances(params) -> dict:
    """How far (m) above the table plane each volume's lowest corner must stay (departures 5,
    14): the palm its margin, and never less than ``plane_clearance``; each finger ``plane_clearance``."""
    return {"palm": max(params.palm_margin, params.plane_clearance), "finger_left": params.plane_clearance,
            "finger_right": params.plane_clearance}


def inside(points_local: np.ndarray, box) -> np.ndarray:
    """``(n,)`` True where a point of ``points_local (n, 3)`` (gripper frame) lies in ``box``."""
    lo, hi = box
    return np.all((points_local >= lo) & (points_local <= hi), axis=1)


def to_gripper(points_world: np.ndarray, gripper2world: np.ndarray) -> np.ndarray:
    """``points_world (n, 3)`` in the frame of the pose ``gripper2world (4, 4)``."""
    return (np.asarray(points_world, dtype=float) - gripper2world[:3, 3]) @ gripper2world[:3, :3]


def points_in_volumes(points_world: np.ndarray, gripper2world: np.ndarray, volumes: dict) -> int:
    """How many points lie in the volumes, a point counted once per volume it is in (the
    volumes overlap where the palm's margin reaches the fingers; the kernel counts that way)."""
    local = to_gripper(points_world, gripper2world)
    return int(sum(inside(local, box).sum() for box in volumes.values()))


def lowest_height(gripper2world: np.ndarray, box, plane) -> float:
    """Height (m) above ``plane`` of the lowest corner of ``box`` at the pose ``gripper2world``."""
    lo, hi = box
    corners_local = box_corners(0.5 * (lo + hi), 0.5 * (hi - lo))
    corners_world = corners_local @ gripper2world[:3, :3].T + gripper2world[:3, 3]
    return float(np.min(corners_world @ np.asarray(plane.normal, dtype=float) + plane.offset))


def clear_of_table(gripper2world: np.ndarray, volumes: dict, plane, params) -> bool:
    """True where every volume keeps its :func:`table_clearances` above ``plane`` (None: no table)."""
    if plane is None:
        return True
    need = table_clearances(params)
    return all(lowest_height(gripper2world, box, plane) >= need[name] for name, box in volumes.items())


def close(points_world, sample_world, closing, y_axis, approach, width, gripper, params):
    """Close the fingers of one candidate (docs/method.md, choices 1-3).

    The left pad touches the sample; the fingers close on the points of the pads' footprint
    (``|y| <= pad_width / 2``, ``|z| <= pad_height / 2`` about the sample, in the axes given) that
    lie from ``contact_depth`` outside the sample to the nominal ``width`` along ``closing``: the
    left pad stops at the first, the right pad at the last, and each touches the points within
    ``contact_depth`` of where it stopped. Returns ``(status, s_left, s_right, left, right)``:
    ``s`` measured along ``closing`` from the sample, ``left``/``right`` the rows of the points
    each pad touches; status 1 nothing in the footprint, 3 contacts closer than
    ``min_contact_width``, 4 farther apart than the gripper closes on (its maximum opening less
    ``contact_depth`` of play), 5 fewer than ``min_contact_points`` under a pad, 0 a grasp.
    """
    offsets = np.asarray(points_world, dtype=float) - sample_world
    along, across, ahead = offsets @ closing, offsets @ y_axis, offsets @ approach
    between = ((along >= -params.contact_depth) & (along <= width)
               & (np.abs(across) <= 0.5 * gripper.pad_width) & (np.abs(ahead) <= 0.5 * gripper.pad_height))
    rows = np.flatnonzero(between)
    if len(rows) == 0:
        return 1, 0.0, 0.0, rows, rows
    s_left, s_right = float(along[rows].min()), float(along[rows].max())
    gap = s_right - s_left
    reach = min(params.contact_depth, 0.5 * gap)  # a wall thinner than two patches: each pad its own half
    left = rows[along[rows] - s_left <= reach]
    right = rows[s_right - along[rows] <= reach]
    if gap < params.min_contact_width:
        status = 3
    elif gap > gripper.max_opening - params.contact_depth:
        status = 4
    elif len(left) < params.min_contact_points or len(right) < params.min_contact_points:
        status = 5
    else:
        status = 0
    return status, s_left, s_right, left, right


def pad_similarities(left_normals_world, right_normals_world, closing_world) -> tuple:
    """Thesis eq. 3.2-3.4 per pad: each point's similarity ``exp(-|n_p + n_g|^2 / 2)`` to its pad's
    normal ``n_g`` (the left pad's +closing, the right pad's -closing), averaged over the pad's
    points: ``(left, right)``."""
    closing = np.asarray(closing_world, dtype=float)
    left = np.exp(-0.5 * np.sum((np.asarray(left_normals_world) + closing) ** 2, axis=1)).mean()
    right = np.exp(-0.5 * np.sum((np.asarray(right_normals_world) - closing) ** 2, axis=1)).mean()
    return float(left), float(right)


def score(left_normals_world, right_normals_world, closing_world) -> float:
    """Thesis eq. 3.5: the mean of the two pads' :func:`pad_similarities`."""
    return 0.5 * sum(pad_similarities(left_normals_world, right_normals_world, closing_world))


def facing(left_normals_world, right_normals_world, closing_world) -> bool:
    """Whether each pad's points are, on average, turned towards it by more than a face at 60
    degrees from it: both :func:`pad_similarities` above ``exp(-0.5)``. Contacts closer than two
    contact depths pinch a wall only then (not a corner or an edge)."""
    from .kernels.closing import FACING

    return min(pad_similarities(left_normals_world, right_normals_world, closing_world)) > FACING


def pose(centre_world, closing_world, approach_world) -> np.ndarray:
    """gripper2world ``(4, 4)``: rotation columns ``[closing, approach x closing, approach]``."""
    T = np.eye(4)
    T[:3, 0], T[:3, 2] = closing_world, approach_world
    T[:3, 1] = np.cross(approach_world, closing_world)
    T[:3, 3] = centre_world
    return T


def evaluate(points_world, normals_world, samples_world, x, u, v, widths, gripper, contact_params,
             collision_params, plane, rotations: int, pairs=None) -> dict:
    """Evaluate candidates (sample i, rotation j, every width k) for each ``(i, j)`` in ``pairs``
    (default: all). Returns arrays over the candidates that closed on two contacts: ``index``
    (n, 3) = (i, j, k), ``grasps2world``, ``widths``, ``openings``, ``scores``, ``hand_points``
    (points inside the hand, :func:`points_in_volumes`) and ``above_plane``; plus ``status``
    ``(len(pairs), len(widths))`` (2: the same contacts as a narrower width of the sweep).

    Rotation j turns the footprint about x by ``2 pi j / rotations`` from ``(u, v)``; the
    opening is the contact width plus twice ``pregrasp_clearance``, capped by the gripper.
    """
    if pairs is None:
        pairs = [(i, j) for i in range(len(samples_world)) for j in range(rotations)]
    out = {key: [] for key in ("index", "grasps2world", "widths", "openings", "scores", "hand_points", "above_plane")}
    status_all = np.zeros((len(pairs), len(widths)), dtype=np.int8)
    for row, (i, j) in enumerate(pairs):
        theta = 2.0 * np.pi * j / rotations
        y = np.cos(theta) * u[i] + np.sin(theta) * v[i]
        z = -np.sin(theta) * u[i] + np.cos(theta) * v[i]
        previous = None
        for k, w in enumerate(widths):
            status, lo, hi, left, right = close(points_world, samples_world[i], x[i], y, z, w, gripper, contact_params)
            if status == 1:
                status_all[row, k] = 1
                continue
            if previous is not None and hi == previous:
                status_all[row, k] = 2
                continue
            previous = hi
            if status == 0 and hi - lo < 2 * contact_params.contact_depth and not facing(
                    normals_world[left], normals_world[right], x[i]):
                status = 6
            status_all[row, k] = status
            if status != 0:
                continue
            width = hi - lo
            opening = min(width + 2 * contact_params.pregrasp_clearance, gripper.max_opening)
            T = pose(samples_world[i] + 0.5 * (lo + hi) * x[i], x[i], z)
            out["index"].append((i, j, k))
            out["grasps2world"].append(T)
            out["widths"].append(width)
            out["openings"].append(opening)
            out["scores"].append(score(normals_world[left], normals_world[right], x[i]))
            out["hand_points"].append(points_in_volumes(points_world, T, collision_volumes(gripper, width, opening,
                                                                                             collision_params)))
            bare = collision_volumes(gripper, width, opening, collision_params, margins=False)
            out["above_plane"].append(clear_of_table(T, bare, plane, collision_params))
    result = {key: np.array(val) for key, val in out.items()}
    result["status"] = status_all
    return result
