"""Physics benchmark: known-answer grasps on boxes, and a small benchmark end to end."""

import json
from pathlib import Path

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the sim extra (mujoco) is not installed")
trimesh = pytest.importorskip("trimesh", reason="the sim extra (trimesh) is not installed")

from conftest import SHARED, load_script  # noqa: E402

from normalgrasp.errors import ConfigError, InputError  # noqa: E402
from normalgrasp.frames import grasps2world_from_axes  # noqa: E402
from normalgrasp.gripper import GripperGeometry  # noqa: E402
from normalgrasp.sim.params import SimParams  # noqa: E402
from normalgrasp.sim.scene import Scene, box_object, read_vhacd_parts  # noqa: E402
from normalgrasp.sim.trial import REASONS, execute  # noqa: E402

YCB = SHARED / "data" / "ycb"
BOX = (0.05, 0.05, 0.10)  # m; narrower than the thesis gripper's 0.10 m opening
SIDE = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))  # closing across x, approach horizontal along +y
SOFT = SimParams(hand_solref=(0.02, 1.0), timestep=0.002)  # the soft hand contacts of sessions 1-5


def scene_with_box(extents=BOX, mass=0.3, params=SimParams()):
    scene = Scene(box_object(extents, mass), GripperGeometry(), params)
    rest = np.eye(4)
    rest[2, 3] = 0.0005
    scene.drop(rest)
    return scene


def grasp(centre, closing, approach):
    return grasps2world_from_axes(np.array([centre]), np.array([closing]), np.array([approach]))[0]


def test_box_grasped_across_faces_from_above_succeeds():
    scene = scene_with_box()
    out = execute(scene, grasp((0, 0, 0.08), (1, 0, 0), (0, 0, -1)), opening=0.07)
    assert out.success, out
    assert out.lift >= 0.045
    assert out.opening == pytest.approx(BOX[0], abs=0.005)  # the pads stop on the faces


def test_box_grasped_from_the_side_succeeds():
    scene = scene_with_box()
    out = execute(scene, grasp((0, 0, 0.04), *SIDE), opening=0.07)
    assert out.success, out


def test_grasp_beside_the_object_is_an_empty_close():
    scene = scene_with_box()
    out = execute(scene, grasp((0.15, 0, 0.04), *SIDE), opening=0.07)
    assert not out.success
    assert out.reason == "empty close"


def test_heavy_box_slips_with_low_friction():
    # 2 kg needs 19.6 N; two pads at 70 N with friction 0.05 hold at most 7 N.
    scene = scene_with_box(mass=2.0, params=SimParams(pad_friction=0.05))
    out = execute(scene, grasp((0, 0, 0.04), *SIDE), opening=0.07)
    assert not out.success
    assert out.reason == "slip"
    assert out.lift < 0.01


def test_same_heavy_box_holds_with_default_friction():
    scene = scene_with_box(mass=2.0)
    out = execute(scene, grasp((0, 0, 0.04), *SIDE), opening=0.07)
    assert out.success, out


def test_approach_through_the_table_collides():
    scene = scene_with_box(extents=(0.05, 0.05, 0.03))
    out = execute(scene, grasp((0, 0, 0.003), (1, 0, 0), (0, 0, -1)), opening=0.07)  # fingertips 6 mm below the table
    assert out.reason == "collision on approach"
    assert "table" in out.detail


def test_opening_narrower_than_the_box_collides_on_approach():
    scene = scene_with_box()
    out = execute(scene, grasp((0, 0, 0.08), (1, 0, 0), (0, 0, -1)), opening=0.04)
    assert out.reason == "collision on approach"
    assert "object" in out.detail


CLEARANCE = 0.002  # m between every hand box and the box at the nominal top grasp below


