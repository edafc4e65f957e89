"""The production hand geometry, collision count, table test and closing against the independent
oracle in :mod:`normalgrasp.reference`: known answers from the thesis gripper's dimensions, a
point just inside and just outside every face, and many random grippers, poses and clouds."""

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from normalgrasp import reference
from normalgrasp.collision import (CollisionParams, clear_of_table, count_points_in_hand, hand_boxes, open_hand_boxes,
                                   pad_samples, palm_samples)
from normalgrasp.contacts import ContactParams, close_one
from normalgrasp.gripper import GripperGeometry, load_gripper
from normalgrasp.preprocess import Plane
from normalgrasp.spatial import build_grid

NEVER = 10**9  # a count limit never reached: exact counts


def random_gripper(rng) -> GripperGeometry:
    """A valid gripper of random dimensions; pads and finger bodies of different widths."""
    t = rng.uniform(0.004, 0.012)
    opening = rng.uniform(0.05, 0.12)
    return GripperGeometry(name="random", max_opening=opening, pad_width=rng.uniform(0.01, 0.03),
                           pad_height=rng.uniform(0.01, 0.04), finger_thickness=t, finger_depth=rng.uniform(0.008, 0.03),
                           finger_length=rng.uniform(0.015, 0.06),
                           palm_size=(opening + 2 * t + rng.uniform(0.0, 0.1), rng.uniform(0.03, 0.08),
                                      rng.uniform(0.04, 0.1)))


def random_params(rng) -> CollisionParams:
    return CollisionParams(approach_distance=rng.uniform(0.0, 0.15), sweep_tolerance=rng.uniform(0.0, 0.003),
                           plane_clearance=rng.uniform(0.0, 0.006), palm_margin=rng.uniform(0.0, 0.008),
                           finger_margin=rng.uniform(0.0, 0.006), pad_back_margin=rng.uniform(0.0, 0.006))


def random_grasps(rng, g, n):
    """``(widths, openings)``: contact widths the gripper closes on, openings from the width to the maximum."""
    widths = rng.uniform(0.01, g.max_opening - 0.003, n)
    openings = np.minimum(widths + 2 * rng.uniform(0.0, 0.03, n), g.max_opening)
    return widths, openings


def random_poses(rng, n):
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=int(rng.integers(1 << 31))).as_matrix()
    T[:, :3, 3] = rng.uniform(-0.3, 0.3, (n, 3))
    return T


def production_volumes(g, widths, openings, p, margins=True):
    """Production's collision boxes as ``(lo, hi)``, each ``(n, 3, 3)``: candidate, box, axis."""
    centres, halves = hand_boxes(g, widths, openings, p, margins=margins)
    return centres - halves, centres + halves


def oracle_volumes(g, widths, openings, p, margins=True):
    boxes = [reference.collision_volumes(g, w, o, p, margins) for w, o in zip(widths, openings)]
    lo = np.array([[b[name][0] for name in reference.VOLUMES] for b in boxes])
    hi = np.array([[b[name][1] for name in reference.VOLUMES] for b in boxes])
    return lo, hi


THESIS_AT_70MM = {  # docs/method.md: pads 17.5 x 17.5 mm, fingers 7.5 x 17.5 x 47.5 mm, palm 21 x 4 x 8 cm
    "pad_right": ([0.035, -0.00875, -0.00875], [0.0425, 0.00875, 0.00875]),
    "pad_left": ([-0.0425, -0.00875, -0.00875], [-0.035, 0.00875, 0.00875]),
    "finger_right": ([0.035, -0.00875, -0.05625], [0.0425, 0.00875, -0.00875]),
    "finger_left": ([-0.0425, -0.00875, -0.05625], [-0.035, 0.00875, -0.00875]),
    "palm": ([-0.105, -0.02, -0.13625], [0.105, 0.02, -0.05625]),
}


