"""Bad input: one line on stderr, a non-zero exit, no traceback and no output file."""

import subprocess
import sys

import numpy as np
import pytest

from normalgrasp import scenes


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "normalgrasp", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.fixture
def box_file(tmp_path):
    points, normals = scenes.box_on_table(spacing=0.003)
    camera = [0.5, 0.0, 0.6]
    # in the camera frame with the camera at the origin: shift so the camera is at (0, 0, 0)
    path = tmp_path / "box.npy"
    np.save(path, np.concatenate([points - camera, normals], axis=1))
    return path


def check_fails(proc, out, *words):
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for w in words:
        assert w in lines[0], lines[0]
    assert not out.exists()


def library_result(path, complete=False):
    """What the library finds on the cloud file ``path`` with the default configuration
    (``complete``: as ``--complete`` declares the cloud, normals oriented outward)."""
    from normalgrasp import detect, load_cloud
    from normalgrasp.config import DetectorConfig

    return detect(load_cloud(path), config=DetectorConfig().replace(normals={"orientation": "outward"}) if complete else None)


def box_widths_along(closing):
    """The 5 x 7 cm box's thickness along each closing axis ``(n, 3)`` (its faces are normal to x and y)."""
    along_x, along_y = np.abs(closing[:, 0]) > 0.99, np.abs(closing[:, 1]) > 0.99
    assert np.all(along_x | along_y)
    return np.where(along_x, 0.05, 0.07)


def test_detect_writes_the_grasps_the_library_finds_and_a_table(box_file, tmp_path):
    import json

    out = tmp_path / "grasps.json"
    # the box fixture is every face of the box, a complete cloud: declared so, the widths are the box's
    # (as a single view, completion would guess a far side beyond the seen one)
    proc = run("detect", box_file, "-o", out, "--complete")
    assert proc.returncode == 0, proc.stderr
    want = library_result(box_file, complete=True)
    grasps = json.loads(out.read_text())["grasps"]
    assert len(grasps) == len(want) == 10
    np.testing.assert_allclose([g["pose"] for g in grasps], want.grasps2world, atol=1e-8)
    np.testing.assert_allclose([g["width"] for g in grasps], want.widths, atol=1e-8)
    np.testing.assert_allclose([g["robust_score"] for g in grasps], want.robust_scores, atol=1e-8)
    np.testing.assert_allclose([g["contacts"] for g in grasps], want.contacts_world, atol=1e-8)
    np.testing.assert_allclose(want.widths, box_widths_along(want.grasps2world[:, :3, 0]), atol=0.005)
    lines = proc.stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.split()[:2] == ["rank", "score"])
    rows = [line.split() for line in lines[header + 1:header + 11]]
    assert [int(r[0]) for r in rows] == list(range(1, 11))  # rank, score, band, robust, conf, width mm, x, y, z
    np.testing.assert_allclose([float(r[1]) for r in rows], want.scores, atol=5e-4)
    np.testing.assert_allclose([float(r[5].rstrip("*")) for r in rows], 1000 * want.widths, atol=0.05)
    np.testing.assert_allclose([[float(v) for v in r[6:9]] for r in rows], want.grasps2world[:, :3, 3], atol=5e-4)
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("10 grasps in ") and last.endswith(f"-> {out}")