def top_grasp_with_clearance(scene, palm=CLEARANCE, right_pad=CLEARANCE):
    """``(gripper2world, opening)`` from above, closing across x: the pads' inner faces
    ``CLEARANCE`` outside the box's x faces and the palm's front face ``palm`` m above its top;
    the hand shifted along x so that the right pad's inner face is ``right_pad`` m outside the +x
    face instead (negative: that far into the box)."""
    object2world = scene.objects2world()[0]
    top = object2world[2, 3] + BOX[2]
    shift = right_pad - CLEARANCE
    centre = object2world[:3, 3] + (shift, 0.0, 0.0)
    centre[2] = top + palm + GripperGeometry().palm_front_z  # palm_front_z < 0: behind the pads
    return grasp(centre, (1, 0, 0), (0, 0, -1)), BOX[0] + 2 * CLEARANCE


@pytest.mark.parametrize("rule", ["strict", "tolerant"])
def test_grasp_with_two_millimetres_of_clearance_succeeds_under_both_rules(rule):
    scene = scene_with_box(params=SimParams(contact_rule=rule))
    out = execute(scene, *top_grasp_with_clearance(scene))
    assert out.success, out


@pytest.mark.parametrize("graze, where", [({"palm": -0.0003}, "palm"), ({"right_pad": -0.0003}, "pad_right")])
def test_a_graze_before_closing_fails_only_under_the_strict_rule(graze, where):
    # The palm's front face 0.3 mm into the box top, or the right pad 0.3 mm into the +x face:
    # a contact, but shallower than the tolerant rule's 1 mm.
    assert SimParams().collision_tolerance > 0.0003
    strict = scene_with_box(params=SimParams(contact_rule="strict"))
    out = execute(strict, *top_grasp_with_clearance(strict, **graze))
    assert out.reason == "collision on approach", out
    assert out.detail.startswith(where) and "object" in out.detail
    # the rule of sessions 1-5, with their soft contacts: a pad grazing the box's rim at 0.2 m/s
    # meets it 1.0 mm deep for an instant with the stiff pads, at the tolerance itself
    tolerant = scene_with_box(params=SOFT.replace(contact_rule="tolerant"))
    out = execute(tolerant, *top_grasp_with_clearance(tolerant, **graze))
    assert out.reason != "collision on approach", out


def test_params_are_checked():
    with pytest.raises(ConfigError, match="timestep"):
        SimParams(timestep=0.0)
    with pytest.raises(ConfigError, match="pad_friction"):
        SimParams(pad_friction=-1.0)
    with pytest.raises(ConfigError, match="contact_rule must be one of strict, tolerant, got 'bogus'"):
        SimParams(contact_rule="bogus")


def test_vhacd_parts_are_split_on_o_lines(tmp_path):
    path = tmp_path / "parts.obj"
    cube = trimesh.creation.box(extents=(1, 1, 1))
    text = []
    for k in range(2):
        text.append(f"o convex_{k}")
        text += [f"v {x + 2 * k} {y} {z}" for x, y, z in cube.vertices]
    path.write_text("\n".join(text) + "\n")
    parts = read_vhacd_parts(path)
    assert [len(p) for p in parts] == [8, 8]
    np.testing.assert_allclose(parts[1].mean(axis=0), [2, 0, 0])


