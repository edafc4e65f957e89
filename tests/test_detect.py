"""Known-answer tests of the detector on synthetic scenes."""

import json

import numpy as np
import pytest
from conftest import random_rigid

from normalgrasp import detect, reference, scenes
from normalgrasp.collision import above_plane, clear_of_table, count_points_in_hand, hand_boxes
from normalgrasp.config import DetectorConfig, load_config
from normalgrasp.contacts import UNKNOWN_SIMILARITY
from normalgrasp.frames import grasps2world_from_axes
from normalgrasp.preprocess import Plane
from normalgrasp.spatial import build_grid

VIEW = [0.5, 0.0, 0.6]


def box_result(size=(0.05, 0.07, 0.10), **kw):
    points, normals = scenes.box_on_table(size)
    return detect(points, normals, viewpoint_world=VIEW, **kw)


def test_box_grasped_across_parallel_faces_with_its_thickness():
    result = box_result()
    assert len(result) == 10
    closing = result.grasps2world[:, :3, 0]
    # closing axis along the box's x (5 cm) or y (7 cm) faces, width at contact = that thickness
    along_x = np.abs(closing[:, 0]) > 0.99
    along_y = np.abs(closing[:, 1]) > 0.99
    assert np.all(along_x | along_y)
    assert np.all(np.abs(result.widths[along_x] - 0.05) < 0.005)
    assert np.all(np.abs(result.widths[along_y] - 0.07) < 0.005)
    assert result.scores[0] > 0.9 and np.all(result.scores > 0.9)
    # contacts lie on the two faces, the centre between them
    contacts = result.contacts_world
    mid = contacts.mean(axis=1)
    assert np.allclose(mid, result.grasps2world[:, :3, 3], atol=0.003)
    assert np.allclose(np.linalg.norm(contacts[:, 1] - contacts[:, 0], axis=1), result.widths, atol=0.004)


def test_single_view_can_with_estimated_normals_is_grasped_across_its_diameter():
    import open3d as o3d

    can = o3d.geometry.TriangleMesh.create_cylinder(0.035, 0.12, resolution=96).translate((0.0, 0.0, 0.06))
    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.01).translate((-0.4, -0.4, -0.01))
    camera2world = scenes.look_at([0.6, 0.0, 0.45], [0.0, 0.0, 0.06])
    points = scenes.render_depth([can, table], camera2world, noise_at_1m=0.001, rng=0)
    result = detect(points, camera2world=camera2world)
    assert len(result) == 10
    # one view never shows both ends of a diameter: completion guesses the far side, and a grasp
    # whose far pad rests on guessed points scores as a guess (docs/method.md, departure 16): the
    # seen pad's half matches (> 0.9), the guessed half weighs 1 - 1/e
    assert result.guessed_contacts.all()
    assert np.all(result.scores <= 0.5 * (1 + UNKNOWN_SIMILARITY) + 1e-9)
    assert np.all(result.scores > 0.5 * (0.9 + UNKNOWN_SIMILARITY))
    assert np.all(np.abs(result.widths - 0.07) < 0.005)
    assert np.all(np.abs(result.grasps2world[:, 2, 0]) < 0.3)  # closing roughly horizontally, across the can
    assert np.all(np.linalg.norm(result.grasps2world[:, :2, 3], axis=1) < 0.005)  # through its axis
    assert np.all((0.0 < result.grasps2world[:, 2, 3]) & (result.grasps2world[:, 2, 3] < 0.12))  # between table and top
    radial = np.linalg.norm(result.contacts_world[:, :, :2], axis=2)  # the contacts lie on the 3.5 cm mantle
    assert np.all(np.abs(radial[:, 0] - 0.035) < 0.002) and np.all(np.abs(radial[:, 1] - 0.035) < 0.004)
    span = np.linalg.norm(result.contacts_world[:, 1] - result.contacts_world[:, 0], axis=1)
    assert np.allclose(span, result.widths, atol=0.003)  # on opposite sides, a width apart


def test_plane_alone_gives_no_grasp_and_says_why():
    points, normals = scenes.plane_surface(0.4, 0.004)
    result = detect(points, normals, viewpoint_world=VIEW)
    assert len(result) == 0
    assert "no object" in result.reason and "table" in result.reason





def box_and_moved_copy(rng):
    """A noisy 5 x 7 x 10 cm box on a table, a random rigid motion T, the box moved by T."""
    points, normals = scenes.box_on_table((0.05, 0.07, 0.10), spacing=0.003)
    points = points + rng.normal(0, 0.0003, points.shape)  # no exact ties for the samplers and ranking to break
    normals = normals + rng.normal(0, 0.05, normals.shape)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    T = random_rigid(rng)
    return (points, normals), T, (points @ T[:3, :3].T + T[:3, 3], normals @ T[:3, :3].T)