def test_the_five_boxes_of_the_thesis_gripper_and_production_agrees():
    g = GripperGeometry()
    oracle = reference.parts(g, 0.07)
    for name, (lo, hi) in THESIS_AT_70MM.items():
        assert_allclose(oracle[name][0], lo, atol=1e-12, err_msg=name)
        assert_allclose(oracle[name][1], hi, atol=1e-12, err_msg=name)
    rng = np.random.default_rng(0)
    presets = [load_gripper(name) for name in ("thesis", "short", "franka", "robotiq-2f85")]
    for g in presets + [random_gripper(rng) for _ in range(20)]:
        opening = rng.uniform(0.0, g.max_opening)
        oracle = reference.parts(g, opening)
        for name, (centre, size) in g.boxes(opening).items():
            assert_allclose(centre - 0.5 * size, oracle[name][0], atol=1e-12, err_msg=f"{g.name} {name}")
            assert_allclose(centre + 0.5 * size, oracle[name][1], atol=1e-12, err_msg=f"{g.name} {name}")


def test_the_collision_volumes_of_the_thesis_gripper_by_hand():
    """Width 5 cm, opening 7 cm, the default margins (5 mm palm, 3 mm finger and pad back),
    2 mm sweep tolerance, 10 cm approach: numbers worked out from the dimensions."""
    g, p = GripperGeometry(), CollisionParams()
    want = {
        # from the contact + 2 mm (27 mm) out to the open finger's back (42.5 mm) + 3 mm; 3 mm beside
        # the 17.5 mm finger, from the palm's face (-56.25 mm) to the fingertip (8.75 mm) + 3 mm
        "finger_right": ([0.027, -0.01175, -0.05625], [0.0455, 0.01175, 0.01175]),
        "finger_left": ([-0.0455, -0.01175, -0.05625], [-0.027, 0.01175, 0.01175]),
        # the 21 x 4 x 8 cm palm extended 10 cm back, grown by 5 mm
        "palm": ([-0.110, -0.025, -0.24125], [0.110, 0.025, -0.05125]),
    }
    oracle = reference.collision_volumes(g, 0.05, 0.07, p)
    lo, hi = production_volumes(g, np.array([0.05]), np.array([0.07]), p)
    for b, name in enumerate(reference.VOLUMES):
        assert_allclose(oracle[name][0], want[name][0], atol=1e-12, err_msg=name)
        assert_allclose(oracle[name][1], want[name][1], atol=1e-12, err_msg=name)
        assert_allclose(lo[0, b], want[name][0], atol=1e-12, err_msg=name)
        assert_allclose(hi[0, b], want[name][1], atol=1e-12, err_msg=name)
    bare = reference.collision_volumes(g, 0.05, 0.07, p, margins=False)
    assert_allclose(bare["finger_right"][0], [0.027, -0.00875, -0.05625], atol=1e-12)
    assert_allclose(bare["finger_right"][1], [0.0425, 0.00875, 0.00875], atol=1e-12)
    assert_allclose(bare["palm"][0], [-0.105, -0.02, -0.23625], atol=1e-12)


@pytest.mark.parametrize("margins", [True, False])
def test_production_boxes_are_the_oracle_volumes_for_random_grippers(margins):
    rng = np.random.default_rng(1)
    for _ in range(40):
        g, p = random_gripper(rng), random_params(rng)
        widths, openings = random_grasps(rng, g, 25)
        got, want = production_volumes(g, widths, openings, p, margins), oracle_volumes(g, widths, openings, p, margins)
        assert_allclose(got[0], want[0], atol=1e-12)
        assert_allclose(got[1], want[1], atol=1e-12)


def test_production_open_hand_is_the_oracle_open_hand():
    rng = np.random.default_rng(2)
    for _ in range(20):
        g, p = random_gripper(rng), random_params(rng)
        openings = rng.uniform(0.02, g.max_opening, 10)
        centres, halves = open_hand_boxes(g, openings, p)
        for n, o in enumerate(openings):
            oracle = reference.open_hand_volumes(g, o, p)
            for b, name in enumerate(reference.VOLUMES):
                assert_allclose(centres[n, b] - halves[n, b], oracle[name][0], atol=1e-12, err_msg=name)
                assert_allclose(centres[n, b] + halves[n, b], oracle[name][1], atol=1e-12, err_msg=name)