def test_coacd_keeps_a_cups_thin_wall_thin_and_is_cached(tmp_path, monkeypatch):
    coacd = pytest.importorskip("coacd", reason="the sim extra (coacd) is not installed")
    from normalgrasp.sim.scene import _solid_hull, coacd_parts

    monkeypatch.setenv("NORMALGRASP_CACHE", str(tmp_path))
    radius, height, wall = 0.05, 0.04, 0.004  # m; a cup with a 4 mm wall and floor
    cup = trimesh.creation.revolve(np.array([[0, 0], [radius, 0], [radius, height], [radius - wall, height],
                                             [radius - wall, wall], [0, wall]]), sections=32)
    hulls = [_solid_hull(p) for p in coacd_parts(cup, b"cup")]
    inside = np.array([[0.0, 0.0, 0.02], [0.03, 0.0, 0.03]])  # in the cup's empty inside
    assert not any(h.contains(inside).any() for h in hulls)
    assert sum(h.volume for h in hulls) < 1.1 * cup.volume  # one hull: 4.2 times the cup
    assert _solid_hull(cup.vertices).volume > 4 * cup.volume

    def refuse(*args, **kwargs):
        raise AssertionError("decomposed again instead of read from the cache")

    monkeypatch.setattr(coacd, "run_coacd", refuse)
    again = coacd_parts(cup, b"cup")
    assert len(again) == len(hulls) and all(p.shape[1] == 3 for p in again)
    monkeypatch.undo()
    monkeypatch.setenv("NORMALGRASP_CACHE", str(tmp_path))
    for cached in (tmp_path / "coacd").glob("*.npz"):
        cached.write_bytes(b"not a zip file")  # a damaged cache is decomposed again
    assert len(coacd_parts(cup, b"cup")) == len(hulls)
    assert SimParams(collision_parts="coacd").collision_parts == "coacd"
    with pytest.raises(ConfigError, match="collision_parts must be one of vhacd, coacd, got 'hull'"):
        SimParams(collision_parts="hull")


def test_an_object_settled_through_the_table_is_told_apart():
    from normalgrasp.sim.trial import fell_through

    box = box_object(BOX, 0.3)  # its lowest point at z = 0 in its own frame
    pose = np.eye(4)
    assert not fell_through(box, pose)
    pose[2, 3] = -0.002  # resting 2 mm into the soft table: still on it
    assert not fell_through(box, pose)
    pose[2, 3] = -0.5
    assert fell_through(box, pose)


def test_many_parts_on_the_table_rest_on_it_and_an_overflowing_arena_is_unstable(monkeypatch):
    import normalgrasp.sim.scene as scene_module

    mujoco.set_mju_user_warning(lambda message: None)
    tile = trimesh.creation.box(extents=(0.005, 0.005, 0.005)).vertices + [0, 0, 0.0025]
    parts = [tile + [0.005 * i, 0.005 * j, 0] for i in range(8) for j in range(8)]  # a 4 cm slab in 64 parts
    slab = trimesh.creation.box(extents=(0.04, 0.04, 0.005))
    slab.apply_translation([0.0175, 0.0175, 0.0025])
    tiles = scene_module.ObjectAsset("tiles", slab, parts, 0.1, "given")
    rest, params = np.eye(4), SimParams(settle_time=0.1)
    rest[2, 3] = 0.0005
    scene = Scene(tiles, GripperGeometry(), params)
    assert abs(scene.drop(rest)[2, 3]) < 0.001 and not scene.unstable()
    monkeypatch.setattr(scene_module, "ARENA", "4M")  # too small for the parts' contacts: MuJoCo drops them
    scene = Scene(tiles, GripperGeometry(), params)
    assert scene.drop(rest)[2, 3] < -0.01 and scene.unstable()


def test_only_an_object_whose_shipped_parts_fill_its_walls_is_decomposed_again(tmp_path, monkeypatch):
    pytest.importorskip("coacd", reason="the sim extra (coacd) is not installed")
    from normalgrasp.sim.scene import collision_parts, load_object

    monkeypatch.setenv("NORMALGRASP_CACHE", str(tmp_path / "cache"))
    objects = write_box_objects(tmp_path / "objects")
    cup = trimesh.creation.revolve(np.array([[0, 0], [0.04, 0], [0.04, 0.05], [0.036, 0.05], [0.036, 0.004],
                                             [0, 0.004]]), sections=32)
    folder = objects / "cup"
    folder.mkdir()
    cup.export(folder / "nontextured.ply")
    hull = cup.convex_hull  # one part that fills the cup: 4 times its volume, as V-HACD fills a bowl
    (folder / "textured_vhacd.obj").write_text("o convex_0\n" + "".join(f"v {x} {y} {z}\n" for x, y, z in hull.vertices))
    coacd = SimParams(collision_parts="coacd")
    shipped, again = load_object(folder), load_object(folder, coacd)
    assert (shipped.parts_source, len(shipped.parts)) == ("V-HACD", 1)
    assert again.parts_source == "CoACD" and len(again.parts) > 1
    inside = np.array([[0.0, 0.0, 0.03]])
    assert not any(h.contains(inside)[0] for h in collision_parts(again))
    box = load_object(objects / "box_a", coacd)  # its one part is the box itself: kept
    assert (box.parts_source, len(box.parts)) == ("V-HACD", 1)