@pytest.mark.parametrize("sampling", [{}, {"samples": 600, "method": "fps"}])  # Poisson-disk (the default), FPS
def test_rigid_motion_moves_the_grasps(rng, sampling):
    cloud, T, moved = box_and_moved_copy(rng)
    # without the robustness stage the ranking is exact
    config = DetectorConfig().replace(sampling=sampling, robustness={"perturbations": 0}, ranking={"spread_radius": 0.0})
    a = detect(*cloud, config, viewpoint_world=VIEW)
    b = detect(*moved, config, viewpoint_world=T[:3, :3] @ VIEW + T[:3, 3])
    assert len(a) == len(b) == 10
    assert np.allclose(a.scores, b.scores, atol=1e-6)
    assert np.allclose(a.widths, b.widths, atol=1e-6)
    assert np.allclose(T @ a.grasps2world, b.grasps2world, atol=1e-3)  # the RANSAC plane (up axis) differs in the last digits


def test_rigid_motion_moves_the_robust_grasps(rng):
    # the hidden space's bins follow the table's vertical, the guessed sides' cells the camera:
    # the whole detector, perturbations and guesses included, moves with the scene
    cloud, T, moved = box_and_moved_copy(rng)
    config = DetectorConfig()
    a = detect(*cloud, config, viewpoint_world=VIEW)
    b = detect(*moved, config, viewpoint_world=T[:3, :3] @ VIEW + T[:3, 3])
    assert len(a) == len(b) == 10
    assert np.allclose(a.robust_scores, b.robust_scores, atol=1e-6)
    assert np.allclose(T @ a.grasps2world, b.grasps2world, atol=1e-3)


def test_box_wider_than_opening_has_no_grasp_across_that_axis():
    result = box_result((0.04, 0.14, 0.08))
    assert len(result) > 0
    closing = result.grasps2world[:, :3, 0]
    assert np.all(np.abs(closing[:, 1]) < 0.5)  # never across the 14 cm
    assert np.all(np.abs(result.widths - 0.04) < 0.005)


def test_collision_tolerance_rejects_more_than_three_points_in_the_palm():
    config = DetectorConfig()
    g, p = config.gripper, config.collision
    pose = grasps2world_from_axes([[0.0, 0.0, 0.3]], [[1.0, 0.0, 0.0]], [[0.0, 0.0, -1.0]])
    widths, openings = np.array([0.05]), np.array([0.07])
    centres, halves = hand_boxes(g, widths, openings, p)
    palm_centre_world = pose[0, :3, :3] @ centres[0, 0] + pose[0, :3, 3]
    base = np.array([[0.5, 0.5, 0.5], [-0.5, 0.4, 0.5]])  # far away, outside

    def count(n_inside):
        pts = np.concatenate([base, palm_centre_world + 0.001 * np.arange(n_inside)[:, None]])
        return count_points_in_hand(pts, build_grid(pts, 0.01), pose, centres, halves, p.max_points)[0]

    assert count(3) == 3 and count(3) <= p.max_points  # the thesis's tolerance: 3 points are allowed
    assert count(4) > p.max_points


def test_plane_constraint_rejects_a_finger_below_the_table():
    config = DetectorConfig()
    g, p = config.gripper, config.collision
    table = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    widths, openings = np.array([0.03, 0.03]), np.array([0.05, 0.05])
    centres, halves = hand_boxes(g, widths, openings, p)
    # from above with the pads 2 cm up: fingertips at 2 cm - 8.75 mm, clear. From the side 1 cm up: the palm dips below.
    poses = grasps2world_from_axes([[0, 0, 0.02], [0, 0, 0.01]], [[1, 0, 0], [1, 0, 0]], [[0, 0, -1], [0, 1, 0]])
    ok = above_plane(poses, centres, halves, table, p.plane_clearance)
    assert ok.tolist() == [True, False]


def test_same_seed_same_output_bytes():
    a = box_result(config=DetectorConfig(seed=3))
    b = box_result(config=DetectorConfig(seed=3))
    assert json.dumps(a.to_dict(timing=False)) == json.dumps(b.to_dict(timing=False))