def test_graspnet_format(box_file, tmp_path):
    out = tmp_path / "grasps.npy"
    assert run("detect", box_file, "-o", out, "--format", "graspnet", "--quiet", "--complete").returncode == 0
    array = np.load(out)
    want = library_result(box_file, complete=True)
    np.testing.assert_allclose(array, want.to_graspnet(), atol=1e-12)
    assert array.shape == (10, 17)
    # GraspNet's rotation columns: approach, closing, approach x closing; then width, height (the pad's) and
    # depth (to the fingertips)
    R = array[:, 4:13].reshape(-1, 3, 3)
    np.testing.assert_allclose(R[:, :, 0], want.grasps2world[:, :3, 2], atol=1e-12)
    np.testing.assert_allclose(R[:, :, 1], want.grasps2world[:, :3, 0], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    np.testing.assert_allclose(array[:, 1], box_widths_along(R[:, :, 1]), atol=0.005)
    np.testing.assert_allclose(array[:, 2:4], np.tile([0.0175, 0.00875], (10, 1)), atol=1e-12)
    np.testing.assert_allclose(array[:, 13:16], want.grasps2world[:, :3, 3], atol=1e-12)


@pytest.mark.parametrize("content,words", [
    ("", ("empty",)),
    ("nan nan nan\nnan nan nan\n", ("NaN",)),
    ("1 2\n3 4\n", ("3 columns",)),
    ("a b c\n", ("numbers",)),
])
def test_bad_text_clouds(tmp_path, content, words):
    path = tmp_path / "bad.xyz"
    path.write_text(content)
    out = tmp_path / "g.json"
    check_fails(run("detect", path, "-o", out), out, *words)


def test_millimetre_cloud_suggests_units(box_file, tmp_path):
    import json

    data = np.load(box_file)
    mm, metres = tmp_path / "mm.npy", tmp_path / "m.npy"
    np.save(mm, data[:, :3] * 1000)
    np.save(metres, data[:, :3])
    out = tmp_path / "g.json"
    check_fails(run("detect", mm, "-o", out), out, "--units mm")
    # the box's every face is sampled: a complete cloud, declared so (a single view's guessed far
    # side would stand beside faces it already has)
    proc = run("detect", mm, "-o", out, "--units", "mm", "--complete", "--quiet")
    assert proc.returncode == 0, proc.stderr
    poses = [g["pose"] for g in json.loads(out.read_text())["grasps"]]
    assert len(poses)
    np.testing.assert_allclose(poses, library_result(metres, complete=True).grasps2world, atol=1e-6)  # the metre cloud's


def test_truncated_pcd(tmp_path):
    path = tmp_path / "t.pcd"
    path.write_text("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 100\nHEIGHT 1\nPOINTS 100\nDATA binary\n")
    out = tmp_path / "g.json"
    check_fails(run("detect", path, "-o", out), out, "t.pcd")


def test_depth_image_without_intrinsics(tmp_path):
    path = tmp_path / "depth.npy"
    np.save(path, np.full((48, 64), 0.8, dtype=np.float32))
    out = tmp_path / "g.json"
    check_fails(run("detect", path, "-o", out), out, "--intrinsics")


THESIS_GRIPPER = """name = "mine"
max_opening = 0.10
pad_width = 0.0175
pad_height = 0.0175
finger_thickness = 0.0075
finger_depth = 0.0175
finger_length = 0.0475
palm_size = [0.21, 0.04, 0.08]
"""


def test_invalid_gripper_file_names_the_field(box_file, tmp_path):
    gripper = tmp_path / "g.toml"
    gripper.write_text(THESIS_GRIPPER.replace("max_opening = 0.10", "max_opening = -0.1"))
    out = tmp_path / "g.json"
    check_fails(run("detect", box_file, "-o", out, "--gripper", gripper), out, "max_opening")
    gripper.write_text(THESIS_GRIPPER.replace("max_opening", "max_openin"))
    check_fails(run("detect", box_file, "-o", out, "--gripper", gripper), out, "max_openin")


def test_gripper_file_with_missing_fields_is_refused_by_name(box_file, tmp_path):
    from normalgrasp.errors import ConfigError
    from normalgrasp.gripper import PRESETS, load_gripper

    gripper = tmp_path / "g.toml"
    gripper.write_text("max_opening = 0.085\npad_width = 0.02\n")
    out = tmp_path / "g.json"
    proc = run("detect", box_file, "-o", out, "--gripper", gripper)
    check_fails(proc, out, "missing", "name", "pad_height", "palm_size")
    assert proc.returncode == ConfigError.exit_code
    config = tmp_path / "c.toml"
    config.write_text("[gripper]\n" + "\n".join(THESIS_GRIPPER.splitlines()[1:]))
    check_fails(run("detect", box_file, "-o", out, "--config", config), out, "missing", "name")
    gripper.write_text(THESIS_GRIPPER)
    assert load_gripper(gripper).name == "mine"
    assert [load_gripper(name).name for name in PRESETS] == list(PRESETS)


def test_no_plane(tmp_path):
    rng = np.random.default_rng(0)
    d = rng.normal(size=(5000, 3))
    sphere = 0.3 * d / np.linalg.norm(d, axis=1, keepdims=True) + [0, 0, 1.0]
    path = tmp_path / "sphere.npy"
    np.save(path, sphere)
    out = tmp_path / "g.json"
    check_fails(run("detect", path, "-o", out), out, "--no-table")


def test_plane_only_is_a_result_with_a_reason(tmp_path):
    points, _ = scenes.plane_surface(0.4, 0.004)
    path = tmp_path / "plane.npy"
    np.save(path, points - [0.5, 0.0, 0.6])
    out = tmp_path / "g.json"
    proc = run("detect", path, "-o", out)
    assert proc.returncode == 5
    assert "no object" in proc.stderr and "Traceback" not in proc.stderr


def test_missing_input_and_unknown_format(tmp_path):
    out = tmp_path / "g.json"
    check_fails(run("detect", tmp_path / "none.pcd", "-o", out), out, "not found")
    odd = tmp_path / "x.abc"
    odd.write_text("1 2 3\n")
    check_fails(run("detect", odd, "-o", out), out, "unknown format")


class _RunsCode:
    """Pickles to a call of ``os.system``: what a crafted .npy file carries."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import os

        return (os.system, (f"touch {self.marker}",))


def test_a_pickled_npy_that_would_run_code_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "ran"
    payload = np.empty((), dtype=object)
    payload[()] = {"depth": _RunsCode(marker), "intrinsics_matrix": np.eye(3)}
    path = tmp_path / "frame.npy"
    np.save(path, payload, allow_pickle=True)
    out = tmp_path / "g.json"
    check_fails(run("detect", path, "-o", out), out, "refused", "system")
    assert not marker.exists()


def test_a_pickled_dict_of_arrays_still_loads(tmp_path):
    # the layout of 6-DOF GraspNet's demo frames: a dict with a depth image and its intrinsics
    from normalgrasp.io import load_cloud

    depth = np.full((48, 64), 0.8, dtype=np.float32)
    payload = np.empty((), dtype=object)
    payload[()] = {"depth": depth, "intrinsics_matrix": np.array([[50.0, 0, 32], [0, 50.0, 24], [0, 0, 1]])}
    path = tmp_path / "frame.npy"
    np.save(path, payload, allow_pickle=True)
    cloud = load_cloud(path)
    assert cloud.points_world.shape == (48 * 64, 3) and np.allclose(cloud.points_world[:, 2], 0.8)


def test_millimetre_cloud_and_pose_give_the_grasps_of_the_metre_scene(tmp_path):
    import json

    from normalgrasp.frames import invert_transform, rotate_vectors, transform_points

    points, normals = scenes.box_on_table(spacing=0.003)
    camera2world = scenes.look_at([0.45, 0.1, 0.55], [0.0, 0.0, 0.05])
    world2camera = invert_transform(camera2world)
    points_camera, normals_camera = transform_points(world2camera, points), rotate_vectors(world2camera, normals)
    poses = {}
    for units, scale in (("m", 1.0), ("mm", 1000.0)):
        cloud, pose, out = tmp_path / f"{units}.npy", tmp_path / f"{units}.txt", tmp_path / f"{units}.json"
        np.save(cloud, np.concatenate([points_camera * scale, normals_camera], axis=1))
        pose_scaled = camera2world.copy()
        pose_scaled[:3, 3] *= scale
        np.savetxt(pose, pose_scaled)
        # every face of the box: --complete (as a single view, the guessed far side lands beyond the
        # seen faces and the last digits of the unit conversion can reorder near-tied grasps)
        proc = run("detect", cloud, "--camera-pose", pose, "--units", units, "--complete", "-o", out, "--quiet")
        assert proc.returncode == 0, proc.stderr
        poses[units] = np.array([g["pose"] for g in json.loads(out.read_text())["grasps"]])
    assert len(poses["m"]) > 0 and poses["m"].shape == poses["mm"].shape
    np.testing.assert_allclose(poses["mm"], poses["m"], atol=1e-6)


@pytest.mark.parametrize("per_object", [True, False])
def test_top_keeps_per_object_from_the_config_file(box_file, tmp_path, per_object):
    import json

    config = tmp_path / "c.toml"
    config.write_text(f"[ranking]\nper_object = {str(per_object).lower()}\ntop_k = 7\n")
    out = tmp_path / "g.json"
    proc = run("detect", box_file, "--config", config, "--top", 3, "-o", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    saved = json.loads(out.read_text())
    ranking = saved["meta"]["config"]["ranking"]
    assert ranking["per_object"] is per_object and ranking["top_k"] == 3
    assert len(saved["grasps"]) == 3  # one object: 3 grasps either way


@pytest.fixture
def modules(tmp_path, monkeypatch):
    """Importable modules: one whose own dependency is absent, two with bugs in their imports."""
    (tmp_path / "ng_needs_absent.py").write_text("import ng_absent_package\n")
    (tmp_path / "ng_bad_name.py").write_text("from os import no_such_name\n")
    (tmp_path / "ng_bad_internal.py").write_text("import normalgrasp.no_such_module\n")
    monkeypatch.syspath_prepend(str(tmp_path))


def test_require_names_pip_only_when_the_optional_package_itself_is_missing(modules):
    from normalgrasp.errors import MissingExtraError, require

    for module in ("ng_absent_package", "ng_absent_package.sub"):
        with pytest.raises(MissingExtraError, match="pip install 'normalgrasp\\[viz\\]'"):
            require(module, "viz")
    for module in ("ng_needs_absent", "ng_bad_name", "ng_bad_internal"):
        with pytest.raises(ImportError) as caught:
            require(module, "viz")
        assert not isinstance(caught.value, MissingExtraError), module


def test_subcommand_reports_a_missing_package_but_raises_a_bug(modules):
    import argparse

    from normalgrasp.cli import _add_plugin
    from normalgrasp.errors import MissingExtraError

    def run_plugin(module):
        parser = argparse.ArgumentParser()
        _add_plugin(parser.add_subparsers(), "x", module, "sim", "a plugin")
        args = parser.parse_args(["x"])
        return args.run(args)

    with pytest.raises(MissingExtraError, match="ng_absent_package.*normalgrasp\\[sim\\]"):
        run_plugin("ng_needs_absent")
    for module in ("ng_bad_name", "ng_bad_internal"):
        with pytest.raises(ImportError) as caught:
            run_plugin(module)
        assert not isinstance(caught.value, MissingExtraError), module


class _Importing:
    """A meta-path finder: importing ``name`` raises ``error`` (as a broken install does)."""

    def __init__(self, name, error):
        self.name, self.error = name, error

    def find_spec(self, fullname, path=None, target=None):
        if fullname == self.name:
            raise self.error
        return None


@pytest.mark.parametrize("error,skipped", [(ModuleNotFoundError("No module named 'matplotlib'", name="matplotlib"), True),
                                           (ImportError("bug"), False)])
def test_optional_images_are_skipped_only_when_matplotlib_is_missing(monkeypatch, tmp_path, error, skipped):
    pytest.importorskip("mujoco", reason="the sim extra is not installed")
    import sys

    from normalgrasp.errors import MissingExtraError
    from normalgrasp.sim.benchmark import trial_images
    from normalgrasp.sim.clutter import first_view_image

    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setattr(sys, "meta_path", [_Importing("matplotlib", error), *sys.meta_path])
    calls = (lambda: trial_images([], [], 0, "partial", None, None, None, tmp_path, {}),
             lambda: first_view_image([], [], 0, "normalgrasp", None, None, None, None, tmp_path))
    for call in calls:
        if skipped:
            assert call() == []
        else:  # a broken install is raised as it is, never reported as a package to pip install
            with pytest.raises(ImportError, match="bug") as caught:
                call()
            assert not isinstance(caught.value, MissingExtraError)


@pytest.mark.parametrize("config,words", [
    ('seed = "abc"\n', ("seed", "integer")),
    ("seed = -1\n", ("seed", ">= 0")),
    ('[preprocess]\nroi_min = "a"\nroi_max = [1, 1, 1]\n', ("[preprocess] roi_min", "list of numbers")),
    ("[preprocess]\nroi_min = [0, 0]\nroi_max = [1, 1]\n", ("roi_min", "three")),
    ('[preprocess]\ntable = "no"\n', ("table", "true or false")),
    ('[collision]\napproach_axis = "down"\n', ("approach_axis", "list of numbers")),
    ("[sampling]\nsamples = 100.5\n", ("samples", "integer")),
    ("[ranking]\ntop_k = 2.5\n", ("[ranking] top_k must be an integer", "2.5")),
    ('[ranking]\ntop_k = "5"\n', ("top_k", "integer")),
    ("[ranking]\nper_object = 1\n", ("per_object", "true or false")),
    ("[ranking]\nmin_score = nan\n", ("min_score", "number")),
    ("ranking = 3\n", ("ranking", "table")),
    ("[ranking]\ntop_kk = 3\n", ("unknown key 'top_kk'",)),
    ("[gripper]\n" + THESIS_GRIPPER.replace("[0.21, 0.04, 0.08]", '"big"'), ("[gripper] palm_size", "list of numbers")),
    ("[gripper]\n" + THESIS_GRIPPER.replace("0.0175", "true"), ("[gripper] pad_width", "number")),
    (b"[ranking]\ntop_k = 3  # \xff\n", ("c.toml", "UTF-8")),
])
def test_config_values_of_the_wrong_type_are_refused_by_key(box_file, tmp_path, config, words):
    from normalgrasp.errors import ConfigError

    path = tmp_path / "c.toml"
    path.write_bytes(config if isinstance(config, bytes) else config.encode())
    out = tmp_path / "g.json"
    proc = run("detect", box_file, "--config", path, "-o", out)
    check_fails(proc, out, *words)
    assert proc.returncode == ConfigError.exit_code


@pytest.mark.parametrize("gripper,words", [
    (THESIS_GRIPPER.replace("[0.21, 0.04, 0.08]", '"big"'), ("palm_size", "list of numbers")),
    (THESIS_GRIPPER.replace('"mine"', "3"), ("name", "string")),
    (THESIS_GRIPPER.encode() + b"# \xe9\n", ("g.toml", "UTF-8")),
    (None, ("seed", ">= 0")),  # --seed -1
])
def test_gripper_values_of_the_wrong_type_and_a_negative_seed_flag(box_file, tmp_path, gripper, words):
    from normalgrasp.errors import ConfigError

    path = tmp_path / "g.toml"
    out = tmp_path / "g.json"
    if gripper is None:
        proc = run("detect", box_file, "--seed", -1, "-o", out)
    else:
        path.write_bytes(gripper if isinstance(gripper, bytes) else gripper.encode())
        proc = run("detect", box_file, "--gripper", path, "-o", out)
    check_fails(proc, out, *words)
    assert proc.returncode == ConfigError.exit_code


def test_demo_refuses_a_negative_seed(tmp_path):
    out = tmp_path / "demo"
    check_fails(run("demo", "--seed", -1, "-o", out), out, "--seed", ">= 0")


def test_config_fields_are_checked_by_their_annotation():
    import json

    from normalgrasp.config import DetectorConfig
    from normalgrasp.errors import ConfigError

    config = DetectorConfig(seed=np.int64(4)).replace(
        ranking={"top_k": np.int64(3), "min_score": 0}, collision={"approach_axis": [0, 0, -1]})
    assert config.ranking.top_k == 3 and isinstance(config.ranking.min_score, float)
    assert config.collision.approach_axis == (0.0, 0.0, -1.0) and config.seed == 4
    json.dumps(config.to_dict())
    assert DetectorConfig().replace(sampling={"samples": None}).sampling.samples is None
    for stage, values in [("ranking", {"top_k": True}), ("ranking", {"per_object": 0}), ("sampling", {"widths": [0.05, "a"]}),
                          ("normals", {"orientation": 1}), ("ranking", 3)]:
        with pytest.raises(ConfigError, match=f"config \\[{stage}\\]"):
            DetectorConfig().replace(**{stage: values})


def _depth_dict(path, **values):
    """A depth frame as 6-DOF GraspNet stores it (a pickled dict in .npy) or as an .npz."""
    values = {"depth": np.full((48, 64), 0.8, dtype=np.float32), **values}
    if path.suffix == ".npz":
        np.savez(path, **values)
    else:
        payload = np.empty((), dtype=object)
        payload[()] = values
        np.save(path, payload, allow_pickle=True)
    return path


@pytest.mark.parametrize("name", ["frame.npz", "frame.npy"])
def test_depth_dict_with_string_intrinsics(tmp_path, name):
    from normalgrasp.errors import InputError

    frame = _depth_dict(tmp_path / name, intrinsics_matrix="fx=50 fy=50")
    out = tmp_path / "g.json"
    proc = run("detect", frame, "-o", out)
    check_fails(proc, out, "intrinsics", "numbers")
    assert proc.returncode == InputError.exit_code
    pose = tmp_path / "pose.txt"
    np.savetxt(pose, np.eye(4))
    fused = tmp_path / "fused.ply"
    check_fails(run("fuse", frame, "--poses", pose, "-o", fused), fused, "intrinsics", "numbers")


def test_npy_of_strings(tmp_path):
    from normalgrasp.errors import InputError

    path = tmp_path / "words.npy"
    np.save(path, np.array([["a", "b", "c"], ["d", "e", "f"]]))
    out = tmp_path / "g.json"
    proc = run("detect", path, "-o", out)
    check_fails(proc, out, "words.npy", "numbers")
    assert proc.returncode == InputError.exit_code
    points = tmp_path / "points.npz"
    np.savez(points, points=np.array(["1 2 3"]))
    check_fails(run("detect", points, "-o", out), out, "points", "numbers")


@pytest.mark.parametrize("content", ['{"camera2world": "identity"}', '"identity"', '{"camera2world": [[1, 0], [0]]}'])
def test_camera_pose_json_that_holds_no_numbers(box_file, tmp_path, content):
    from normalgrasp.errors import InputError

    pose = tmp_path / "pose.json"
    pose.write_text(content)
    out = tmp_path / "g.json"
    proc = run("detect", box_file, "--camera-pose", pose, "-o", out)
    check_fails(proc, out, "pose.json", "numbers")
    assert proc.returncode == InputError.exit_code


@pytest.mark.parametrize("extra", [(), ("--format", "graspnet")])
def test_output_naming_the_input_is_refused_and_the_input_kept(box_file, tmp_path, extra):
    from normalgrasp.errors import InputError

    before = box_file.read_bytes()
    for output in (box_file, f"./{box_file.name}"):  # the same file, spelled another way
        proc = run("detect", box_file, "-o", output, *extra, cwd=tmp_path)
        assert proc.returncode == InputError.exit_code
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert box_file.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [box_file.name]
    pose = tmp_path / "pose.txt"
    np.savetxt(pose, np.eye(4))
    proc = run("detect", box_file, "--camera-pose", pose, "-o", tmp_path / "g.json", "--html", pose)
    assert proc.returncode == InputError.exit_code and "pose.txt" in proc.stderr
    assert np.allclose(np.loadtxt(pose), np.eye(4)) and not (tmp_path / "g.json").exists()


@pytest.mark.parametrize("name,extra", [("g.json", ("--format", "graspnet")), ("g.npy", ()), ("g.npy", ("--format", "json"))])
def test_output_suffix_must_match_the_format(box_file, tmp_path, name, extra):
    out = tmp_path / name
    proc = run("detect", box_file, "-o", out, *extra)
    check_fails(proc, out, name, "--format")
    assert proc.returncode == 2


def test_graspnet_format_writes_grasps_npy_by_default(box_file, tmp_path):
    assert run("detect", box_file, "--format", "graspnet", "--quiet", cwd=tmp_path).returncode == 0
    assert np.load(tmp_path / "grasps.npy").shape[1] == 17 and not (tmp_path / "grasps.json").exists()


def test_output_that_is_a_directory_or_in_no_writable_folder(box_file, tmp_path):
    from normalgrasp.errors import InputError
    from normalgrasp.io import write_atomic

    folder = tmp_path / "out"
    folder.mkdir()
    a_file = tmp_path / "afile"
    a_file.write_text("keep\n")
    out = tmp_path / "g.json"
    for args, words in [(("-o", folder), ("out'", "directory")), (("-o", a_file / "g.json"), ("afile", "not a folder")),
                        (("-o", out, "--png", folder), ("out'", "directory"))]:
        proc = run("detect", box_file, *args)
        check_fails(proc, out, *words)
        assert proc.returncode == InputError.exit_code
    assert list(folder.iterdir()) == [] and a_file.read_text() == "keep\n"
    with pytest.raises(InputError, match="directory"):
        write_atomic(folder, lambda f: f.write(b"x"))


@pytest.mark.skipif(not hasattr(__import__("os"), "geteuid") or __import__("os").geteuid() == 0,
                    reason="root writes into read-only folders")
def test_output_in_a_read_only_folder(box_file, tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    out = folder / "g.json"
    try:
        proc = run("detect", box_file, "-o", out)
        check_fails(proc, out, "ro", "not writable")
        assert proc.returncode == 2 and list(folder.iterdir()) == []
    finally:
        folder.chmod(0o700)


def _strict_json(text):
    import json

    def refuse(name):
        raise AssertionError(f"{name} in the JSON output")

    return json.loads(text, parse_constant=refuse)


def test_contacts_the_reference_twin_cannot_find_are_the_kernels_not_nan(box_file, tmp_path, monkeypatch, capsys):
    import normalgrasp.pipeline
    from normalgrasp.cli import main

    empty = np.zeros(0, np.int64)
    monkeypatch.setattr(normalgrasp.pipeline, "close_one", lambda *args: (1, 0.0, 0.0, empty, empty))
    out = tmp_path / "g.json"
    assert main(["detect", str(box_file), "-o", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and "internal" in captured.err and captured.err.count("\n") == 1
    for text in (out.read_text(), captured.out):
        data = _strict_json(text)
        assert len(data["grasps"]) == 10 and data["meta"]["warnings"]
        for g in data["grasps"]:  # the kernel's contacts: on the closing axis, a width apart, their midpoint
            left, right = np.array(g["contacts"])  # centre_offset short of the centre
            assert np.allclose(right - left, g["width"] * np.array(g["closing"]), atol=1e-6)
            closing = np.array(g["closing"])
            assert np.allclose(0.5 * (left + right) + g["centre_offset"] * closing, g["position"], atol=1e-6)
            assert g["contact_areas"] == [None, None]


def test_a_result_json_cannot_hold_is_one_line_and_nothing_written(box_file, tmp_path, monkeypatch, capsys):
    import normalgrasp.pipeline
    from normalgrasp.cli import main

    detect = normalgrasp.pipeline.detect

    def broken(*args, **kwargs):
        result = detect(*args, **kwargs)
        result.contacts_world[0, 0, 0] = np.nan
        return result

    monkeypatch.setattr(normalgrasp.pipeline, "detect", broken)
    out = tmp_path / "g.json"
    assert main(["detect", str(box_file), "-o", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error" in err and "Traceback" not in err
    assert not out.exists()


@pytest.fixture
def world_view(tmp_path):
    """A single view of a box on a table by a camera at (0.5, 0, 0.6): the camera-frame cloud with
    its pose, and the same points in the world frame (the table top at z = 0)."""
    import open3d as o3d

    from normalgrasp.frames import transform_points

    table = o3d.geometry.TriangleMesh.create_box(0.8, 0.8, 0.01).translate((-0.4, -0.4, -0.01))
    camera2world = scenes.look_at([0.5, 0.0, 0.6], [0.0, 0.0, 0.05])
    points_camera = scenes.render_depth([scenes.box_mesh((0.05, 0.07, 0.10), yaw=0.3), table], camera2world,
                                        width=320, height=240, fx=262.5, fy=262.5, noise_at_1m=0.001, rng=0)
    paths = {"camera": tmp_path / "camera.npy", "pose": tmp_path / "camera2world.txt", "world": tmp_path / "world.npy"}
    np.save(paths["camera"], points_camera)
    np.savetxt(paths["pose"], camera2world)
    np.save(paths["world"], transform_points(camera2world, points_camera))
    return paths


def test_a_world_frame_view_without_viewpoint_is_refused_and_with_it_gives_the_camera_frame_grasps(world_view, tmp_path):
    import json

    out = tmp_path / "g.json"
    proc = run("detect", world_view["world"], "-o", out)  # seen from the origin, in the table plane
    check_fails(proc, out, "--viewpoint", "--camera-pose")
    assert proc.returncode == 2
    seen = tmp_path / "camera.json"
    assert run("detect", world_view["camera"], "--camera-pose", world_view["pose"], "-o", seen, "--quiet").returncode == 0
    proc = run("detect", world_view["world"], "--viewpoint", 0.5, 0, 0.6, "-o", out, "--quiet")
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    a, b = (json.loads(p.read_text()) for p in (seen, out))
    assert len(a["grasps"]) == len(b["grasps"]) == 10
    assert np.allclose([g["pose"] for g in a["grasps"]], [g["pose"] for g in b["grasps"]], atol=1e-8)
    assert b["meta"]["camera_position"] == [0.5, 0.0, 0.6]


@pytest.mark.parametrize("args,code,words", [
    (("--viewpoint", 0.5, 0, "nan"), 2, ("viewpoint", "finite")),
    (("--viewpoint", 0.5, 0, 0.6, "--camera-pose", "POSE"), 3, ("--camera-pose", "--viewpoint", "not both")),
])
def test_bad_viewpoints(world_view, tmp_path, args, code, words):
    out = tmp_path / "g.json"
    args = [world_view["pose"] if a == "POSE" else a for a in args]
    proc = run("detect", world_view["world"], *args, "-o", out)
    check_fails(proc, out, *words)
    assert proc.returncode == code