def write_box_objects(root: Path) -> Path:
    """Two box objects in the YCB folder layout (render PLY, one-part V-HACD OBJ, MANIFEST)."""
    rows = ["name,mass_kg_approx"]
    for name, extents in (("box_a", (0.05, 0.06, 0.08)), ("box_b", (0.04, 0.07, 0.05))):
        folder = root / name
        folder.mkdir(parents=True)
        box = trimesh.creation.box(extents=extents)
        box.apply_translation([0, 0, 0.5 * extents[2]])
        box.export(folder / "nontextured.ply")
        (folder / "textured_vhacd.obj").write_text(
            "o convex_0\n" + "".join(f"v {x} {y} {z}\n" for x, y, z in box.vertices)
            + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in box.faces))
        rows.append(f"{name},0.2")
    (root / "MANIFEST.csv").write_text("\n".join(rows) + "\n")
    return root


@pytest.mark.parametrize("planner", ["normalgrasp", "random"])
def test_small_benchmark_writes_report_and_results(tmp_path, planner):
    from normalgrasp.sim.benchmark import run_benchmark

    objects = write_box_objects(tmp_path / "objects")
    out = tmp_path / "out"
    results = run_benchmark(objects, trials=2, mode="partial", seed=0, out_dir=out, planner=planner, workers=2)
    assert (out / "report.md").is_file() and (out / "success_rate.png").is_file()
    saved = json.loads((out / "results.json").read_text())
    assert saved["summary"]["trials"] == 4
    assert {r["object"] for r in saved["trials"]} == {"box_a", "box_b"}
    assert all(r["success"] or r["reason"] in REASONS for r in saved["trials"])
    report = (out / "report.md").read_text()
    assert "| **Success Rate** |" in report and "pad_friction" in report
    assert report.splitlines()[0].endswith("thesis gripper, strict contact rule")
    if planner == "normalgrasp" and any(r["attempts"] for r in saved["trials"]):
        assert "## Trials seen" in report  # PNGs of executed trials, drawn with the viewer
        images = sorted((out / "trials").glob("*.png"))
        assert images and all(p.stat().st_size > 10_000 for p in images)
    assert results["meta"]["objects"]["box_a"]["mass_kg"] == pytest.approx(0.2)


def test_benchmark_is_deterministic_in_its_placements(tmp_path):
    from normalgrasp.sim.benchmark import run_benchmark

    objects = write_box_objects(tmp_path / "objects")
    a = run_benchmark(objects, 1, "partial", 3, tmp_path / "a", planner="random", workers=1, objects=["box_a"])
    b = run_benchmark(objects, 1, "partial", 3, tmp_path / "b", planner="random", workers=2, objects=["box_a"])
    assert a["trials"][0]["object2world"] == b["trials"][0]["object2world"]
    assert a["trials"][0]["success"] == b["trials"][0]["success"]


def test_a_run_of_one_object_repeats_its_trials_of_the_full_run(tmp_path):
    from normalgrasp.sim.benchmark import run_benchmark

    objects = write_box_objects(tmp_path / "objects")
    full = run_benchmark(objects, 1, "partial", 3, tmp_path / "full", planner="random", workers=2)
    alone = run_benchmark(objects, 1, "partial", 3, tmp_path / "alone", planner="random", workers=1, objects=["box_b"])
    second = [r for r in full["trials"] if r["object"] == "box_b"][0]
    assert alone["trials"][0]["object2world"] == second["object2world"]  # the second folder, not the first's seed
    assert alone["trials"][0]["camera2world"] == second["camera2world"]


