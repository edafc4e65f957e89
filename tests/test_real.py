"""The real captures in ../shared/data/real: grasps on the object, never through the table."""

import numpy as np
import pytest
from conftest import REAL, needs_shared

from normalgrasp import detect, load_cloud
from normalgrasp.collision import boxes_world, hand_boxes
from normalgrasp.preprocess import Plane
from normalgrasp.reference import box_corners

CAPTURES = ["gpd/table_mug.pcd", "pcl/table_scene_mug_stereo_textured.pcd"] + [
    f"6dof_graspnet/{n}.npy" for n in ("blue_mug", "cheezit", "mustard", "sugar")
]


def object_box(name, cloud):
    """Bounding box of the object, from the capture's own segmentation where it has one."""
    if name.startswith("6dof_graspnet"):
        data = np.load(REAL / name, allow_pickle=True, encoding="latin1").item()
        obj = data["smoothed_object_pc"]
        return obj.min(axis=0) - 0.01, obj.max(axis=0) + 0.01
    return None


@needs_shared
@pytest.mark.parametrize("name", CAPTURES)
def test_real_capture_gives_grasps_on_the_object(name):
    cloud = load_cloud(REAL / name)
    result = detect(cloud)
    assert len(result) >= 10, result.reason
    plane = Plane(np.array(result.plane[:3]), result.plane[3])
    centres = result.grasps2world[:, :3, 3]
    assert np.all(plane.height(centres) > 0.01)
    lo, hi = object_box(name, cloud) or (None, None)
    if lo is not None:
        assert np.all((centres >= lo) & (centres <= hi)), "grasp centre outside the segmented object"
    else:  # no segmentation shipped: the centres sit on the one object above the table, within 15 cm of each other
        assert np.max(np.linalg.norm(centres - np.median(centres, axis=0), axis=1)) < 0.15
    g = result.config.gripper
    assert np.all((result.widths > 0) & (result.widths <= g.max_opening))
    assert np.all(result.openings <= g.max_opening + 1e-9)
    c, h = hand_boxes(g, result.widths, result.openings, result.config.collision, margins=False)
    world = boxes_world(result.grasps2world, c)
    for n in range(len(result)):
        for b in range(c.shape[1]):
            corners = box_corners(c[n, b], h[n, b]) @ result.grasps2world[n, :3, :3].T + result.grasps2world[n, :3, 3]
            # the hand keeps its clearance from the table: 3 mm for the fingers, 5 mm for the palm
            assert plane.height(corners).min() > result.config.collision.plane_clearance - 1e-6, "the hand nears the table"
    assert world.shape == (len(result), 3, 3)


@needs_shared
@pytest.mark.parametrize("name", CAPTURES)
def test_cli_detect_reports_every_stage(name, tmp_path):
    import json

    from normalgrasp.cli import main

    out = tmp_path / "g.json"
    assert main(["detect", str(REAL / name), "-o", str(out), "--quiet"]) == 0
    meta = json.loads(out.read_text())["meta"]
    stages = [s["stage"] for s in meta["stages"]]
    assert stages == ["load", "preprocess", "normals", "segmentation", "completion", "sampling", "contacts", "collision",
                      "robustness", "ranking"]
    assert all(s["seconds"] >= 0 for s in meta["stages"])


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
    assert len(result) >= 2, result.reason
    lo, hi = cloud.points_world.min(axis=0), cloud.points_world.max(axis=0)
    assert np.all((result.grasps2world[:, :3, 3] >= lo) & (result.grasps2world[:, :3, 3] <= hi))
