"""Known answers for what a real hand needs beyond the thesis's score: clearance, guessed
contacts, robustness to pose error, the depth search near the table, a spread top k."""

import numpy as np
import pytest

from normalgrasp import detect, scenes
from normalgrasp.collision import CollisionParams, count_points_in_hand, hand_boxes
from normalgrasp.config import DetectorConfig, load_config
from normalgrasp.contacts import UNKNOWN_SIMILARITY, ContactParams
from normalgrasp.frames import grasps2world_from_axes
from normalgrasp.gripper import GripperGeometry
from normalgrasp.robustness import RobustnessParams
from normalgrasp.robustness import evaluate as robustness
from normalgrasp.spatial import build_grid


def _grid_face(centre_local, half_x, half_y, spacing=0.001):
    """Points of a flat face normal to the gripper's z at ``centre_local``, gripper frame."""
    xs = np.arange(-half_x, half_x + 1e-9, spacing)
    ys = np.arange(-half_y, half_y + 1e-9, spacing)
    gx, gy = np.meshgrid(xs, ys)
    return np.c_[gx.ravel(), gy.ravel(), np.zeros(gx.size)] + centre_local


def test_palm_two_millimetres_from_a_face_is_rejected_with_a_5mm_margin_and_kept_with_none():
    g = GripperGeometry()
    pose = grasps2world_from_axes([[0.0, 0.0, 0.3]], [[1.0, 0.0, 0.0]], [[0.0, 0.0, -1.0]])
    # a box top between the open fingers, 2 mm in front of the palm's face (gripper z points at it)
    face_local = _grid_face([0.0, 0.0, g.palm_front_z + 0.002], 0.02, 0.015)
    face_world = face_local @ pose[0, :3, :3].T + pose[0, :3, 3]
    widths, openings = np.array([0.06]), np.array([0.08])
    counts = {}
    for margin in (0.005, 0.0):
        p = CollisionParams(palm_margin=margin)
        centres, halves = hand_boxes(g, widths, openings, p)
        counts[margin] = count_points_in_hand(face_world, build_grid(face_world, 0.01), pose, centres, halves, 10**6)[0]
    assert counts[0.005] > CollisionParams().max_points  # the palm keeps 5 mm: the face is in the way
    assert counts[0.0] == 0  # the bare palm passes 2 mm in front of it


def test_fingers_keep_their_margin_but_not_from_their_own_contacts():
    g = GripperGeometry()
    p = CollisionParams()
    centres, halves = hand_boxes(g, np.array([0.05]), np.array([0.07]), p)
    bare_c, bare_h = hand_boxes(g, np.array([0.05]), np.array([0.07]), p, margins=False)
    right_inner = centres[0, 2, 0] - halves[0, 2, 0]
    assert right_inner == pytest.approx(bare_c[0, 2, 0] - bare_h[0, 2, 0])  # the inner face stays at the contact
    assert halves[0, 2, 1] == pytest.approx(bare_h[0, 2, 1] + p.finger_margin)
    tip, bare_tip = centres[0, 2, 2] + halves[0, 2, 2], bare_c[0, 2, 2] + bare_h[0, 2, 2]
    assert tip == pytest.approx(bare_tip + p.finger_margin)
    assert halves[0, 0, 0] == pytest.approx(bare_h[0, 0, 0] + p.palm_margin)


def _box_view(size=(0.05, 0.07, 0.10), eye=(-0.55, 0.0, 0.45), **camera):
    """A box on a table, seen from ``eye``; ``camera``: :func:`scenes.render_depth`'s image size and focal lengths."""
    box = scenes.box_mesh(size)
    import open3d as o3d

    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.01).translate((-0.4, -0.4, -0.01))
    camera2world = scenes.look_at(eye, [0, 0, 0.05])
    return scenes.render_depth([box, table], camera2world, noise_at_1m=0.001, rng=0, **camera), camera2world


