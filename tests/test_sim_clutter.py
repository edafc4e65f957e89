"""Clutter removal: piles of generated boxes, cleared by the detector; neighbour hits; determinism."""

import json

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the sim extra (mujoco) is not installed")
trimesh = pytest.importorskip("trimesh", reason="the sim extra (trimesh) is not installed")

from conftest import SHARED  # noqa: E402
from test_sim import grasp, write_box_objects  # noqa: E402

from normalgrasp.cli import main  # noqa: E402
from normalgrasp.config import DetectorConfig  # noqa: E402
from normalgrasp.errors import ConfigError  # noqa: E402
from normalgrasp.gripper import GripperGeometry  # noqa: E402
from normalgrasp.scenes import look_at  # noqa: E402
from normalgrasp.sim.clutter import (  # noqa: E402
    ClutterParams, attempt, clear_table, make_pile, pile_poses, remove_fallen, run_clutter, sense_scene)
from normalgrasp.sim.params import SimParams  # noqa: E402
from normalgrasp.sim.scene import DROP_HEIGHT, REMOVED_PARK, Scene, box_object  # noqa: E402
from normalgrasp.sim.sensor import SensorParams  # noqa: E402
from normalgrasp.sim.trial import REASONS, execute  # noqa: E402

YCB = SHARED / "data" / "ycb"
BOX = (0.05, 0.05, 0.10)  # m, 5 cm across: inside the thesis gripper's 10 cm opening
FROM_ABOVE = ((1.0, 0.0, 0.0), (0.0, 0.0, -1.0))  # closing along x, approach down


def boxes_at(positions_xy, extents=BOX, mass=0.2):
    """A settled scene of boxes standing at ``positions_xy`` (m), named box0, box1, ..."""
    objs = [box_object(extents, mass, f"box{j}") for j in range(len(positions_xy))]
    scene = Scene(objs, GripperGeometry(), SimParams())
    poses = np.tile(np.eye(4), (len(objs), 1, 1))
    poses[:, :2, 3] = positions_xy
    poses[:, 2, 3] = 0.0005
    scene.drop(poses)
    return scene


def test_spaced_boxes_are_cleared_and_removed_from_the_scene():
    scene = boxes_at([(-0.12, -0.06), (0.0, 0.1), (0.12, -0.06)])
    start_xy = scene.objects2world()[:, :2, 3]
    camera2world = look_at(np.array([-0.5, 0.0, 0.7]), np.zeros(3))
    before = sense_scene(scene, SensorParams(), np.random.default_rng(1), camera2world)
    attempts, stop = clear_table(scene, np.random.default_rng(0), "normalgrasp", DetectorConfig(), SensorParams(),
                                 ClutterParams())
    cleared = [a["target"] for a in attempts if a["success"]]
    assert len(cleared) >= 2, attempts
    assert len(set(cleared)) == len(cleared)
    assert all(a["success"] or a["reason"] in REASONS for a in attempts)
    assert stop in ("clear", "failures", "attempt limit") and len(attempts) <= 3 + 2
    gone = [int(name[3:]) for name in cleared]
    assert not scene.present[gone].any() and scene.present.sum() == 3 - len(gone)
    np.testing.assert_allclose(scene.objects2world()[gone, :3, 3], np.tile(REMOVED_PARK, (len(gone), 1)), atol=1e-6)
    assert not scene.model.geom_contype[np.isin(scene.geom_object, gone)].any()
    after = sense_scene(scene, SensorParams(), np.random.default_rng(1), camera2world)
    assert after.object_mask.sum() < before.object_mask.sum() - 500 * len(gone)
    points_world = after.points_world[after.object_mask]
    for j in gone:  # nothing of a removed box is seen where it stood
        assert not np.any(np.all(np.abs(points_world[:, :2] - start_xy[j]) < 0.02, axis=1))


