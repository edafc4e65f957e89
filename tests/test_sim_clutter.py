"""Clutter removal: scenes of generated boxes (scattered, VGN's pile and packed), cleared by the
detector; the end rules; neighbour hits; determinism."""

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
    WALL_HEIGHT, ClutterParams, attempt, box_walls, clear_table, make_scene, pile_poses, remove_fallen, round_end,
    run_clutter, scattered_poses, sense_scene)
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


def test_an_object_flung_off_the_table_is_lost_not_sensed():
    """A simulation glitch can fling an object metres away, above the floor: the round counts it
    lost instead of aiming the camera at it (session 18: an empty view crashed a packed round)."""
    from normalgrasp.sim.scene import TABLE_HALF

    scene = boxes_at([(0.0, 0.0), (0.2, 0.0)])
    scene.data.qpos[scene.qadrs[1]:scene.qadrs[1] + 3] = (-23.6, -49.3, 16.0)  # where it went, m
    mujoco = pytest.importorskip("mujoco")
    mujoco.mj_forward(scene.model, scene.data)
    assert remove_fallen(scene) == []  # above the table's height: not fallen
    assert remove_fallen(scene, area=2 * TABLE_HALF[0]) == ["box1"]
    assert scene.present.tolist() == [True, False]


def pile_assets():
    return [box_object(e, 0.2, f"box{j}") for j, e in enumerate(
        [(0.05, 0.05, 0.10), (0.04, 0.07, 0.05), (0.06, 0.06, 0.03), (0.03, 0.08, 0.04), (0.05, 0.09, 0.06)])]


def test_pile_footprints_do_not_overlap_and_stack_when_there_is_no_room():
    objs = pile_assets()
    for area, stacked in ((0.3, False), (0.02, True)):
        poses, on_others = scattered_poses(objs, ClutterParams(area=area), np.random.default_rng(0))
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
        scene, rng, _ = make_scene(assets, np.random.SeedSequence([seed, 0]), GripperGeometry(), SimParams(),
                                        ClutterParams())
        return [o.name for o in scene.objs], scene.objects2world(), rng.random()

    names_a, poses_a, next_a = pile(0)
    names_b, poses_b, next_b = pile(0)
    names_c, poses_c, _ = pile(1)
    assert 3 <= len(names_a) <= 5 and len(set(names_a)) == len(names_a)
    assert names_a == names_b and next_a == next_b
    np.testing.assert_array_equal(poses_a, poses_b)
    assert names_a != names_c or not np.allclose(poses_a, poses_c)


def test_end_rules_on_synthetic_outcomes():
    # outcomes per view: True lifted, False failed grasp, None no grasp found
    vgn, capped = ClutterParams(layout="pile"), ClutterParams()
    assert (vgn.end_rule, vgn.objects, capped.end_rule, capped.objects) == ("vgn", (5, 5), "capped", (3, 5))
    assert ClutterParams(layout="packed").end_rule == "vgn"
    assert round_end([], 5, 5, vgn) is None
    assert round_end([True, False], 4, 5, vgn) is None
    assert round_end([True, False, False], 4, 5, vgn) == "failures"
    assert round_end([False, True, False], 4, 5, vgn) is None
    assert round_end([True, None], 4, 5, vgn) == "no grasp"  # VGN: a view without a grasp ends the round
    assert round_end([None], 5, 5, vgn) == "no grasp"
    assert round_end([True, False, True, True, True, True], 0, 5, vgn) == "clear"
    assert round_end([False, True] * 4 + [False], 1, 5, vgn) is None  # no attempt cap
    # capped (scattered): a view without a grasp is a failure, k + 2 views at most
    assert round_end([True, None], 4, 5, capped) is None
    assert round_end([True, None, False], 4, 5, capped) == "failures"
    assert round_end([True, None, True, False, True, False], 2, 5, capped) is None
    assert round_end([True, None, True, False, True, False, True], 1, 5, capped) == "attempt limit"
    assert round_end([True, True, True], 0, 3, capped) == "clear"
    with pytest.raises(ConfigError, match="clutter.layout"):
        ClutterParams(layout="heap")
    with pytest.raises(ConfigError, match="clutter.end_rule"):
        ClutterParams(end_rule="never")


def test_a_view_without_a_grasp_ends_a_vgn_round_but_not_a_capped_one(monkeypatch):
    import normalgrasp.sim.clutter as clutter
    from normalgrasp.sim.planners import Plan

    empty = Plan(np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0), [], "no candidate", 0.0, np.zeros(0),
                 np.zeros(0, bool), np.zeros(0))
    monkeypatch.setattr(clutter, "plan", lambda *args: empty)
    scene = boxes_at([(0.0, 0.0), (0.12, 0.0)])
    for rule, views, stop in (("vgn", 1, "no grasp"), ("capped", 2, "failures")):
        attempts, end = clear_table(scene, np.random.default_rng(0), "normalgrasp", DetectorConfig(), SensorParams(),
                                    ClutterParams(end_rule=rule))
        assert end == stop and len(attempts) == views and all(a["reason"] == "no grasp" for a in attempts)
    records = [{"present": ["box0", "box1"], "cleared": [], "stacked": [], "outside": [], "lost": [], "stop": "no grasp",
                "attempts": attempts}]
    s = clutter.summarise_clutter(records)
    assert (s["attempts"], s["grasps"], s["grasp_success_rate"], s["success_rate"]) == (2, 0, 0.0, 0.0)