def test_a_far_pad_on_the_hidden_back_is_marked_guessed_and_scored_as_a_guess():
    points, camera2world = _box_view()  # the camera sees the -x face and the top; the +x face is hidden
    result = detect(points, camera2world=camera2world, config=DetectorConfig().replace(ranking={"top_k": 20}))
    along_sight = np.abs(result.grasps2world[:, 0, 0]) > 0.95  # closing across the 5 cm, towards the hidden face
    assert along_sight.any()
    assert result.guessed_contacts[along_sight].all()
    # one pad seen, one guessed: at most half the score can come from the guess's perfect mirror
    assert np.all(result.scores[along_sight] <= 0.5 * (1 + UNKNOWN_SIMILARITY) + 1e-9)
    assert result.to_dict()["grasps"][int(np.flatnonzero(along_sight)[0])]["guessed_contacts"] is True
    # scored as seen, the mirrored normals match their mirror image: the score the issue found misleading
    naive = detect(points, camera2world=camera2world,
                   config=DetectorConfig().replace(contacts={"discount_guessed": False}, ranking={"top_k": 20}))
    naive_sight = np.abs(naive.grasps2world[:, 0, 0]) > 0.95
    assert naive.scores[naive_sight].max() > 0.9


def _robustness_of(points_world, normals_world, pose, opening, gripper=GripperGeometry(), contacts=ContactParams()):
    n = len(points_world)
    return robustness(points_world, normals_world, np.zeros(n, bool), np.zeros(n, np.int64),
                      build_grid(points_world, 0.01), pose[None], np.array([opening]), np.zeros(1, np.int64), gripper,
                      contacts, CollisionParams(), None, RobustnessParams(), seed=0)


@pytest.mark.parametrize("least_width", [0.008, 0.002])
def test_a_grasp_on_a_narrow_ledge_is_not_robust_and_one_across_a_wide_face_is(least_width):
    """Also where thin walls may be pinched (a least width of 2 mm): the pads of a pose turned onto
    the box's top edge, 2-4 mm apart on faces not turned to them, do not hold it."""
    contacts = ContactParams(min_contact_width=least_width)
    points, normals = scenes.box_surface((0.04, 0.04, 0.06), 0.001)
    g = GripperGeometry()
    # top down, closing across x; the box top is at z = 0.06
    wide = grasps2world_from_axes([[0.0, 0.0, 0.03]], [[1.0, 0.0, 0.0]], [[0.0, 0.0, -1.0]])[0]
    # the pads overlap the box by 2 mm at their tips: 5 mm of error back along the approach loses it
    ledge = grasps2world_from_axes([[0.0, 0.0, 0.06 + 0.5 * g.pad_height - 0.002]], [[1.0, 0.0, 0.0]],
                                   [[0.0, 0.0, -1.0]])[0]
    r_wide, s_wide, _ = _robustness_of(points, normals, wide, 0.06, contacts=contacts)
    r_ledge, s_ledge, _ = _robustness_of(points, normals, ledge, 0.06, contacts=contacts)
    assert r_wide[0] > 0.95 and s_wide[0] > 0.9
    # uniform +-5 mm along the approach: at most 7 in 10 keep the 2 mm overlap
    assert r_ledge[0] < 0.75 and s_ledge[0] < s_wide[0]


def test_robustness_counts_a_finger_that_would_hit_a_neighbouring_wall():
    points, normals = scenes.box_surface((0.04, 0.04, 0.06), 0.001)
    g = GripperGeometry()
    pose = grasps2world_from_axes([[0.0, 0.0, 0.03]], [[1.0, 0.0, 0.0]], [[0.0, 0.0, -1.0]])[0]
    opening = 0.06
    free, _, _ = _robustness_of(points, normals, pose, opening)
    # a wall just outside the right finger's back: 1 mm of room
    wall_x = 0.5 * opening + g.finger_thickness + 0.001
    wy, wz = np.meshgrid(np.arange(-0.03, 0.03, 0.001), np.arange(0.0, 0.12, 0.001))
    wall = np.c_[np.full(wy.size, wall_x), wy.ravel(), wz.ravel()]
    crowded, _, _ = _robustness_of(np.vstack([points, wall]), np.vstack([normals, np.tile([-1.0, 0, 0], (len(wall), 1))]),
                                   pose, opening)
    assert free[0] > 0.95 and crowded[0] < 0.7