def test_gripper_presets_cap_the_width():
    from normalgrasp.gripper import load_gripper

    square = scenes.box_on_table((0.09, 0.09, 0.10))  # 9 cm across both ways
    wide = detect(*square, viewpoint_world=VIEW)  # the thesis gripper opens 10 cm
    assert len(wide) == 10 and np.all(np.abs(wide.widths - 0.09) < 0.005)
    for name in ("franka", "robotiq-2f85"):  # 8 and 8.5 cm
        g = load_gripper(name)
        assert len(detect(*square, DetectorConfig(gripper=g), viewpoint_world=VIEW)) == 0
        result = box_result((0.05, 0.09, 0.10), config=DetectorConfig(gripper=g))
        assert len(result) > 0
        # 9 cm is wider than both: every antipodal grasp closes across the 5 cm faces
        assert np.abs(result.widths[0] - 0.05) < 0.005
        antipodal = result.friction_cone >= 0.5
        assert antipodal.sum() >= 3 and np.all(np.abs(result.widths[antipodal] - 0.05) < 0.005)


@pytest.mark.parametrize("pad, rotations", [
    (None, 12),  # square pad: the kernel closes 3 of the 12 footprints and copies the rest
    ((0.022, 0.012), 12),  # rectangular pad: 6 of 12
    ((0.022, 0.012), 7),  # an odd count: no two footprints alike
])
def test_fast_path_agrees_with_reference(pad, rotations):
    import dataclasses

    from normalgrasp.contacts import candidates_from_contacts, close_fingers
    from normalgrasp.sampling import candidate_frames, desired_normals

    config = DetectorConfig()
    g = config.gripper if pad is None else dataclasses.replace(config.gripper, pad_width=pad[0], pad_height=pad[1])
    points, normals = scenes.box_on_table((0.05, 0.07, 0.10), spacing=0.004)
    rng = np.random.default_rng(1)
    points = points + rng.normal(0, 0.0003, points.shape)  # no point exactly on a box face
    pick = rng.choice(np.flatnonzero(points[:, 2] > 0.02), 40, replace=False)
    samples = points[pick]
    grid = build_grid(points, 0.01)
    x, u, v = candidate_frames(desired_normals(grid, points, normals, samples, 0.5 * g.pad_width), np.array([0, 0, 1.0]),
                               rotations, rng)
    widths = config.sampling.resolved_widths(g.max_opening)
    status, lo, hi, score, *_ = close_fingers(points, normals, grid, samples, x, u, v, widths, g, config.contacts, rotations)
    fast = candidates_from_contacts(status, lo, hi, score, samples, x, u, v, g, config.contacts, rotations)
    table = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    ref = reference.evaluate(points, normals, samples, x, u, v, widths, g, config.contacts, config.collision, table, rotations)
    assert np.array_equal(status.reshape(-1, len(widths)), ref["status"])
    assert len(fast) == len(ref["scores"]) > 50
    assert np.allclose(fast.scores, ref["scores"], atol=1e-6)
    assert np.allclose(fast.grasps2world, ref["grasps2world"], atol=1e-9)
    centres, halves = hand_boxes(g, fast.widths, fast.openings, config.collision)
    counts = count_points_in_hand(points, grid, fast.grasps2world, centres, halves, 10**9)
    assert np.array_equal(counts, ref["hand_points"])
    assert np.array_equal(clear_of_table(fast.grasps2world, g, fast.widths, fast.openings, table, config.collision),
                          ref["above_plane"])


def test_exhaustive_and_lazy_collision_keep_the_same_grasps():
    lazy = box_result()
    full = box_result(config=DetectorConfig().replace(collision={"exhaustive": True}))
    assert np.allclose(lazy.grasps2world, full.grasps2world)
    assert np.allclose(lazy.scores, full.scores)


def test_approach_cone_keeps_top_down_grasps_only():
    import math

    config = DetectorConfig().replace(collision={"approach_axis": (0.0, 0.0, -1.0), "approach_cone": math.radians(30)})
    result = box_result(config=config)
    assert len(result) > 0
    assert np.all(result.grasps2world[:, 2, 2] <= -math.cos(math.radians(30)) + 1e-9)


def test_approach_from_below_the_table_is_rejected():
    config = DetectorConfig()
    g, p = config.gripper, config.collision
    table = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    # a grasp 5 cm up on a box side, the hand coming up from below the table at 45 degrees
    approach = np.array([[0.0, 0.7071, 0.7071]])
    pose = grasps2world_from_axes([[0.0, 0.0, 0.05]], [[1.0, 0.0, 0.0]], approach)
    centres, halves = hand_boxes(g, np.array([0.05]), np.array([0.07]), p)
    assert not above_plane(pose, centres, halves, table, p.plane_clearance)[0]


def test_reachability_callback_filters_poses():
    def only_positive_y(poses):
        return poses[:, 1, 3] > 0

    result = box_result(reachable=only_positive_y)
    assert len(result) > 0 and np.all(result.grasps2world[:, 1, 3] > 0)