def test_neighbour_hit_when_a_finger_lands_on_the_next_box():
    # The right pad spans x = 0.035..0.0425 m at an opening of 7 cm; box1's near face is at x = 0.038 m.
    scene = boxes_at([(0.0, 0.0), (0.063, 0.0)])
    out = attempt(scene, grasp((0, 0, 0.08), *FROM_ABOVE), opening=0.07)
    assert out.reason == "collision on approach"
    assert "box1" in out.detail
    assert out.target == 0 and 1 in out.touched and out.neighbour_hit
    assert scene.present.all()


def test_no_neighbour_hit_when_the_next_box_is_clear():
    scene = boxes_at([(0.0, 0.0), (0.2, 0.0)])
    box1_before = scene.object2world(1)
    out = attempt(scene, grasp((0, 0, 0.08), *FROM_ABOVE), opening=0.07)
    assert out.success, out
    assert out.target == 0 and out.touched == (0,) and not out.neighbour_hit
    assert scene.present.tolist() == [False, True]
    np.testing.assert_allclose(scene.object2world(1), box1_before, atol=1e-3)


def test_target_is_the_box_the_pads_close_on():
    # Meant for box0, but the pads close on box1: lift and hold are judged on box1.
    scene = boxes_at([(0.0, 0.0), (0.15, 0.0)])
    out = execute(scene, grasp((0.15, 0, 0.08), *FROM_ABOVE), opening=0.07, target=0)
    assert out.success and out.target == 1 and out.touched == (1,) and not out.neighbour_hit
    assert scene.object2world(1)[2, 3] > 0.045 and scene.object2world(0)[2, 3] < 0.001


def test_removed_objects_and_those_that_settle_off_the_area():
    scene = boxes_at([(0.0, 0.0), (0.2, 0.0)])
    assert remove_fallen(scene, area=0.3) == ["box1"]  # its centre is 5 cm outside the 30 cm square
    assert scene.present.tolist() == [True, False]
    scene.step(1.0)  # no contacts and no weight: it stays parked
    np.testing.assert_allclose(scene.object2world(1)[:3, 3], REMOVED_PARK, atol=1e-6)


def pile_assets():
    return [box_object(e, 0.2, f"box{j}") for j, e in enumerate(
        [(0.05, 0.05, 0.10), (0.04, 0.07, 0.05), (0.06, 0.06, 0.03), (0.03, 0.08, 0.04), (0.05, 0.09, 0.06)])]


def test_pile_footprints_do_not_overlap_and_stack_when_there_is_no_room():
    objs = pile_assets()
    for area, stacked in ((0.3, False), (0.02, True)):
        poses, on_others = pile_poses(objs, ClutterParams(area=area), np.random.default_rng(0))
        assert on_others.tolist() == [False] + [stacked] * (len(objs) - 1)
        verts = [np.asarray(o.render.vertices) @ T[:3, :3].T + T[:3, 3] for o, T in zip(objs, poses)]
        centres = np.array([0.5 * (v.min(axis=0) + v.max(axis=0)) for v in verts])
        radii = [np.max(np.linalg.norm(v[:, :2] - c[:2], axis=1)) for v, c in zip(verts, centres)]
        assert np.all(np.abs(centres[:, :2]) <= 0.5 * area)
        bottoms = np.array([v[:, 2].min() for v in verts])
        if not stacked:
            np.testing.assert_allclose(bottoms, DROP_HEIGHT)
            for i in range(len(objs)):
                for j in range(i):
                    assert np.linalg.norm(centres[i, :2] - centres[j, :2]) >= radii[i] + radii[j]
        else:  # each one above the previous: bottom = the one below's top + DROP_HEIGHT
            tops = np.array([v[:, 2].max() for v in verts])
            np.testing.assert_allclose(bottoms[1:], tops[:-1] + DROP_HEIGHT)