def tall_boxes():
    """Boxes whose tallest likely stable pose stands on their smallest face (known heights, m)."""
    extents = [(0.04, 0.05, 0.12), (0.05, 0.06, 0.10), (0.03, 0.06, 0.09), (0.05, 0.05, 0.08), (0.04, 0.07, 0.11),
               (0.06, 0.04, 0.09)]
    return [box_object(e, 0.2, f"box{j}") for j, e in enumerate(extents)], {f"box{j}": max(e) for j, e in enumerate(extents)}


def posed_bounds(obj, object2world):
    verts = np.asarray(obj.render.vertices) @ object2world[:3, :3].T + object2world[:3, 3]
    return verts.min(axis=0), verts.max(axis=0)


def test_packed_layout_stands_five_objects_without_contact():
    assets, heights = tall_boxes()
    clutter = ClutterParams(layout="packed")
    scene, _, placement = make_scene(assets, np.random.SeedSequence([0, 0]), GripperGeometry(), SimParams(), clutter)
    assert len(scene.objs) == 5 and scene.present.all() and placement["unplaced"] == placement["outside"] == []
    for j, obj in enumerate(scene.objs):
        lo, hi = posed_bounds(obj, scene.object2world(j))
        assert hi[2] - lo[2] == pytest.approx(heights[obj.name], abs=0.002)  # standing on its smallest face
        assert abs(lo[2]) < 0.002  # on the table
        assert np.all(np.abs(np.r_[lo[:2], hi[:2]]) <= 0.5 * clutter.area + 0.002)
        assert scene.place(j, scene.object2world(j)).size == 0  # touches no other object
    # no room in a 12 cm square: fewer stand, the others are tried and left out, none touch
    scene, _, placement = make_scene(assets, np.random.SeedSequence([0, 0]), GripperGeometry(), SimParams(),
                                     ClutterParams(layout="packed", area=0.12))
    assert 1 <= len(scene.objs) < 5 and len(scene.objs) + len(placement["unplaced"]) == len(assets)
    assert all(scene.place(j, scene.object2world(j)).size == 0 for j in range(len(scene.objs)))


def test_pile_layout_drops_five_objects_into_a_box_then_removes_it():
    assets, _ = tall_boxes()
    clutter = ClutterParams(layout="pile")
    objs = assets[:5]
    poses = pile_poses(objs, clutter, np.random.default_rng(0))
    bounds = [posed_bounds(o, T) for o, T in zip(objs, poses)]
    lows, highs = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
    assert np.all(np.abs(np.r_[lows[:, :2], highs[:, :2]]) <= 0.5 * clutter.box - DROP_HEIGHT + 1e-9)  # inside the box
    np.testing.assert_allclose(lows[:, 2], np.r_[DROP_HEIGHT, highs[:-1, 2] + DROP_HEIGHT])  # a column, 5 mm apart
    for (centre, half), axis in zip(box_walls(clutter.box), (0, 0, 1, 1)):  # two walls across x, two across y
        assert abs(centre[axis]) - half[axis] == pytest.approx(0.5 * clutter.box)  # inner face at +-box/2
        assert half[1 - axis] > 0.5 * clutter.box and centre[1 - axis] == 0  # spans the whole side
        assert centre[2] == pytest.approx(half[2]) and 2 * half[2] == pytest.approx(WALL_HEIGHT)  # on the table
    scene, _, placement = make_scene(assets, np.random.SeedSequence([0, 0]), GripperGeometry(), SimParams(), clutter)
    assert len(scene.objs) == 5 and len(set(o.name for o in scene.objs)) == 5
    assert len(scene.wall_geoms) == 4 and not scene.model.geom_contype[scene.wall_geoms].any()
    assert scene.present.sum() + len(placement["outside"]) == 5
    for j in np.flatnonzero(scene.present):  # settled on the table or on the others, inside the area
        lo, hi = posed_bounds(scene.objs[j], scene.object2world(j))
        assert lo[2] > -0.002 and np.all(np.abs(0.5 * (lo + hi)[:2]) <= 0.5 * clutter.area)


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
    for extra, message in ((["--scenes", "0"], "scenes must be >= 1"), (["--attempts", "2"], "--attempts"),
                           (["--layout", "packed", "--objects-per-scene", "0"], "--objects-per-scene must be >= 1")):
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