def test_two_boxes_each_get_grasps_with_no_cross_collision():
    # a 2 cm gap: the open finger (1 cm from its contact, 7.5 mm thick) fits in it, but not with its
    # 3 mm margin, so grasps with a finger in the gap must be rejected (without the collision test,
    # 6 of the 10 returned have points in the hand)
    centres = np.array([[-0.035, 0.0, 0.0], [0.035, 0.0, 0.0]])
    a_pts, a_n = scenes.box_surface((0.05, 0.05, 0.08), 0.002, centre=centres[0])
    b_pts, b_n = scenes.box_surface((0.05, 0.05, 0.08), 0.002, centre=centres[1])
    t_pts, t_n = scenes.plane_surface(0.5, 0.004)
    keep = (np.abs(t_pts[:, 1]) > 0.03) | (np.abs(np.abs(t_pts[:, 0]) - 0.035) > 0.03)
    points = np.concatenate([a_pts, b_pts, t_pts[keep]])
    normals = np.concatenate([a_n, b_n, t_n[keep]])
    config = DetectorConfig().replace(ranking={"per_object": True, "top_k": 5})
    result = detect(points, normals, config, viewpoint_world=VIEW)
    assert sorted(set(result.object_ids.tolist())) == [0, 1]
    assert np.sum(result.object_ids == 0) == 5 and np.sum(result.object_ids == 1) == 5
    for obj in (0, 1):  # each object is one box: both contacts of each of its grasps on that box's faces
        contacts = result.contacts_world[result.object_ids == obj].reshape(-1, 3)
        box = int(contacts[0, 0] > 0)
        off_box = np.abs(contacts[:, :2] - centres[box, :2]).max(axis=1)
        assert np.all(np.abs(off_box - 0.025) < 0.003), obj
    for pose, width, opening in zip(result.grasps2world, result.widths, result.openings):
        # the hand (the oracle's reading of its volumes, margins included) holds no point of either box
        volumes = reference.collision_volumes(config.gripper, width, opening, config.collision)
        assert reference.points_in_volumes(points, pose, volumes) <= config.collision.max_points


def test_occlusion_check_rejects_the_thesis_grasp_that_relies_on_the_unseen_back():
    import open3d as o3d

    from normalgrasp.collision import occluded_fraction
    from normalgrasp.completion import CompletionParams, FreeSpace
    from normalgrasp.io import make_cloud

    box = scenes.box_mesh((0.06, 0.16, 0.20))
    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.01).translate((-0.4, -0.4, -0.01))
    camera2world = scenes.look_at([-0.6, 0.0, 0.55], [0, 0, 0.1])  # sees the front (-x) face and the top
    points = scenes.render_depth([box, table], camera2world, noise_at_1m=0.001, rng=0)
    thesis = load_config("thesis")
    a = detect(points, camera2world=camera2world, config=thesis)
    assert len(a) > 0
    # its far pad rests on the top face's far edge: where it would go, the camera saw the box's top instead
    cloud = make_cloud(points, camera2world=camera2world)
    seen = FreeSpace(cloud.camera_position_world, cloud.points_world, CompletionParams())
    hidden = occluded_fraction(a.grasps2world[:1], a.widths[:1], thesis.gripper, seen, 0.002)
    assert hidden[0] > 0.9
    checked = detect(points, camera2world=camera2world, config=thesis.replace(collision={"max_occluded": 0.25}))
    assert len(checked) == 0 and "far pad in occluded space" in checked.rejected["reasons"]
    # with the unseen back completed, the grasps close across the 6 cm depth
    completed = detect(points, camera2world=camera2world)
    assert len(completed) > 0 and abs(completed.widths[0] - 0.06) < 0.01