def face_probes(box, rng, offset):
    """One point on each of the six faces of ``box`` (away from its edges), moved ``offset`` (m)
    out of the box (negative: into it): ``(6, 3)`` gripper frame."""
    lo, hi = box
    probes = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            p = lo + rng.uniform(0.1, 0.9, 3) * (hi - lo)
            p[axis] = (hi if sign > 0 else lo)[axis] + sign * offset
            probes.append(p)
    return np.array(probes)


@pytest.mark.parametrize("gripper", ["thesis", "short", "random"])
def test_a_point_just_inside_each_face_of_each_volume_counts_and_just_outside_does_not(gripper):
    rng = np.random.default_rng(3)
    g = random_gripper(rng) if gripper == "random" else load_gripper(gripper)
    no_margins = CollisionParams(palm_margin=0.0, finger_margin=0.0, pad_back_margin=0.0)
    for p in (CollisionParams(), no_margins, random_params(rng)):
        width, opening = 0.04, min(0.065, g.max_opening)
        pose = random_poses(rng, 1)
        centres, halves = hand_boxes(g, np.array([width]), np.array([opening]), p)
        oracle = reference.collision_volumes(g, width, opening, p)
        for b, name in enumerate(reference.VOLUMES):
            for offset, count in ((-1e-7, 1), (1e-7, 0)):  # 0.1 um: well above rounding, far below any dimension
                for probe in face_probes(oracle[name], rng, offset):
                    world = (pose[0, :3, :3] @ probe + pose[0, :3, 3])[None]
                    assert reference.inside(reference.to_gripper(world, pose[0]), oracle[name])[0] == bool(count)
                    got = count_points_in_hand(world, build_grid(world, 0.01), pose, centres[:, [b]], halves[:, [b]], NEVER)
                    assert got[0] == count, (name, probe, offset)


@pytest.mark.parametrize("margins", [True, False])
def test_production_counts_points_in_the_hand_as_the_oracle_does(margins):
    """Random grippers, margins, poses; clouds crowded around each hand so that many points lie
    near a face; grids of cells smaller and larger than the boxes."""
    rng = np.random.default_rng(4)
    for trial in range(6):
        g, p = random_gripper(rng), random_params(rng)
        n = 60
        widths, openings = random_grasps(rng, g, n)
        poses = random_poses(rng, n)
        clouds = []
        for T, w, o in zip(poses, widths, openings):
            lo, hi = reference.hull(*reference.collision_volumes(g, w, o, p).values())
            local = rng.uniform(lo - 0.005, hi + 0.005, (400, 3))
            clouds.append(local @ T[:3, :3].T + T[:3, 3])
        points = np.concatenate(clouds)
        centres, halves = hand_boxes(g, widths, openings, p, margins=margins)
        want = [reference.points_in_volumes(points, T, reference.collision_volumes(g, w, o, p, margins))
                for T, w, o in zip(poses, widths, openings)]
        assert min(want) > 0
        for cell in (0.004, 0.02, 0.2):
            got = count_points_in_hand(points, build_grid(points, cell), poses, centres, halves, NEVER)
            assert got.tolist() == want, (trial, cell)
        limited = count_points_in_hand(points, build_grid(points, 0.02), poses, centres, halves, 3)
        assert np.array_equal(limited > 3, np.array(want) > 3)  # counting stops past the limit, the verdict does not change


def test_production_table_test_is_the_oracle_table_test():
    rng = np.random.default_rng(5)
    for _ in range(10):
        g, p = random_gripper(rng), random_params(rng)
        n = 300
        widths, openings = random_grasps(rng, g, n)
        normal = rng.normal(size=3)
        plane = Plane(normal / np.linalg.norm(normal), rng.uniform(-0.1, 0.1))
        poses = random_poses(rng, n)
        poses[:, :3, 3] += plane.normal * rng.uniform(0.0, 0.25, (n, 1))  # most hands near the plane, many above it
        want = [reference.clear_of_table(T, reference.collision_volumes(g, w, o, p, margins=False), plane, p)
                for T, w, o in zip(poses, widths, openings)]
        got = clear_of_table(poses, g, widths, openings, plane, p)
        assert 0.05 < np.mean(want) < 0.95
        assert got.tolist() == want


