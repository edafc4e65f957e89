"""The real captures in ../shared/data/real: grasps on the object, never through the table, and
the CLI writes what the library finds."""

import functools

import numpy as np
import pytest
from conftest import REAL, needs_shared
from scipy.spatial import cKDTree

from normalgrasp import detect, load_cloud, reference
from normalgrasp.io import _load_numpy
from normalgrasp.preprocess import Plane

CAPTURES = ["gpd/table_mug.pcd", "pcl/table_scene_mug_stereo_textured.pcd"] + [
    f"6dof_graspnet/{n}.npy" for n in ("blue_mug", "cheezit", "mustard", "sugar")
]


@functools.lru_cache(maxsize=None)
def capture(name):
    """``(cloud, result)``: a capture and what the library finds on it with the default configuration."""
    cloud = load_cloud(REAL / name)
    return cloud, detect(cloud)


def object_box(name):
    """Bounding box of the object, from the capture's own segmentation where it has one."""
    if name.startswith("6dof_graspnet"):
        data = _load_numpy(REAL / name, "capture")  # the library's loader: arrays only, no code run
        obj = data["smoothed_object_pc"]
        return obj.min(axis=0) - 0.01, obj.max(axis=0) + 0.01
    return None


@needs_shared
@pytest.mark.parametrize("name", CAPTURES)
def test_real_capture_gives_grasps_on_the_object(name):
    cloud, result = capture(name)
    assert len(result) >= 10, result.reason
    plane = Plane(np.array(result.plane[:3]), result.plane[3])
    centres = result.grasps2world[:, :3, 3]
    assert np.all(plane.height(centres) > 0.01)
    # on the object, not the table: both contacts more than 1 cm above the plane (the table's noise
    # is below it), and the left pad's contact (where the sample was, a seen point) on the seen surface,
    # or on a wall's outside guessed behind its seen inside (completion.shell_thickness, 3 mm)
    assert np.all(plane.height(result.contacts_world.reshape(-1, 3)) > 0.01)
    points_world = cloud.points_world[np.all(np.isfinite(cloud.points_world), axis=1)]
    standing = points_world[plane.height(points_world) > 0.01]
    reach = np.where(result.guessed_contacts, result.config.completion.shell_thickness + 0.001, 0.002)
    assert np.all(cKDTree(standing).query(result.contacts_world[:, 0])[0] < reach)
    box = object_box(name)
    if box is not None:
        assert np.all((centres >= box[0]) & (centres <= box[1])), "grasp centre outside the segmented object"
    else:  # no segmentation shipped: the centres sit on the one object above the table, within 15 cm of each other
        assert np.max(np.linalg.norm(centres - np.median(centres, axis=0), axis=1)) < 0.15
    # the hand, as the oracle reads its volumes: clear of the table by its clearances (5 mm for the
    # palm, 3 mm for the fingers), and holding at most 3 of the points standing on it (the capture's
    # own points, outliers included; the detector counts its cleaned cloud inside the grown volumes)
    g, p = result.config.gripper, result.config.collision
    for T, width, opening, offset in zip(result.grasps2world, result.widths, result.openings, result.centre_offsets):
        hand = reference.collision_volumes(g, width, opening, p, margins=False, offset=offset)
        assert reference.clear_of_table(T, hand, plane, p), "the hand nears the table"
        assert reference.points_in_volumes(standing, T, hand) <= p.max_points


@needs_shared
@pytest.mark.parametrize("name", CAPTURES)
def test_cli_detect_writes_what_the_library_finds_and_reports_every_stage(name, tmp_path):
    import json

    from normalgrasp.cli import main

    out = tmp_path / "g.json"
    assert main(["detect", str(REAL / name), "-o", str(out), "--quiet"]) == 0
    saved = json.loads(out.read_text())
    _, want = capture(name)
    np.testing.assert_allclose([g["pose"] for g in saved["grasps"]], want.grasps2world, atol=1e-8)
    np.testing.assert_allclose([g["width"] for g in saved["grasps"]], want.widths, atol=1e-8)
    np.testing.assert_allclose([g["robust_score"] for g in saved["grasps"]], want.robust_scores, atol=1e-8)
    stages = saved["meta"]["stages"]
    assert [s["stage"] for s in stages] == ["load", "preprocess", "normals", "segmentation", "completion", "sampling",
                                            "contacts", "collision", "robustness", "holding", "ranking"]
    assert [(s["in"], s["out"]) for s in stages] == [(s["in"], s["out"]) for s in want.report]
    assert stages[-1]["out"] == len(want) and stages[0]["in"] == len(load_cloud(REAL / name))


@needs_shared
@pytest.mark.parametrize("name,words,flags", [
    ("gpd/krylon.pcd", "--no-table --complete", {"preprocess": {"table": False}, "normals": {"orientation": "outward"}}),
    ("pcl/milk_color.pcd", "face of an object.*--no-table", {"preprocess": {"table": False}}),
])
def test_object_only_captures_are_refused_naming_the_flags_that_grasp_them(name, words, flags):
    from normalgrasp.config import DetectorConfig
    from normalgrasp.errors import InputError

    cloud = load_cloud(REAL / name)
    with pytest.raises(InputError, match=words):
        detect(cloud)
    result = detect(cloud, config=DetectorConfig().replace(**flags))
    # (the milk carton kept two until session 9: the view bins laid out about the table's
    # vertical move 8 of its far pads' occlusion verdicts, and its second grasp, a 12 mm pinch
    # of robustness 0.5, is gone)
    assert len(result) >= 1, result.reason
    lo, hi = cloud.points_world.min(axis=0), cloud.points_world.max(axis=0)
    assert np.all((result.grasps2world[:, :3, 3] >= lo) & (result.grasps2world[:, :3, 3] <= hi))