def test_piles_are_deterministic_for_a_seed():
    assets = pile_assets()

    def pile(seed):
        scene, rng, _ = make_pile(assets, np.random.SeedSequence([seed, 0]), GripperGeometry(), SimParams(),
                                        ClutterParams())
        return [o.name for o in scene.objs], scene.objects2world(), rng.random()

    names_a, poses_a, next_a = pile(0)
    names_b, poses_b, next_b = pile(0)
    names_c, poses_c, _ = pile(1)
    assert 3 <= len(names_a) <= 5 and len(set(names_a)) == len(names_a)
    assert names_a == names_b and next_a == next_b
    np.testing.assert_array_equal(poses_a, poses_b)
    assert names_a != names_c or not np.allclose(poses_a, poses_c)


def test_clutter_benchmark_writes_results_and_report(tmp_path):
    objects = write_box_objects(tmp_path / "objects")
    out = tmp_path / "out"
    results = run_clutter(objects, scenes=2, seed=0, out_dir=out, planner="random", workers=2)
    saved = json.loads((out / "results.json").read_text())
    assert saved["summary"] == results["summary"] and saved["summary"]["scenes"] == 2
    for r in saved["scenes"]:
        assert sorted(r["objects"]) == ["box_a", "box_b"]  # k = 3..5 capped at the two objects available
        assert set(r["cleared"]) <= set(r["present"]) and 1 <= len(r["attempts"]) <= len(r["present"]) + 2
        assert all(a["success"] or a["reason"] in REASONS for a in r["attempts"])
    s = saved["summary"]
    assert s["attempts"] == sum(len(r["attempts"]) for r in saved["scenes"])
    assert s["clearance_rate"] == pytest.approx(s["cleared"] / s["objects"])
    report = (out / "report.md").read_text()
    assert "| **total** |" in report and "placement_tries" in report and "pad_friction" in report


def test_cli_clutter_mode_errors_are_one_line(tmp_path, capsys):
    objects = write_box_objects(tmp_path / "objects")
    for extra, message in ((["--scenes", "0"], "scenes must be >= 1"), (["--attempts", "2"], "--attempts")):
        rc = main(["sim", "--mode", "clutter", "--objects", str(objects), "-o", str(tmp_path / "out"), *extra])
        err = capsys.readouterr().err
        assert rc != 0 and message in err and len(err.strip().splitlines()) == 1
    with pytest.raises(ConfigError, match="clutter.objects"):
        ClutterParams(objects=(4, 2))


@pytest.mark.skipif(not YCB.is_dir(), reason=f"YCB data not found at {YCB}")
def test_one_ycb_pile_end_to_end(tmp_path):
    from normalgrasp.sim.scene import load_object

    results = run_clutter(YCB, scenes=1, seed=0, out_dir=tmp_path, workers=1,
                          objects=["004_sugar_box", "013_apple", "025_mug", "077_rubiks_cube"])
    s, scene = results["summary"], results["scenes"][0]
    assert s["scenes"] == 1 and 3 <= len(scene["objects"]) <= 4
    attempts = scene["attempts"]
    assert len(attempts) >= 1 and all(a["target"] in scene["present"] for a in attempts)
    for k, a in enumerate(attempts):  # a removed object is off the table: never a target again
        assert a["target"] not in [b["target"] for b in attempts[:k] if b["success"]]
    # the first grasp is planned on the pile as it settled: its centre lies on its target (within the
    # target mesh's bounding box, moved to where it stands, and a pad's half height)
    first = attempts[0]
    mesh = load_object(YCB / first["target"]).render
    standing = np.asarray(mesh.vertices) @ np.array(scene["objects2world"][first["target"]])[:3, :3].T
    standing += np.array(scene["objects2world"][first["target"]])[:3, 3]
    centre = np.array(first["grasp2world"])[:3, 3]
    assert np.all((centre > standing.min(axis=0) - 0.009) & (centre < standing.max(axis=0) + 0.009)), first
    report = (tmp_path / "report.md").read_text()
    assert f"| {len(scene['cleared'])}/{len(scene['present'])} | {len(attempts)} | {s['successes']} |" in report