def test_a_low_box_is_grasped_with_the_pads_lower_part_and_the_fingertips_above_the_table():
    size = (0.05, 0.05, 0.012)  # lower than half a pad: a centred pad puts the fingertips 2.75 mm into the table
    points, camera2world = _box_view(size, eye=(-0.35, -0.2, 0.55))
    cone = {"approach_axis": (0.0, 0.0, -1.0), "approach_cone": 0.35}  # from above
    # a clean render loses no silhouette pixels: the footprint as seen (completion.edge_pixels = 0;
    # with 2 the far side is guessed up to 1 cm beyond the box's, docs/method.md departure 28), and
    # no guessed sides (walls: their corner columns close diagonally, the strict xfail below)
    config = DetectorConfig().replace(collision=cone, completion={"edge_pixels": 0.0, "walls": False})
    # the pads centred on samples of the box's sides (the closing axes a top edge gets from guessed
    # sides, sampling.outline_axes, would put the centre at the top, which this test is not about)
    centred = detect(points, camera2world=camera2world,
                     config=config.replace(sampling={"search_depth": False, "outline_axes": False}))
    searched = detect(points, camera2world=camera2world, config=config)
    g = config.gripper
    # no grasp across the box centred on its sides: only one whose contacts were sampled on the
    # top edge, where a centred pad's lower half overlaps the side
    across = np.abs(centred.widths - 0.05) < 0.006
    assert np.all(centred.grasps2world[across, 2, 3] > size[2] - 0.001)
    assert len(searched) > 0
    tips = searched.grasps2world[:, 2, 3] + g.fingertip_z * searched.grasps2world[:, 2, 2]
    assert np.all(tips >= config.collision.plane_clearance - 1e-6)  # above the table plane z = 0
    assert np.all(tips < size[2])  # and below the box top: the pads reach down over its sides
    # the best grasp closes across the box; a diagonal pinch of two corners may follow it in
    # the top k (docs/method.md, Known limits: a pad across a corner averages two faces)
    across = np.abs(searched.widths - 0.05) < 0.006
    assert across[0] and across.sum() >= len(searched) - 1


@pytest.mark.parametrize("height, tips_mm", [(0.006, [3.0]), (0.009, [3.5, 5.5]), (0.0125, [5.5]), (0.018, [5.5]),
                                             (0.04, [])])
def test_the_depth_search_aims_the_fingertips_5_mm_above_the_table_and_3_mm_only_where_lower(height, tips_mm):
    # one sample on a vertical side at `height`, the hand straight down: a centred pad puts the
    # fingertips pad_height / 2 = 8.75 mm below the sample (departure 35)
    from normalgrasp.preprocess import Plane
    from normalgrasp.sampling import depth_variants

    g, p, c = GripperGeometry(), CollisionParams(), ContactParams()
    table = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    x, u, v = np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]), np.array([[0.0, 0.0, -1.0]])  # rotation 0: y = u, z = v
    i, j, depth = depth_variants(np.array([[0.0, 0.0, height]]), x, u, v, 1, table, g, 0.005, c.contact_depth,
                                 least=p.plane_clearance)
    assert np.all(i == 0) and np.all(j == 0)
    # the lowest edge of the pads: the fingertips' centre line less the fingers' half depth, which is level here
    tips = height - 0.5 * g.pad_height + depth
    # half a millimetre over 3 or 5 mm; at 6 mm the sample reaches at most 5.75 mm down the pad: 3.0 mm, once
    assert sorted(np.round(1000 * tips, 1)) == tips_mm
    assert np.all(tips >= p.plane_clearance)  # every variant passes the collision test's table clearance


def test_guessed_sides_give_no_grasp_across_a_low_box_corners():
    size = (0.05, 0.05, 0.012)
    points, camera2world = _box_view(size, eye=(-0.35, -0.2, 0.55))
    config = DetectorConfig().replace(collision={"approach_axis": (0.0, 0.0, -1.0), "approach_cone": 0.35},
                                      completion={"edge_pixels": 0.0})
    result = detect(points, camera2world=camera2world, config=config)
    assert len(result) > 0
    # the guessed sides' corner columns add no diagonal: what closes across corners with them
    # closes so without them (the known limit of a pad across a corner, docs/method.md)
    seen_only = detect(points, camera2world=camera2world, config=config.replace(completion={"walls": False}))
    across = np.abs(result.widths - 0.05) < 0.006
    assert across[0]
    for w in result.widths[~across]:
        assert np.min(np.abs(seen_only.widths - w)) < 0.001