def test_desired_normal_is_the_mean_normal_within_the_pad_radius():
    from scipy.spatial import cKDTree

    from normalgrasp.sampling import desired_normals

    rng = np.random.default_rng(3)
    points = rng.uniform(-0.05, 0.05, (4000, 3))
    normals = rng.normal(size=(4000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    samples = points[:200]
    got = desired_normals(build_grid(points, 0.01), points, normals, samples, 0.012)
    tree = cKDTree(points)
    want = np.array([normals[idx].sum(axis=0) for idx in tree.query_ball_point(samples, 0.012)])
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    assert np.allclose(got, want, atol=1e-9)


def test_two_touching_boxes_are_split_and_each_gets_grasps_with_no_cross_collision():
    import open3d as o3d

    short = scenes.box_mesh((0.06, 0.06, 0.08), centre=(0.0, -0.03, 0.0))  # the two boxes touch along y = 0
    tall = scenes.box_mesh((0.06, 0.06, 0.14), centre=(-0.02, 0.03, 0.0))
    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.01).translate((-0.4, -0.4, -0.01))
    camera2world = scenes.look_at([0.55, -0.25, 0.5], [0, 0, 0.06])
    points = scenes.render_depth([short, tall, table], camera2world, noise_at_1m=0.0015, rng=0)
    config = DetectorConfig().replace(ranking={"per_object": True, "top_k": 5})
    result = detect(points, camera2world=camera2world, config=config)
    seg = next(s for s in result.report if s["stage"] == "segmentation")
    assert seg["clusters"] == 1 and seg["objects"] == 2  # one DBSCAN cluster, cut along the concave crease
    merged = detect(points, camera2world=camera2world, config=config.replace(segmentation={"split": False}))
    assert set(merged.object_ids.tolist()) == {0}
    centres = result.grasps2world[:, :3, 3]
    on_tall = centres[:, 1] > 0
    for obj in (0, 1):  # each object's grasps are on one box, and both boxes get grasps
        assert np.sum(result.object_ids == obj) == 5
        assert len(set(on_tall[result.object_ids == obj].tolist())) == 1
    assert on_tall.any() and not on_tall.all()
    assert np.all(np.abs(result.widths - 0.06) < 0.006)  # across a box, never across both
    contact_y = result.contacts_world[:, :, 1]  # both contacts on the grasp's own box
    assert np.all(np.where(on_tall[:, None], contact_y > -0.002, contact_y < 0.002))


def test_default_sampling_keeps_samples_apart_and_covers_every_point():
    from scipy.spatial import cKDTree

    from normalgrasp.sampling import SamplingParams

    points, _ = scenes.box_surface((0.05, 0.07, 0.10), 0.001)
    params = SamplingParams()
    chosen = params.sample(points, np.random.default_rng(0))
    tree = cKDTree(points[chosen])
    assert tree.query(points)[0].max() <= params.spacing  # every point within spacing of a sample
    assert tree.query(points[chosen], k=2)[0][:, 1].min() > params.spacing  # no two samples closer
    assert np.array_equal(chosen, params.sample(points, np.random.default_rng(0)))  # seeded
    assert 0.05 * len(points) < len(chosen) < 0.5 * len(points)


def test_a_large_object_is_sampled_more_sparsely_and_a_small_one_is_not():
    from scipy.spatial import cKDTree

    from normalgrasp.sampling import SamplingParams

    big, _ = scenes.box_surface((0.16, 0.21, 0.06), 0.001)  # a cracker box at 1 mm: ~7,000 samples at 2 mm
    small, _ = scenes.box_surface((0.03, 0.03, 0.05), 0.001, centre=(0.3, 0.0, 0.0))  # ~1,300 samples
    points = np.vstack([big, small])
    objects = np.repeat([0, 1], [len(big), len(small)])
    params = SamplingParams()
    chosen = params.sample(points, np.random.default_rng(0), objects)
    on_big, on_small = chosen[objects[chosen] == 0], chosen[objects[chosen] == 1]
    # at most the limit, and not far under it: the spacing first grows by sqrt(samples / limit)
    # (samples on a surface fall as the spacing squared), then in 3 % steps
    assert 0.5 * params.max_per_object < len(on_big) <= params.max_per_object
    # a Poisson-disk set at one grown spacing s: every point within s of a sample, no two samples closer than s
    tree = cKDTree(points[on_big])
    reach, gap = tree.query(big)[0].max(), tree.query(points[on_big], k=2)[0][:, 1].min()
    assert params.spacing < gap and reach <= gap
    alone = params.sample(small, np.random.default_rng(5))
    assert abs(len(on_small) - len(alone)) < 0.05 * len(alone)  # the small box keeps its 2 mm
    assert cKDTree(points[on_small]).query(small)[0].max() <= params.spacing
    unlimited = params.sample(points, np.random.default_rng(0))  # without object ids: no limit
    assert np.sum(objects[unlimited] == 0) > 1.5 * params.max_per_object


def test_best_first_is_the_head_of_the_full_ranking_ties_included():
    from normalgrasp.ranking import best_first, score_order

    rng = np.random.default_rng(0)
    scores = np.round(rng.uniform(size=20_000), 2)  # about 200 candidates share each score
    for count in (1, 7, 256, 4096, 19_999, 20_000, 30_000):
        assert np.array_equal(best_first(scores, count), score_order(scores)[:count])


def test_voxel_index_numbers_voxels_as_a_sort_of_their_keys_does():
    from normalgrasp.spatial import voxel_index, voxel_keys

    rng = np.random.default_rng(0)
    points = rng.uniform(0, 0.3, (5000, 3))
    for size in (0.001, 0.01, 0.1):  # sparse keys (sorted) and dense keys (a table)
        inverse, count = voxel_index(points, size)
        keys, expected = np.unique(voxel_keys(points, size), return_inverse=True)
        assert count == len(keys) and np.array_equal(inverse, expected.ravel())


def test_the_scale_check_runs_on_the_region_of_interest_not_on_what_it_crops_away():
    from normalgrasp.errors import InputError

    points, normals = scenes.box_on_table(spacing=0.003)
    g = np.arange(-1.0, 1.0, 0.02)
    wall = np.stack(np.meshgrid(g, g + 1.0), axis=-1).reshape(-1, 2)  # 10,000 points 6 m behind the table
    wall = np.column_stack([np.full(len(wall), -6.0), wall])
    cluttered = np.concatenate([points, wall]), np.concatenate([normals, np.tile([1.0, 0.0, 0.0], (len(wall), 1))])
    with pytest.raises(InputError, match="spans 6 m"):  # without a region of interest the wall is part of the input
        detect(*cluttered, viewpoint_world=VIEW)
    config = DetectorConfig().replace(preprocess={"roi_min": (-0.3, -0.3, -0.1), "roi_max": (0.3, 0.3, 0.4)})
    result = detect(*cluttered, config, viewpoint_world=VIEW)
    alone = detect(points, normals, config, viewpoint_world=VIEW)
    assert len(result) == len(alone) == 10
    assert np.allclose(result.grasps2world, alone.grasps2world)


def test_a_cluster_preprocessing_rejects_is_an_obstacle_never_a_grasped_object():
    boxes = [scenes.box_surface((0.05, 0.07, 0.12), 0.002, centre=(x, 0.0, 0.0)) for x in (-0.13, 0.13)]
    slab = scenes.box_surface((0.04, 0.06, 0.03), 0.002, centre=(0.0, 0.0, 0.06), bottom=True)  # floats 6 cm up
    table = scenes.plane_surface(0.6, 0.004)
    free = (np.abs(np.abs(table[0][:, 0]) - 0.13) > 0.03) | (np.abs(table[0][:, 1]) > 0.04)
    points = np.concatenate([boxes[0][0], boxes[1][0], slab[0], table[0][free]])
    normals = np.concatenate([boxes[0][1], boxes[1][1], slab[1], table[1][free]])
    config = DetectorConfig().replace(ranking={"top_k": 5, "per_object": True})
    result = detect(points, normals, config, viewpoint_world=[0.0, 0.5, 0.6])
    assert result.report[1]["objects"] == 2  # the slab is in the boxes' bounding box, but no object: it floats
    centres = result.grasps2world[:, :3, 3]
    assert len(result) == 10 and sorted(result.object_ids) == [0] * 5 + [1] * 5
    assert np.all(np.abs(np.abs(centres[:, 0]) - 0.13) < 0.03)  # on a box, none on the slab between them
    assert np.all(np.sign(centres[:, 0]) == np.where(result.object_ids == 0, -1, 1))


def _single_view_box(yaw=0.4):
    import open3d as o3d

    from normalgrasp.frames import transform_points

    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.01).translate((-0.4, -0.4, -0.01))
    camera2world = scenes.look_at([0.5, 0.1, 0.6], [0.0, 0.0, 0.05])
    points = scenes.render_depth([scenes.box_mesh((0.05, 0.07, 0.10), yaw=yaw), table], camera2world, width=320,
                                 height=240, fx=262.5, fy=262.5, noise_at_1m=0.001, rng=0)
    return points, camera2world, transform_points(camera2world, points)