def test_the_table_clearance_by_hand():
    """A top-down thesis hand: its fingertips 8.75 mm below the grasp centre, the bare palm's face
    56.25 mm above it. The fingers need 3 mm of table, the palm 5 mm (its margin)."""
    g, p = GripperGeometry(), CollisionParams()
    table = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    down = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    for height, clear in ((0.00875 + 0.003 + 1e-7, True), (0.00875 + 0.003 - 1e-7, False)):
        T = np.eye(4)
        T[:3, :3], T[2, 3] = down, height
        assert reference.clear_of_table(T, reference.collision_volumes(g, 0.05, 0.07, p, margins=False), table, p) is clear
        assert clear_of_table(T[None], g, np.array([0.05]), np.array([0.07]), table, p)[0] == clear
    # closing vertical, approach horizontal: the 21 cm palm reaches 10.5 cm down and keeps 5 mm
    side = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    for height, clear in ((0.105 + 0.005 + 1e-7, True), (0.105 + 0.005 - 1e-7, False)):
        T = np.eye(4)
        T[:3, :3], T[2, 3] = side, height
        assert clear_of_table(T[None], g, np.array([0.05]), np.array([0.07]), table, p)[0] == clear
        assert reference.clear_of_table(T, reference.collision_volumes(g, 0.05, 0.07, p, margins=False), table, p) is clear


def test_palm_and_pad_samples_fill_the_oracle_boxes():
    rng = np.random.default_rng(6)
    for g, p in [(GripperGeometry(), CollisionParams())] + [(random_gripper(rng), random_params(rng)) for _ in range(10)]:
        swept = reference.collision_volumes(g, 0.03, 0.05, p)["palm"]  # the palm grown by its margin, extended back
        samples = palm_samples(g, p)
        assert reference.inside(samples, swept).all()
        assert_allclose(samples.max(axis=0), swept[1], atol=1e-12)  # from the front face and corner to corner across
        assert_allclose(samples.min(axis=0)[:2], swept[0][:2], atol=1e-12)
        assert samples[:, 2].min() - swept[0][2] < 0.025  # back along the sweep, every 2.5 cm
        widths = rng.uniform(0.01, g.max_opening, 5)
        pads = pad_samples(g, widths)
        for w, local in zip(widths, pads):
            pad = reference.parts(g, w)["pad_right"]  # the right pad at its contact
            assert reference.inside(local, pad).all()
            lo, hi = pad
            assert np.all(local.min(axis=0) - lo < 0.5 * (hi - lo)) and np.all(hi - local.max(axis=0) < 0.5 * (hi - lo))


def parallel_faces(gap, spacing=0.001, half=0.006, behind=()):
    """Two 12 x 12 mm faces of points normal to x, at x = 0 and x = ``gap``, plus points at
    x = each of ``behind`` on the axis; returns the points and the row of the sample (0, 0, 0)."""
    ys = np.arange(-half, half + 1e-9, spacing)
    gy, gz = np.meshgrid(ys, ys)
    face = np.c_[np.zeros(gy.size), gy.ravel(), gz.ravel()]
    points = np.vstack([face, face + [gap, 0, 0], np.reshape([[x, 0, 0] for x in behind], (-1, 3))])
    return points, int(np.flatnonzero(np.all(np.abs(points) < 1e-12, axis=1))[0])