def test_the_top_k_are_spread_over_the_object_and_say_how_far_apart():
    points, normals = scenes.box_on_table((0.05, 0.07, 0.10))
    result = detect(points, normals, viewpoint_world=[0.5, 0.0, 0.6])
    g = result.config.gripper
    radius = max(g.pad_width, g.pad_height)
    centres, closing = result.grasps2world[:, :3, 3], result.grasps2world[:, :3, 0]
    for a in range(len(result)):
        for b in range(a):
            near = np.linalg.norm(centres[a] - centres[b]) < radius
            alike = abs(closing[a] @ closing[b]) >= np.cos(result.config.ranking.spread_angle)
            assert not (near and alike)
    sep = result.separations  # the distance to the nearest better-ranked grasp centre
    assert np.isinf(sep[0]) and result.to_dict()["grasps"][0]["separation"] is None
    for a in range(1, len(result)):
        assert sep[a] == pytest.approx(np.min(np.linalg.norm(centres[:a] - centres[a], axis=1)), abs=1e-12)
        assert result.to_dict()["grasps"][a]["separation"] == pytest.approx(sep[a], abs=1e-9)


def test_thesis_preset_turns_every_addition_off():
    thesis = load_config("thesis")
    assert thesis.completion.method == "none" and thesis.collision.max_occluded == thesis.collision.palm_max_occluded == 1.0
    assert thesis.collision.palm_margin == thesis.collision.finger_margin == thesis.collision.pad_back_margin == 0
    assert thesis.robustness.perturbations == 0 and not thesis.sampling.search_depth
    assert not thesis.contacts.discount_guessed and thesis.ranking.spread_radius == 0
    assert not thesis.holding.rank


def test_contact_area_of_a_full_pad_and_the_gravity_lever_of_a_grasp_off_the_balance_point():
    from normalgrasp.holding import contact_area, gravity_lever

    g = GripperGeometry()
    ys, zs = np.meshgrid(np.arange(-g.pad_width / 2, g.pad_width / 2, 0.0005), np.arange(-g.pad_height / 2, g.pad_height / 2, 0.0005))
    full = contact_area(np.c_[ys.ravel(), zs.ravel()])
    assert 0.8 < full / (g.pad_width * g.pad_height) < 1.4  # to about a 2 mm cell around the edge
    assert contact_area(np.c_[ys.ravel(), np.zeros(ys.size)]) < 0.15 * full  # a pad on an edge: a strip
    # a 20 cm bar along y, closing across it (x), top-down: held 8 cm from its middle, or at it
    pose = grasps2world_from_axes([[0.0, 0.08, 0.02]], [[1.0, 0.0, 0.0]], [[0.0, 0.0, -1.0]])[0]
    contacts = np.array([[-0.02, 0.08, 0.02], [0.02, 0.08, 0.02]])
    up = np.array([0.0, 0.0, 1.0])
    assert gravity_lever(pose, contacts, np.array([0.0, 0.0, 0.02]), up) == pytest.approx(0.08)
    assert gravity_lever(pose, contacts - [0, 0.08, 0], np.array([0.0, 0.0, 0.02]), up) == pytest.approx(0.0, abs=1e-12)
    # the object's weight below the axis, on it: no torque about the axis
    assert gravity_lever(pose, contacts, np.array([0.0, 0.08, -0.03]), up) == pytest.approx(0.0, abs=1e-12)


def test_detect_reports_contact_areas_and_gravity_levers():
    points, normals = scenes.box_on_table((0.05, 0.07, 0.10))
    result = detect(points, normals, viewpoint_world=[0.5, 0.0, 0.6])
    g = result.config.gripper
    assert result.contact_areas.shape == (len(result), 2)
    assert np.all(result.contact_areas > 0.3 * g.pad_width * g.pad_height)  # flat faces: most of each pad
    # every grasp closes horizontally across the box, whose centroid is on its vertical axis (x = y = 0):
    # gravity's lever about the contact axis is the grasp centre's horizontal offset across that axis
    closing, centres = result.grasps2world[:, :3, 0], result.grasps2world[:, :3, 3]
    assert np.all(np.abs(closing[:, 2]) < 1e-6)
    across = np.abs(centres[:, 0] * closing[:, 1] - centres[:, 1] * closing[:, 0])
    np.testing.assert_allclose(result.gravity_levers, across, atol=1e-3)
    grasps = result.to_dict()["grasps"]
    np.testing.assert_allclose([g["gravity_lever"] for g in grasps], result.gravity_levers, atol=1e-9)
    np.testing.assert_allclose([g["contact_areas"] for g in grasps], result.contact_areas, atol=1e-9)