def test_input_normals_that_point_inwards_are_flipped_and_the_result_says_so():
    from normalgrasp.normals import NormalParams, estimate_normals

    _, camera2world, points_world = _single_view_box()
    normals = estimate_normals(points_world, camera2world[:3, 3], NormalParams())  # towards the camera: outward
    given = detect(points_world, normals, viewpoint_world=camera2world[:3, 3])
    inward = detect(points_world, -normals, viewpoint_world=camera2world[:3, 3])
    assert len(given) == 10 and not given.warnings
    assert len(inward) == 10 and np.array_equal(inward.grasps2world, given.grasps2world)
    assert len(inward.warnings) == 1 and "point into the objects" in inward.warnings[0]
    assert inward.report[2]["source"] == "input, flipped"


def test_inward_normals_of_a_complete_cloud_are_flipped_too():
    points, normals = scenes.box_on_table()
    config = DetectorConfig().replace(normals={"orientation": "outward"})
    given = detect(points, normals, config, viewpoint_world=VIEW)
    inward = detect(points, -normals, config, viewpoint_world=VIEW)
    assert len(given) == 10 and not given.warnings
    assert np.array_equal(inward.grasps2world, given.grasps2world) and "centroid" in inward.warnings[0]


def test_complete_cloud_normals_are_judged_against_each_objects_own_centroid():
    from normalgrasp.normals import NormalParams, orient_input

    # two complete boxes 30 cm apart (objects 1 and 2: no object 0), outward normals
    a, na = scenes.box_surface((0.05, 0.07, 0.10), 0.004, centre=(0.0, 0.0, 0.0), bottom=True)
    b, nb = scenes.box_surface((0.06, 0.06, 0.08), 0.004, centre=(0.3, 0.0, 0.0), bottom=True)
    points, normals = np.concatenate([a, b]), np.concatenate([na, nb])
    ids = np.r_[np.full(len(a), 1), np.full(len(b), 2)]
    params = NormalParams(orientation="outward")
    kept, warning = orient_input(points, normals, np.zeros(3), ids, params)
    assert warning is None and np.array_equal(kept, normals)
    flipped, warning = orient_input(points, -normals, np.zeros(3), ids, params)
    assert np.array_equal(flipped, normals) and "centroid" in warning


