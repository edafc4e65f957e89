"""The one hand model, gripper.Hand: known boxes and checked volumes of the thesis gripper.

Thesis gripper: fingers 7.5 mm thick (x) and 17.5 mm deep (y), 47.5 mm long; pads 17.5 x 17.5 mm;
palm 210 x 40 x 80 mm. The pads' front edge (the fingertips) is 8.75 mm ahead of the grasp centre,
the palm's front face 56.25 mm behind it.
"""

import numpy as np
import pytest

from normalgrasp.collision import CollisionParams
from normalgrasp.gripper import BOX_NAMES, CORNER_SIGNS, GripperGeometry, Hand, box_corners

THESIS = GripperGeometry()


def test_box_corners_of_a_known_box():
    corners = box_corners(np.array([1.0, 2.0, 3.0]), np.array([0.5, 0.25, 0.125]))
    assert corners.shape == (8, 3)
    np.testing.assert_array_equal(corners[0], [0.5, 1.75, 2.875])  # all signs negative first
    np.testing.assert_array_equal(corners[1], [0.5, 1.75, 3.125])  # z changes fastest
    np.testing.assert_array_equal(corners[4], [1.5, 1.75, 2.875])  # x slowest
    np.testing.assert_array_equal(corners[7], [1.5, 2.25, 3.125])
    assert box_corners(np.zeros((4, 3, 3)), np.ones((4, 3, 3))).shape == (4, 3, 8, 3)
    assert {tuple(s) for s in CORNER_SIGNS} == {(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)}


def test_the_five_boxes_at_a_known_opening():
    boxes = Hand(THESIS).boxes(0.06)
    assert tuple(boxes) == BOX_NAMES
    np.testing.assert_allclose(boxes["pad_left"][0], [-0.03375, 0, 0], atol=1e-15)
    np.testing.assert_allclose(boxes["pad_right"][1], [0.0075, 0.0175, 0.0175])
    np.testing.assert_allclose(boxes["finger_right"][0], [0.03375, 0, -0.0325], atol=1e-15)
    np.testing.assert_allclose(boxes["palm"][0], [0, 0, -0.09625], atol=1e-15)  # 56.25 mm + half the palm's 80 mm
    assert THESIS.hand == Hand(THESIS) and THESIS.boxes(0.06).keys() == boxes.keys()


def test_checked_volumes_with_margins_at_a_known_grasp():
    """Contacts 50 mm apart, opened to 70 mm, default margins (palm 5 mm, fingers 3 mm, behind the
    pads 3 mm), 2 mm sweep tolerance, the palm's path 10 cm back along the approach."""
    p = CollisionParams()
    centres, halves = Hand(THESIS).checked(np.array([0.05]), np.array([0.07]), p)
    palm_c, palm_h = centres[0, 0], halves[0, 0]
    np.testing.assert_allclose(palm_c, [0, 0, -0.05625 - 0.09], atol=1e-15)
    np.testing.assert_allclose(palm_h, [0.105 + 0.005, 0.02 + 0.005, 0.09 + 0.005], atol=1e-15)
    right_c, right_h = centres[0, 2], halves[0, 2]
    np.testing.assert_allclose(right_c - right_h, [0.027, -0.0175 / 2 - 0.003, -0.05625], atol=1e-12)  # inner face at contact + 2 mm
    np.testing.assert_allclose(right_c + right_h, [0.0425 + 0.003, 0.0175 / 2 + 0.003, 0.00875 + 0.003], atol=1e-12)
    np.testing.assert_allclose(centres[0, 1] * [-1, 1, 1], right_c, atol=1e-15)  # the left finger mirrors it
    bare_c, bare_h = Hand(THESIS).checked(np.array([0.05]), np.array([0.07]), p, margins=False)
    np.testing.assert_allclose((bare_c + bare_h)[0, 2], [0.0425, 0.0175 / 2, 0.00875], atol=1e-12)


def test_every_box_of_the_hand_lies_in_its_checked_volume():
    hand, p = Hand(THESIS), CollisionParams()
    for width, opening in ((0.02, 0.04), (0.05, 0.07), (0.09, 0.1)):
        centres, halves = hand.checked(np.array([width]), np.array([opening]), p, margins=False)
        lo, hi = centres[0] - halves[0], centres[0] + halves[0]
        boxes = hand.boxes(opening)
        for name, volume in (("palm", 0), ("finger_left", 1), ("finger_right", 2), ("pad_left", 1), ("pad_right", 2)):
            c, size = boxes[name]
            assert np.all(c - 0.5 * size >= lo[volume] - 1e-12) and np.all(c + 0.5 * size <= hi[volume] + 1e-12), name


def test_the_open_hand_has_its_inner_faces_at_the_opening():
    centres, halves = Hand(THESIS).open(np.array([0.08]), CollisionParams())
    assert (centres - halves)[0, 2, 0] == pytest.approx(0.04, abs=1e-15)
    assert (centres + halves)[0, 2, 0] == pytest.approx(0.04 + 0.0075, abs=1e-15)


def test_plane_clearances_keep_the_palm_its_margin():
    np.testing.assert_allclose(Hand.plane_clearances(CollisionParams()), [0.005, 0.003, 0.003])
    np.testing.assert_allclose(Hand.plane_clearances(CollisionParams(palm_margin=0.0)), [0.003, 0.003, 0.003])


def test_corners_of_the_five_boxes_match_the_boxes():
    corners = Hand(THESIS).corners(np.array([0.06]))[0]
    for i, (centre, size) in enumerate(Hand(THESIS).boxes(0.06).values()):
        np.testing.assert_allclose(corners[i].mean(axis=0), centre, atol=1e-15)
        np.testing.assert_allclose(np.ptp(corners[i], axis=0), size, atol=1e-15)