def test_closing_on_two_parallel_faces_by_hand():
    g, c = GripperGeometry(), ContactParams()
    axes = np.eye(3)
    points, sample = parallel_faces(0.05)
    for close in (reference.close, close_one):
        status, lo, hi, left, right = close(points, points[sample], *axes, 0.06, g, c)
        assert (status, lo, hi) == (0, 0.0, pytest.approx(0.05)) and len(left) == len(right) == 169
        assert close(points, points[sample], *axes, 0.04, g, c)[0] == 3  # the far face is beyond 4 cm: one face only
        # a point 2 mm behind the sample is within contact_depth (3 mm) outside it: the left pad stops there
        behind, row = parallel_faces(0.05, behind=(-0.002,))
        status, lo, hi, left, _ = close(behind, behind[row], *axes, 0.06, g, c)
        assert status == 0 and lo == pytest.approx(-0.002) and len(left) == 170
        beyond, row = parallel_faces(0.05, behind=(-0.004,))  # 4 mm behind: outside the closing range
        assert close(beyond, beyond[row], *axes, 0.06, g, c)[1] == 0.0
        wide, row = parallel_faces(0.0985)  # wider than 10 cm less 3 mm of play
        assert close(wide, wide[row], *axes, 0.1, g, c)[0] == 4
        sparse, row = parallel_faces(0.05, spacing=0.006)  # 3 x 3 points a face: enough; 2 x 2 are not
        assert close(sparse, sparse[row], *axes, 0.06, g, c)[0] == 0
        assert close(sparse, sparse[row], *axes, 0.06, g, dataclasses.replace(c, min_contact_points=10))[0] == 5
        assert close(points + [0, 0.02, 0], points[sample], *axes, 0.06, g, c)[0] == 1  # the faces beside the pads


def test_production_closing_is_the_oracle_closing_on_random_clouds():
    rng = np.random.default_rng(7)
    c = ContactParams()
    outcomes = set()
    for _ in range(300):
        g = random_gripper(rng)
        centres = rng.uniform(-0.06, 0.06, (4, 3))
        points = (centres[:, None] + rng.normal(0, 0.01, (4, 150, 3))).reshape(-1, 3)
        sample = points[rng.integers(len(points))] if rng.random() < 0.8 else rng.uniform(-0.06, 0.06, 3)
        R = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
        width = rng.uniform(0.01, g.max_opening)
        want = reference.close(points, sample, *R.T, width, g, c)
        got = close_one(points, sample, *R.T, width, g, c)
        assert got[0] == want[0] and got[1:3] == pytest.approx(want[1:3], abs=1e-12)
        assert np.array_equal(np.sort(got[3]), np.sort(want[3])) and np.array_equal(np.sort(got[4]), np.sort(want[4]))
        outcomes.add(want[0])
    assert outcomes == {0, 1, 3, 4, 5}


def test_the_score_of_matching_and_opposed_normals():
    closing = np.array([1.0, 0.0, 0.0])
    facing = np.tile([[-1.0, 0.0, 0.0]], (5, 1))  # the left pad's contacts face it (their outward normal is -x)
    assert reference.score(facing, -facing, closing) == pytest.approx(1.0)
    assert reference.score(-facing, facing, closing) == pytest.approx(np.exp(-2.0))  # both facing away
    side = np.tile([[0.0, 1.0, 0.0]], (3, 1))  # perpendicular: exp(-1) on that pad
    assert reference.score(facing, side, closing) == pytest.approx(0.5 * (1 + np.exp(-1.0)))


@pytest.mark.parametrize("rotations", [12, 7])
def test_the_closing_kernel_is_the_oracle_on_random_clouds_and_grippers(rotations):
    """Statuses (the same-contacts rule of the sweep included), contact widths and scores of every
    (sample, rotation, width); square pads too, whose kernel closes a quarter of the footprints."""
    from normalgrasp.contacts import candidates_from_contacts, close_fingers
    from normalgrasp.sampling import SamplingParams, candidate_frames

    rng = np.random.default_rng(8)
    c = ContactParams()
    for trial in range(4):
        g = random_gripper(rng)
        if trial % 2:
            g = dataclasses.replace(g, pad_height=g.pad_width)
        centres = rng.uniform(-0.05, 0.05, (5, 3))
        points = (centres[:, None] + rng.normal(0, 0.012, (5, 400, 3))).reshape(-1, 3)
        normals = rng.normal(size=points.shape)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        samples = points[rng.choice(len(points), 15, replace=False)]
        x, u, v = candidate_frames(-normals[rng.choice(len(points), 15)], np.array([0.0, 0.0, 1.0]), rotations, rng)
        widths = SamplingParams().resolved_widths(g.max_opening)
        grid = build_grid(points, 0.01)
        status, lo, hi, score, *_ = close_fingers(points, normals, grid, samples, x, u, v, widths, g, c, rotations)
        want = reference.evaluate(points, normals, samples, x, u, v, widths, g, c, CollisionParams(), None, rotations)
        assert np.array_equal(status.reshape(-1, len(widths)), want["status"]), trial
        fast = candidates_from_contacts(status, lo, hi, score, samples, x, u, v, g, c, rotations)
        assert len(fast) == len(want["widths"]) > 0
        assert_allclose(fast.widths, want["widths"], atol=1e-12)
        assert_allclose(fast.scores, want["scores"], atol=1e-9)
        assert_allclose(fast.grasps2world, want["grasps2world"], atol=1e-12)