@pytest.mark.parametrize("origin,words", [
    ((0.0, 0.0, 0.0), ("behind the viewpoint",)),  # the world origin on the table, under the box
    ((-0.6, 0.0, 0.0), ("lies in the table plane",)),  # on the table's plane, off its edge (a robot's base)
    ((0.0, 0.0, -0.75), ("far side of the table plane",)),  # on the floor under the table
])
def test_a_world_frame_view_seen_from_where_no_camera_was_is_refused(origin, words):
    from normalgrasp.errors import InputError

    points_camera, camera2world, points_world = _single_view_box()
    seen = detect(points_camera, camera2world=camera2world)
    world2frame = points_world - np.asarray(origin)  # the same view, in a frame with its origin at ``origin``
    with pytest.raises(InputError, match="--viewpoint X Y Z") as refused:
        detect(world2frame)
    assert all(w in str(refused.value) for w in words), refused.value
    again = detect(world2frame, viewpoint_world=camera2world[:3, 3] - origin)
    assert len(seen) == len(again) == 10
    assert np.allclose(again.grasps2world[:, :3, 3] + origin, seen.grasps2world[:, :3, 3], atol=1e-9)
    assert np.allclose(again.grasps2world[:, :3, :3], seen.grasps2world[:, :3, :3], atol=1e-9)


def _closed_cylinder(radius=0.03, height=0.12, spacing=0.002):
    """Points on a closed cylinder (side and both caps) about the z axis, centred on the origin."""
    turn = np.linspace(0, 2 * np.pi, int(2 * np.pi * radius / spacing), endpoint=False)
    t, z = np.meshgrid(turn, np.arange(-height / 2, height / 2 + 1e-9, spacing))
    side = np.stack([radius * np.cos(t.ravel()), radius * np.sin(t.ravel()), z.ravel()], axis=1)
    g = np.arange(-radius, radius + 1e-9, spacing)
    disc = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    disc = disc[np.linalg.norm(disc, axis=1) <= radius]
    caps = [np.column_stack([disc, np.full(len(disc), s * height / 2)]) for s in (-1, 1)]
    return np.concatenate([side, *caps])


def test_a_complete_scan_centred_on_the_origin_is_refused_with_the_flags_that_grasp_it():
    from normalgrasp.errors import InputError

    points = _closed_cylinder()
    with pytest.raises(InputError, match="--no-table --complete"):
        detect(points)  # a single view from the origin, inside the can: every normal would point inwards
    config = DetectorConfig().replace(preprocess={"table": False}, normals={"orientation": "outward"})
    result = detect(points, config=config)
    assert len(result) == 10
    assert np.allclose(result.widths, 0.06, atol=0.003)  # across the diameter: the can is too tall to close on
    assert np.all(np.abs(result.grasps2world[:, 2, 0]) < 0.05)  # the closing axis is horizontal
    assert np.all(np.linalg.norm(result.grasps2world[:, :2, 3], axis=1) < 0.005)  # centred on the can's axis


def test_a_cloud_with_no_plane_under_it_is_refused_naming_no_table_and_complete(rng):
    from normalgrasp.errors import InputError

    sphere = rng.normal(size=(20_000, 3))
    sphere *= 0.25 / np.linalg.norm(sphere, axis=1, keepdims=True)  # no plane holds 5% of it: a 2 cm band holds 4%
    with pytest.raises(InputError, match="no table plane found.*--no-table.*--complete"):
        detect(sphere + [0.0, 0.0, 1.0])