def test_holding_is_the_share_of_the_densities_under_which_friction_holds_the_weight():
    from normalgrasp.holding import GRAVITY, HoldingParams, holding

    params, mu = HoldingParams(grip_force=50.0, density_low=100.0, density_high=1600.0), 0.5
    area = np.pi * 0.004 ** 2  # a 4 mm radius patch under each pad: both resist (2/3) mu F 4 mm
    volume = 1e-3  # a litre: 0.1 to 1.6 kg

    def lever_holding_up_to(density):  # the lever at which exactly this density is the heaviest held
        return (2.0 / 3.0) * mu * params.grip_force * 0.008 / (density * volume * GRAVITY)

    levers = np.array([0.0, lever_holding_up_to(1600.0), lever_holding_up_to(400.0), lever_holding_up_to(100.0), 0.5])
    out = holding(np.full((5, 2), area), levers, np.full(5, volume), mu, params)
    np.testing.assert_allclose(out, [1.0, 1.0, 0.5, 0.0, 0.0], atol=1e-12)  # 400 is the log-middle of 100..1600
    # more lever, less holding; a larger patch holds more; an unknown area stays unknown
    many = holding(np.full((50, 2), area), np.linspace(0.0, 0.2, 50), np.full(50, volume), mu, params)
    assert np.all(np.diff(many) <= 0) and many[0] == 1.0 and many[-1] == 0.0
    wide = holding(np.full((1, 2), 4 * area), levers[2:3], np.full(1, volume), mu, params)
    assert wide[0] > out[2]
    assert np.isnan(holding(np.array([[np.nan, area]]), levers[2:3], np.full(1, volume), mu, params)[0])


def test_a_long_bar_is_held_near_its_middle_where_lifting_cannot_turn_it():
    points, normals = scenes.box_on_table((0.24, 0.05, 0.05))  # 24 cm long along x, centred on the origin
    ranked = detect(points, normals, viewpoint_world=[0.5, 0.0, 0.6])
    plain = detect(points, normals, DetectorConfig().replace(holding={"rank": False}), viewpoint_world=[0.5, 0.0, 0.6])
    assert len(ranked) == len(plain) == 10
    # the bar's weight acts on its vertical axis (x = y = 0): the lever is the arm about the contact line
    mid = ranked.contacts_world.mean(axis=1) * [1.0, 1.0, 0.0]
    line = ranked.contacts_world[:, 1] - ranked.contacts_world[:, 0]
    line /= np.linalg.norm(line, axis=1, keepdims=True)
    np.testing.assert_allclose(ranked.gravity_levers, np.abs(np.sum(np.cross(-mid, [0.0, 0.0, 1.0]) * line, axis=1)),
                               atol=3e-3)
    assert np.all(ranked.holding[:6] == 1.0) and ranked.holding.min() < 0.9  # the ends do not hold all densities
    assert np.all(np.diff(ranked.robust_scores * ranked.holding) <= 1e-12)  # ranked by the product
    assert np.all(np.diff(plain.robust_scores) <= 1e-12)
    # the same grasps, the far ones moved down: a grasp 8 cm or more from the middle is no longer 5th
    far = lambda result: np.flatnonzero(result.gravity_levers > 0.08)  # noqa: E731
    assert len(far(plain)) and far(ranked).min() > far(plain).min()
    assert {g["holding"] for g in ranked.to_dict()["grasps"]} == set(np.round(ranked.holding, 9))


def test_without_a_table_gravity_is_unknown_so_holding_is_not_claimed():
    points, normals = scenes.box_surface((0.24, 0.05, 0.05), 0.002, bottom=True)  # an object-only cloud
    config = DetectorConfig().replace(preprocess={"table": False})
    result = detect(points, normals, config, viewpoint_world=[0.5, 0.0, 0.6])
    assert len(result) > 0 and np.all(np.isnan(result.holding))
    assert all(g["holding"] is None for g in result.to_dict()["grasps"])
    assert np.all(np.diff(result.robust_scores) <= 1e-12)  # ranked by the robust score alone


def test_ranking_by_confidence_orders_by_the_calibrated_success_rate():
    from normalgrasp.errors import ConfigError

    points, normals = scenes.box_on_table((0.05, 0.07, 0.10))
    config = DetectorConfig().replace(ranking={"key": "confidence"})
    result = detect(points, normals, config, viewpoint_world=[0.5, 0.0, 0.6])
    assert len(result) > 0 and np.all(np.diff(result.confidences) <= 1e-12)
    default = detect(points, normals, viewpoint_world=[0.5, 0.0, 0.6])
    assert np.all(np.diff(default.robust_scores) <= 1e-12)
    with pytest.raises(ConfigError):
        DetectorConfig().replace(ranking={"key": "luck"})