@pytest.mark.parametrize("gap_mm", [2.5, 4.0, 5.5])
def test_a_thin_wall_is_pinched_each_pad_on_its_own_face_by_the_kernel_and_the_oracle(gap_mm):
    """Two faces of a wall thinner than two contact depths (6 mm): each pad touches its own face
    (the points of its half of the gap), so facing normals score near 1, and the kernel agrees."""
    from normalgrasp.contacts import candidates_from_contacts, close_fingers
    from normalgrasp.sampling import SamplingParams

    g, c = GripperGeometry(), ContactParams(min_contact_width=0.002)
    rng = np.random.default_rng(3)
    gap = gap_mm / 1000
    points, _ = parallel_faces(gap, half=0.012)
    points = points + rng.normal(0.0, 0.0002, points.shape)
    normals = np.where(points[:, :1] < gap / 2, [[-1.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]])  # outward, each face
    near = np.flatnonzero((points[:, 0] < gap / 2) & (np.abs(points[:, 1]) < 0.003) & (np.abs(points[:, 2]) < 0.003))
    samples = points[near[:5]]
    x = np.tile([1.0, 0.0, 0.0], (5, 1))
    u, v = np.tile([0.0, 1.0, 0.0], (5, 1)), np.tile([0.0, 0.0, 1.0], (5, 1))
    widths = SamplingParams().resolved_widths(g.max_opening)
    grid = build_grid(points, 0.01)
    status, lo, hi, score, *_ = close_fingers(points, normals, grid, samples, x, u, v, widths, g, c, 4)
    want = reference.evaluate(points, normals, samples, x, u, v, widths, g, c, CollisionParams(), None, 4)
    assert np.array_equal(status.reshape(-1, len(widths)), want["status"])
    fast = candidates_from_contacts(status, lo, hi, score, samples, x, u, v, g, c, 4)
    assert len(fast) == len(want["widths"]) > 0
    assert_allclose(fast.widths, want["widths"], atol=1e-12)
    assert_allclose(fast.scores, want["scores"], atol=1e-9)
    assert_allclose(fast.widths, gap, atol=0.0015)  # the wall's thickness, within the faces' noise
    assert np.all(fast.scores > 0.95)  # each pad on its own face, none on the other's
    # with the default least width (8 mm) the same wall is not a grasp
    assert not (close_fingers(points, normals, grid, samples, x, u, v, widths, g, ContactParams(), 4)[0] == 0).any()


def test_contacts_closer_than_the_least_width_are_no_grasp():
    g, c = GripperGeometry(), ContactParams(min_contact_width=0.002)
    points, sample = parallel_faces(0.0015)  # 1.5 mm: below min_contact_width (2 mm here)
    for close in (reference.close, close_one):
        assert close(points, points[sample], *np.eye(3), 0.06, g, c)[0] == 3
        wall, row = parallel_faces(0.0025)
        status, lo, hi, left, right = close(wall, wall[row], *np.eye(3), 0.06, g, c)
        assert status == 0 and len(left) == len(right) == 169  # each pad its own face of a 2.5 mm wall