def test_a_single_view_of_a_box_without_a_table_is_refused_naming_no_table():
    from normalgrasp.errors import InputError

    camera2world = scenes.look_at([0.35, 0.15, 0.45], [0.0, 0.0, 0.05])
    points = scenes.render_depth([scenes.box_mesh((0.05, 0.07, 0.10), yaw=0.3)], camera2world, noise_at_1m=0.001, rng=0)
    with pytest.raises(InputError, match="face of an object, not a table.*--no-table"):
        detect(points, camera2world=camera2world)  # its largest face was taken for the table, the others behind it
    result = detect(points, camera2world=camera2world, config=DetectorConfig().replace(preprocess={"table": False}))
    assert result.report[1]["objects"] == 1  # with --no-table: the box, whole


def _mushroom_view(elevation_deg: float, bar: bool = True, plate: float = 0.10):
    """A 60 x 60 x 40 mm block on the table, a 20 x 20 mm bar from its top up to 140 mm and a
    ``plate`` wide, 10 mm plate on the bar (a dumbbell standing on a plate, a lamp), seen from
    ``elevation_deg`` above the table: the plate hides the bar's upper part, so the plate's
    points are a cluster of their own whose lowest point is 140 mm up."""
    import open3d as o3d

    parts = [scenes.box_mesh((0.06, 0.06, 0.04)), scenes.box_mesh((plate, plate, 0.01), centre=(0, 0, 0.14))]
    if bar:
        parts.append(scenes.box_mesh((0.02, 0.02, 0.10), centre=(0, 0, 0.04)))
    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.01).translate((-0.4, -0.4, -0.01))
    e = np.radians(elevation_deg)
    camera2world = scenes.look_at([-0.8 * np.cos(e), 0.0, 0.8 * np.sin(e)], [0.02, 0.01, 0.03])
    return scenes.render_depth(parts + [table], camera2world, noise_at_1m=0.001, rng=0), camera2world


def _object_points(result) -> int:
    return next(s for s in result.report if s["stage"] == "preprocess")["object_points"]


@pytest.mark.parametrize("elevation", [35.0, 50.0])
def test_a_part_held_through_hidden_space_joins_the_object_that_holds_it(elevation):
    points, camera2world = _mushroom_view(elevation)
    world = points @ camera2world[:3, :3].T + camera2world[:3, 3]
    on_plate = int((world[:, 2] > 0.139).sum())
    result = detect(points, camera2world=camera2world)
    thesis = detect(points, camera2world=camera2world, config=DetectorConfig().replace(preprocess={"join_hidden": False}))
    report = next(s for s in result.report if s["stage"] == "preprocess")
    assert report["objects"] == 1 and report["joined_through_hidden_space"] == 1
    # the plate's points are the object's now (before: background, an obstacle only)
    assert _object_points(result) - _object_points(thesis) > 0.9 * on_plate
    assert _object_points(thesis) < 0.5 * _object_points(result)


def test_a_part_over_seen_empty_space_or_beside_a_hidden_drop_stays_background():
    # the plate alone over the block: the camera sees between them, nothing holds it there
    points, camera2world = _mushroom_view(35.0, bar=False)
    result = detect(points, camera2world=camera2world)
    assert "joined_through_hidden_space" not in result.report[1]
    assert _object_points(result) == _object_points(
        detect(points, camera2world=camera2world, config=DetectorConfig().replace(preprocess={"join_hidden": False})))
    # a box behind a taller one, its lower part hidden: it may stand on the table out of sight,
    # and a path to the front box through their hidden gap does not make them one object
    import open3d as o3d

    front, behind = scenes.box_mesh((0.10, 0.10, 0.15)), scenes.box_mesh((0.04, 0.04, 0.17), centre=(0.10, 0.0, 0.0))
    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.01).translate((-0.4, -0.4, -0.01))
    for elevation in (30.0, 40.0, 50.0):
        e = np.radians(elevation)
        camera2world = scenes.look_at([-0.8 * np.cos(e), 0.0, 0.8 * np.sin(e)], [0.02, 0.01, 0.07])
        points = scenes.render_depth([front, behind, table], camera2world, noise_at_1m=0.001, rng=0)
        result = detect(points, camera2world=camera2world)
        assert "joined_through_hidden_space" not in result.report[1], elevation
        centres = result.grasps2world[:, :3, 3]
        assert np.all(centres[:, 0] < 0.06), elevation  # every grasp on the front box