def test_ray_engine_runs_the_same_trials_as_the_forked_processes(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray", reason="the ray extra is not installed: pip install 'normalgrasp[ray]'")
    from normalgrasp.sim import benchmark

    objects = write_box_objects(tmp_path / "objects")
    assert not ray.is_initialized()  # a process connected to Ray forks children that may crash (its gRPC threads)
    runs = {"local": benchmark.run_benchmark(objects, 1, "partial", 3, tmp_path / "local", workers=2)}
    monkeypatch.setattr(benchmark, "_run_forked", None)  # the trials run on Ray or not at all
    runs["ray"] = benchmark.run_benchmark(objects, 1, "partial", 3, tmp_path / "ray", workers=2, engine="ray")
    assert not ray.is_initialized(), "the Ray instance the run started was left running"

    def untimed(record):
        return {k: v for k, v in record.items() if k not in ("seconds", "planning_seconds")}

    assert any(r["attempts"] for r in runs["local"]["trials"]), \
        f"no grasp executed: nothing compared ({[(r['reason'], r['planner_reason']) for r in runs['local']['trials']]})"
    assert [untimed(r) for r in runs["ray"]["trials"]] == [untimed(r) for r in runs["local"]["trials"]]
    assert runs["ray"]["summary"]["successes"] == runs["local"]["summary"]["successes"]
    assert (runs["local"]["meta"]["engine"], runs["ray"]["meta"]["engine"]) == ("local", "ray")


def test_missing_objects_dir_is_a_clear_error(tmp_path):
    from normalgrasp.sim.benchmark import run_benchmark

    with pytest.raises(InputError, match="not found"):
        run_benchmark(tmp_path / "nope", 1, "partial", 0, tmp_path / "out")


@pytest.mark.skipif(not YCB.is_dir(), reason=f"YCB data not found at {YCB}")
def test_two_ycb_objects_two_trials_end_to_end(tmp_path):
    from normalgrasp.sim.benchmark import run_benchmark

    results = run_benchmark(YCB, 2, "complete", 0, tmp_path, workers=2, objects=["004_sugar_box", "025_mug"])
    trials = results["trials"]
    assert sorted(t["object"] for t in trials) == ["004_sugar_box"] * 2 + ["025_mug"] * 2
    assert all(t["planner_reason"] is None and len(t["attempts"]) == 1 for t in trials)  # a grasp on every complete cloud
    # the sugar box (its mesh: 4.95 x 9.42 x 17.6 cm) is solved on complete clouds (10/10 in docs/benchmark.md):
    # each trial lifts it, grasped across its 9.4 or its 5 cm, and the pads stop on the faces the detector found
    for trial in (t for t in trials if t["object"] == "004_sugar_box"):
        grasp = trial["attempts"][0]
        assert trial["success"] and grasp["lift"] >= 0.045, trial
        assert min(abs(grasp["width"] - 0.0942), abs(grasp["width"] - 0.0495)) < 0.005, grasp
        assert abs(grasp["closed_opening"] - grasp["width"]) < 0.003, grasp  # stiff pads give about 1 mm each
    report = (tmp_path / "report.md").read_text()
    for name, row in results["summary"]["per_object"].items():  # the report's table is the results'
        assert f"| {name} | {row['successes']}/{row['trials']} |" in report
    assert results["meta"]["objects"]["004_sugar_box"]["mass_source"] == "MANIFEST mass_kg_approx"


@pytest.mark.parametrize("params, lifts", [(SimParams(), True), (SOFT, False)])
def test_a_thin_rod_is_held_only_by_stiff_pads(params, lifts):
    # a 19 mm cylinder standing upright (the YCB marker's diameter), 0.3 kg: under MuJoCo's default
    # softness 70 N pads sink through it and squeeze it out; each stiff pad gives about 1 mm
    from normalgrasp.sim.scene import ObjectAsset

    rod = trimesh.creation.cylinder(radius=0.0095, height=0.10, sections=32)
    rod.apply_translation((0, 0, 0.05))
    scene = Scene(ObjectAsset("rod", rod, [np.asarray(rod.vertices)], 0.3, "given"), GripperGeometry(), params)
    rest = np.eye(4)
    rest[2, 3] = 0.0005
    scene.drop(rest)
    out = execute(scene, grasp((0, 0, 0.05), *SIDE), opening=0.05)
    assert out.success is lifts, out
    if lifts:
        assert 0.015 < out.opening < 0.019
    else:
        assert out.reason == "empty close"


def two_part_object():
    """A render mesh (a 4 cm cube) inside collision parts that stick 5 mm out of it: two
    overlapping 5 x 5 x 3 cm boxes stacked to 5 cm."""
    from normalgrasp.sim.scene import ObjectAsset

    render = trimesh.creation.box(extents=(0.04, 0.04, 0.04))
    render.apply_translation((0, 0, 0.025))
    parts = []
    for z in (0.015, 0.035):
        part = trimesh.creation.box(extents=(0.05, 0.05, 0.03))
        part.apply_translation((0, 0, z))
        parts.append(np.asarray(part.vertices))
    return ObjectAsset("two_parts", render, parts, 0.2, "given")


def test_the_camera_sees_the_collision_parts_or_the_render_mesh():
    from normalgrasp.sim.scene import seen_surface
    from normalgrasp.sim.sensor import SensorParams, sense

    obj = two_part_object()
    camera2world = np.array([[0, -1, 0, 0], [-1, 0, 0, 0], [0, 0, -1, 0.6], [0, 0, 0, 1.0]])  # 0.6 m above, looking down
    tops = {}
    for surface in ("collision", "render"):
        cloud = sense(seen_surface(obj, surface), np.eye(4), (0.5, 0.5, 0.02), camera2world, "partial",
                      SensorParams(surface=surface, sigma_1m=0.0), np.random.default_rng(0))
        tops[surface] = cloud.points_world[cloud.object_mask]
    assert tops["collision"][:, 2].max() == pytest.approx(0.05, abs=1e-4)  # the parts' top, 5 mm above the mesh's
    assert tops["render"][:, 2].max() == pytest.approx(0.045, abs=1e-4)
    reach = {k: np.abs(v[:, :2]).max() for k, v in tops.items()}
    assert reach["collision"] - reach["render"] == pytest.approx(0.005, abs=0.002)


def test_complete_samples_lie_on_the_outer_surface_of_the_parts():
    from normalgrasp.sim.scene import seen_surface
    from normalgrasp.sim.sensor import SensorParams, sense

    obj = two_part_object()
    sensor = SensorParams(sigma_1m=0.0)
    camera2world = np.array([[0, -1, 0, 0], [-1, 0, 0, 0], [0, 0, -1, 0.6], [0, 0, 0, 1.0]])
    cloud = sense(seen_surface(obj), np.eye(4), (0.5, 0.5, 0.02), camera2world, "complete", sensor, np.random.default_rng(0))
    p = cloud.points_world[cloud.object_mask]
    outer = np.maximum(np.abs(p[:, :2]).max(axis=1) - 0.025, np.maximum(-p[:, 2], p[:, 2] - 0.05))
    assert len(p) > 500 and np.abs(outer).max() < 1e-6  # none on the faces where the two parts overlap


def test_execution_error_is_drawn_per_trial_and_moves_the_executed_pose():
    from normalgrasp.sim.trial import execution_errors, with_error

    exact = execution_errors(np.random.SeedSequence([0, 1, 2]), SimParams(), 3)
    assert all(np.all(t == 0) and np.all(r == 0) for t, r in exact)
    noisy = SimParams(pose_noise=0.003, angle_noise=np.radians(2))
    a = execution_errors(np.random.SeedSequence([0, 1, 2]), noisy, 3)
    b = execution_errors(np.random.SeedSequence([0, 1, 2]), noisy, 3)
    c = execution_errors(np.random.SeedSequence([0, 1, 3]), noisy, 3)
    assert all(np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1]) for x, y in zip(a, b))  # deterministic
    assert not np.array_equal(a[0][0], c[0][0])  # another trial, another error
    pose = grasp((0.1, 0.0, 0.05), (1, 0, 0), (0, 0, -1))
    moved = with_error(pose, np.array([0.002, 0.0, 0.0]), np.array([0.0, 0.0, np.pi / 2]))
    assert np.allclose(moved[:3, 3], (0.102, 0.0, 0.05))  # moved, and turned about its own centre
    assert np.allclose(moved[:3, 0], (0, 1, 0)) and np.allclose(moved[:3, 2], (0, 0, -1))