def test_a_palm_sweeping_through_the_shadow_behind_a_box_is_rejected():
    from normalgrasp.collision import palm_occluded
    from normalgrasp.io import make_cloud
    from normalgrasp.pipeline import view_free_space
    from normalgrasp.preprocess import preprocess

    points, camera2world = _box_view()  # the camera sees the -x face and the top of a 5 x 7 x 10 cm box
    cloud = make_cloud(points, camera2world=camera2world)
    defaults = DetectorConfig()
    scene = preprocess(cloud.points_world, cloud.camera_position_world, defaults.preprocess, defaults.seed)
    seen = view_free_space(cloud, scene, defaults.completion)  # the detector's own view of the free space
    g, p = GripperGeometry(), CollisionParams()
    top_down = grasps2world_from_axes(np.array([[0.0, 0.0, 0.08]]), np.array([[0.0, 1.0, 0.0]]), np.array([[0.0, 0.0, -1.0]]))
    from_behind = grasps2world_from_axes(np.array([[0.0, 0.0, 0.05]]), np.array([[0.0, 1.0, 0.0]]), np.array([[-1.0, 0.0, 0.0]]))
    assert palm_occluded(top_down, g, seen, p)[0] == 0.0  # above the top face: space the camera saw to be empty
    assert palm_occluded(from_behind, g, seen, p)[0] > 0.05  # its middle behind the box, below the line of sight over it
    # every grasp detect returns keeps its palm out of hidden space; the check rejected candidates
    # that every other test let through, and without it they stay
    config = DetectorConfig().replace(ranking={"top_k": 30})
    result = detect(points, camera2world=camera2world, config=config)
    assert len(result) and np.all(palm_occluded(result.grasps2world, g, seen, p) == 0.0)
    unchecked = detect(points, camera2world=camera2world, config=config.replace(collision={"palm_max_occluded": 1.0}))
    checked_stage, unchecked_stage = (next(s for s in r.report if s["stage"] == "collision") for r in (result, unchecked))
    assert checked_stage["palm_in_occluded_space"] > 0 and unchecked_stage["palm_in_occluded_space"] == 0
    assert unchecked_stage["out"] == checked_stage["out"] + checked_stage["palm_in_occluded_space"]


def test_the_pixel_pitch_comes_from_the_cloud_spacing():
    from normalgrasp.completion import angular_pitch
    from normalgrasp.spatial import nearest_neighbours

    points, _ = _box_view()  # rendered at fx = 525 px: neighbouring rays 1/525 rad apart
    _, distances = nearest_neighbours(points, 2)
    assert angular_pitch(points, distances[:, 1], np.zeros(3)) == pytest.approx(1 / 525, rel=0.15)
    assert angular_pitch(points, np.full(len(points), np.inf), np.zeros(3)) == 0.0  # cannot be told


def _one_closing(width, n_guessed):
    """The contacts stage's arrays for one candidate (sample at the origin, closing along +x)
    whose contacts lie ``width`` apart, ``n_guessed`` of the right pad's 10 contact points guessed."""
    one = np.ones((1, 1, 1))
    status = np.zeros((1, 1, 1), np.int8)
    axes = [np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]), np.array([[0.0, 0.0, 1.0]])]
    return (status, 0.0 * one, width * one, 0.9 * one, np.zeros((1, 3)), *axes), \
        dict(n_guessed=n_guessed * one.astype(np.int32), n_left=10 * one.astype(np.int32), n_right=10 * one.astype(np.int32))