def test_a_grasp_with_little_room_fails_under_execution_error_and_holds_without():
    # the top grasp with 2 mm between each pad and the box: an arm 5 mm off puts a pad on the box
    clean = scene_with_box()
    pose, opening = top_grasp_with_clearance(clean)
    assert execute(clean, pose, opening).success
    from normalgrasp.sim.trial import with_error

    off = scene_with_box()
    out = execute(off, with_error(pose, np.array([0.005, 0.0, 0.0]), np.zeros(3)), opening)
    assert out.reason == "collision on approach", out


def test_the_unseen_objects_load_as_their_primitives_with_their_masses(tmp_path):
    """benchmarks/make_unseen_objects.py: each object's collision parts are its primitives, its
    mass the manifest's; the hammer is a 28 mm handle 260 mm long with a 110 x 26 x 30 mm head."""
    from normalgrasp.sim.scene import collision_parts, list_objects, load_object

    module = load_script("make_unseen_objects")
    names = module.write(tmp_path)
    assert [f.name for f in list_objects(tmp_path)] == sorted(names)
    specs = module.objects()
    for folder in list_objects(tmp_path):
        obj = load_object(folder)
        mass, parts = specs[obj.name]
        assert obj.mass == pytest.approx(mass) and obj.mass_source == "MANIFEST mass_kg_approx"
        assert len(collision_parts(obj)) == len(parts)
    hammer = load_object(tmp_path / "hammer")
    assert hammer.render.extents == pytest.approx([0.286, 0.11, 0.03], abs=1e-4)
    handle, head = collision_parts(hammer)
    assert handle.volume == pytest.approx(np.pi * 0.014 ** 2 * 0.26, rel=0.02)  # 24 sides: 1.1% short of the circle
    assert head.volume == pytest.approx(0.026 * 0.11 * 0.03, rel=1e-6)


@pytest.mark.parametrize("surface, success", [("pads", False), ("fingers", True)])
def test_a_box_held_by_the_finger_bodies_alone_counts_only_when_the_whole_finger_grips(surface, success):
    # a side grasp of a box 30 mm deep whose pads (the fingertips) reach 3 mm past its far face:
    # the finger bodies behind them close on the box, the pads on nothing (the palm stays 14 mm
    # short of the near face). The default rule ('pads', the surfaces the detector scores) calls
    # it an empty close; 'fingers' (a hand whose whole inner face grips) lifts the box
    g, extents = GripperGeometry(), (0.05, 0.03, 0.10)
    scene = scene_with_box(extents=extents, params=SimParams(grip_surface=surface))
    centre_y = scene.objects2world()[0][1, 3] + 0.5 * extents[1] + 0.5 * g.pad_height + 0.003
    out = execute(scene, grasp((0, centre_y, 0.04), *SIDE), opening=0.07)
    assert out.success is success, out
    if not success:
        assert out.reason == "empty close"


def test_the_grip_surface_is_checked():
    with pytest.raises(ConfigError, match="grip_surface must be one of pads, fingers, got 'palm'"):
        SimParams(grip_surface="palm")