@pytest.mark.parametrize("n_guessed, rooms_mm, offset_mm", [(0, (4.5, 4.5), 0.0), (5, (3.5, 5.5), 1.0)])
def test_a_guessed_far_contact_gets_the_room_it_needs_and_the_seen_one_keeps_its_own(n_guessed, rooms_mm, offset_mm):
    # a 91 mm pair in the 100 mm hand: 9 mm to share. Seen both sides: 4.5 mm each (min_room 3 mm).
    # Far side guessed: it needs 5 mm, the seen side 3 mm, the last millimetre is shared: 5.5 / 3.5,
    # the centre 1 mm beyond the contacts' midpoint. The symmetric split (4.5 < 5) refused it.
    from normalgrasp.contacts import candidates_from_contacts, required_rooms

    g, params = GripperGeometry(), ContactParams()
    assert g.max_opening == pytest.approx(0.10)
    arrays, counts = _one_closing(0.091, n_guessed)
    cands = candidates_from_contacts(*arrays, g, params, 1, **counts)
    assert cands.openings[0] == pytest.approx(0.10)
    np.testing.assert_allclose(1000 * cands.rooms()[0], rooms_mm, atol=1e-9)
    assert 1000 * cands.offset[0] == pytest.approx(offset_mm)
    assert np.all(cands.rooms() >= required_rooms(cands.guessed, params))
    # the grasp centre: the sample is the left contact at x = 0, the right one at 91 mm
    assert 1000 * cands.poses()[0, 0, 3] == pytest.approx(45.5 + offset_mm)
    # the swept fingers stop sweep_tolerance short of their own contact, wherever the centre is
    p = CollisionParams()
    centres, halves = hand_boxes(g, cands.widths, cands.openings, p, margins=False, offsets=cands.offset)
    centre_x = cands.poses()[0, 0, 3]
    left_inner = centre_x + centres[0, 1, 0] + halves[0, 1, 0]
    right_inner = centre_x + centres[0, 2, 0] - halves[0, 2, 0]
    assert left_inner == pytest.approx(0.0 - p.sweep_tolerance)
    assert right_inner == pytest.approx(0.091 + p.sweep_tolerance)
    assert centre_x + centres[0, 1, 0] - halves[0, 1, 0] == pytest.approx(centre_x - 0.05 - g.finger_thickness)


def test_a_guessed_far_contact_without_its_room_is_refused():
    # 93 mm in the 100 mm hand leaves 7 mm, less than the 3 + 5 mm the two sides need
    from normalgrasp.contacts import candidates_from_contacts, required_rooms

    g, params = GripperGeometry(), ContactParams()
    arrays, counts = _one_closing(0.093, 5)
    cands = candidates_from_contacts(*arrays, g, params, 1, **counts)
    assert not np.all(cands.rooms() >= required_rooms(cands.guessed, params))
    seen = candidates_from_contacts(*_one_closing(0.093, 0)[0], g, params, 1, **_one_closing(0.093, 0)[1])
    assert np.all(seen.rooms() >= required_rooms(seen.guessed, params))  # 3.5 mm each side of a seen pair


def _flat_box_end_on():
    """A 89 x 175 x 46 mm box lying on the table (a sugar box), long axis along x, seen from 60
    degrees above along that axis: the top and the near end face are seen, the long sides edge on."""
    import open3d as o3d

    box = scenes.box_mesh((0.175, 0.089, 0.046))
    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.01).translate((-0.4, -0.4, -0.01))
    eye = np.array([-0.8 * np.cos(np.radians(60)), 0.0, 0.8 * np.sin(np.radians(60))])
    camera2world = scenes.look_at(eye, [0, 0, 0.02])
    return scenes.render_depth([box, table], camera2world, noise_at_1m=0.001, rng=0), camera2world


def test_walls_under_a_seen_top_let_the_hand_grasp_a_flat_box_across_sides_it_sees_edge_on():
    points, camera2world = _flat_box_end_on()
    walls = DetectorConfig().replace(completion={"walls": True}, sampling={"outline_axes": True})
    result = detect(points, camera2world=camera2world, config=walls)
    across = np.abs(result.grasps2world[:, 1, 0]) > 0.95  # closing along y, across the 89 mm
    assert across.any()
    np.testing.assert_allclose(result.widths[across], 0.089, atol=0.004)
    assert result.guessed_contacts[across].all()  # both sides were guessed under the seen top
    # from above, or level along the box from an end: never from below, fingertips above the table
    g = walls.gripper
    assert np.all(result.grasps2world[across, 2, 2] < 0.1)
    tips = result.grasps2world[across, 2, 3] + g.fingertip_z * result.grasps2world[across, 2, 2]
    assert np.all(tips >= walls.collision.plane_clearance - 1e-6)
    # without the walls nothing is known of the sides, and no grasp closes across them
    plain = detect(points, camera2world=camera2world,
                   config=DetectorConfig().replace(completion={"walls": False}, sampling={"outline_axes": True}))
    assert not (np.abs(plain.grasps2world[:, 1, 0]) > 0.95).any()


def test_walls_stand_only_where_the_camera_could_not_see():
    from normalgrasp.completion import CompletionParams, FreeSpace, complete
    from normalgrasp.preprocess import Plane

    points, camera2world = _flat_box_end_on()
    world = points @ camera2world[:3, :3].T + camera2world[:3, 3]
    on_box = world[:, 2] > 0.003
    p = world[on_box]
    ids = np.zeros(len(p), np.int64)
    params = CompletionParams(walls=True, method="symmetry")
    free = FreeSpace(camera2world[:3, 3], world, params)
    plane = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    guessed, _, _ = complete(p, np.zeros_like(p), ids, plane, free, params)
    sides = np.abs(np.abs(guessed[:, 1]) - 0.0445) < 0.004  # on the long sides' planes
    assert sides.sum() > 100
    assert np.all(guessed[sides, 2] < 0.046 + 0.002) and np.all(guessed[sides, 2] > 0.0)
    # the near end face was seen: nothing guessed in front of it
    assert not np.any(guessed[:, 0] < -0.0875 - 0.004)


def test_the_guess_is_as_dense_from_a_dense_camera_as_from_a_sparse_one():
    """Completion's guess is thinned to one point per voxel: a camera with three times the pixels
    across (nine times the points) guesses about as many points (within a half either way: it
    samples the same faces' voxels differently), not nine times as many."""
    added, seen = {}, {}
    for fx, size in ((525.0, (640, 480)), (1575.0, (1920, 1440))):
        points, camera2world = _box_view(width=size[0], height=size[1], fx=fx, fy=fx)
        result = detect(points, camera2world=camera2world)
        added[fx] = next(s for s in result.report if s["stage"] == "completion")["added"]
        seen[fx] = len(points)
    assert seen[1575.0] > 7 * seen[525.0]
    assert added[525.0] > 300 and 0.67 * added[525.0] < added[1575.0] < 1.5 * added[525.0], added


def _cup_from_above():
    import open3d as o3d

    cup = scenes.cup_mesh(radius=0.04, height=0.08, wall=0.002)
    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.01).translate((-0.4, -0.4, -0.01))
    eye = np.array([-0.6 * np.cos(np.radians(55)), 0.0, 0.6 * np.sin(np.radians(55))])
    camera2world = scenes.look_at(eye, [0, 0, 0.04])
    return scenes.render_depth([cup, table], camera2world, noise_at_1m=0.001, rng=0), camera2world


def test_a_wall_seen_from_inside_has_its_outside_just_behind_it():
    """A 2 mm cup wall (outer radius 40 mm) seen from above: the far wall is seen from inside.
    Its outside is guessed 3 mm behind the seen inner face: the cup is grasped across its 80 mm
    through its axis, and, with a least contact width below two contact depths, the rim is pinched
    across the wall; without that guess such a pinch sends a pad into the hollow."""
    points, camera2world = _cup_from_above()
    result = detect(points, camera2world=camera2world)
    centres = result.grasps2world[:, :3, 3]
    across = np.abs(result.widths - 0.080) < 0.003
    assert across.sum() >= 3 and np.all(np.hypot(centres[across, 0], centres[across, 1]) < 0.005)
    thin = DetectorConfig().replace(contacts={"min_contact_width": 0.002})
    result = detect(points, camera2world=camera2world, config=thin)
    radius = np.hypot(result.grasps2world[:, 0, 3], result.grasps2world[:, 1, 3])
    pinch = result.widths < 0.006
    assert pinch.any() and np.all(pinch | (np.abs(result.widths - 0.080) < 0.003))
    assert np.all(np.abs(radius[pinch] - 0.039) < 0.0025)  # on the wall, whose middle is 39 mm out
    assert np.all(np.abs(result.grasps2world[pinch, 2, 0]) < 0.1)  # closing level, across the wall
    plain = detect(points, camera2world=camera2world, config=thin.replace(completion={"shells": False}))
    plain_radius = np.hypot(plain.grasps2world[:, 0, 3], plain.grasps2world[:, 1, 3])
    assert np.any((plain.widths < 0.015) & (plain_radius < 0.037))  # a pad in the hollow
    assert not np.any(np.abs(plain.widths - 0.080) < 0.001)  # and the far side guessed short of 80 mm
