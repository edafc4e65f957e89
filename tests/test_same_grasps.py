"""Same grasps: the JSON of the tabletop demo, the real captures and two simulated views is
byte-identical to files saved from main before a change (issue 16), apart from timing.

Byte-identical holds on the CPU that wrote the files (``cpu.txt`` beside them: LLVM's name for
it and a hash of its features, what numba compiles the kernels for). Another CPU's vector width
and fused multiply-adds change the last bits, and a candidate at a threshold can flip (the demo's
contact count moved by 9 of 86,108 between an AMD EPYC with AVX-512 and the machine before it).
There the test asks for the same configuration and the same grasps, in the same order, every
number within :data:`TOLERANCE` (holding, a share of densities that hold, within
:data:`HOLDING_TOLERANCE`); the stage counts and the rejected list are not compared.

The golden files in tests/artifacts/golden/ hold only the grasps output (no cloud). They are
written by ``python tests/test_same_grasps.py`` from the code at hand, with the shared data
beside the repository or named by ``NORMALGRASP_SHARED`` (conftest) for the real captures; write
them from main's code, never from the change they check. A case whose data is absent skips.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import REAL  # noqa: E402

GOLDEN = Path(__file__).resolve().parent / "artifacts" / "golden"

DEMO_CASES = {  # name -> extra `normalgrasp detect` flags on the demo's tabletop
    "demo": [],
    "demo_per_object": ["--per-object", "--top", "3"],
    "demo_thesis": ["--config", "thesis"],
}
REAL_CASES = {  # name -> (capture in ../shared/data/real, extra `normalgrasp detect` flags)
    "real_gpd_table_mug": ("gpd/table_mug.pcd", []),
    "real_gpd_krylon": ("gpd/krylon.pcd", ["--no-table", "--complete"]),  # a fused, object-only cloud
    "real_pcl_table_scene_mug": ("pcl/table_scene_mug_stereo_textured.pcd", []),
    "real_pcl_milk_cartoon": ("pcl/milk_cartoon_all_small_clorox.pcd", []),
    "real_pcl_milk_color": ("pcl/milk_color.pcd", ["--no-table"]),  # a segmented object view
    **{f"real_6dof_{n}": (f"6dof_graspnet/{n}.npy", []) for n in ("blue_mug", "cheezit", "mustard", "sugar")},
}
SIM_CASES = ("sim_box_partial", "sim_can_complete")
TOLERANCE = 1e-4  # m, rad and score units: measured across two CPUs, at most 3.4e-5 (a rotation)
HOLDING_TOLERANCE = 0.02  # measured 0.006 (blue mug, grasp 9)


def host_cpu() -> str:
    """The CPU numba compiles for: LLVM's name for it and a hash of its feature flags."""
    import hashlib

    import llvmlite.binding as llvm

    features = llvm.get_host_cpu_features().flatten()
    return f"{llvm.get_host_cpu_name()} {hashlib.sha1(features.encode()).hexdigest()[:12]}"


def same_grasps(got: list, want: list, where: str = "grasps") -> "str | None":
    """None when ``got`` and ``want`` (grasps.json values) hold the same keys, lists, strings and
    flags and numbers within the tolerances; else the first path that differs."""
    if isinstance(want, dict):
        if not isinstance(got, dict) or got.keys() != want.keys():
            return where
        return next((w for k in want if (w := same_grasps(got[k], want[k], f"{where}.{k}"))), None)
    if isinstance(want, list):
        if not isinstance(got, list) or len(got) != len(want):
            return where
        return next((w for i, (a, b) in enumerate(zip(got, want)) if (w := same_grasps(a, b, f"{where}[{i}]"))), None)
    if isinstance(want, float) or isinstance(got, float):
        tolerance = HOLDING_TOLERANCE if where.endswith(".holding") else TOLERANCE
        ok = isinstance(got, (int, float)) and not isinstance(got, bool) and abs(got - want) <= tolerance
        return None if ok else where
    return None if got == want else where


def normalised(text: str, source: str) -> str:
    """A grasps.json text without its timing fields and with ``meta.input`` set to ``source``,
    written compactly (JSON numbers read back exactly, so equal texts mean equal files)."""
    data = json.loads(text)
    for stage in data["meta"]["stages"]:
        stage["seconds"] = None
    data["meta"]["seconds_total"] = None
    data["meta"]["input"] = source
    return json.dumps(data, separators=(",", ":"), allow_nan=False) + "\n"


def detect_json(tmp_path: Path, cloud_path: Path, flags: list, source: str) -> str:
    """The grasps.json that ``normalgrasp detect`` writes for ``cloud_path``, normalised."""
    from normalgrasp.cli import main

    out = tmp_path / "grasps.json"
    assert main(["detect", str(cloud_path), "-o", str(out), "--quiet", *flags]) in (0, 5)
    return normalised(out.read_text(), source)


def demo_json(tmp_path: Path, flags: list) -> str:
    """What ``normalgrasp demo`` runs (seed 0): the tabletop saved as float32, its camera pose as text."""
    from normalgrasp.scenes import tabletop

    points_camera, camera2world = tabletop(seed=0)
    cloud_path, pose_path = tmp_path / "tabletop.npy", tmp_path / "camera2world.txt"
    np.save(cloud_path, points_camera.astype(np.float32))
    np.savetxt(pose_path, camera2world)
    return detect_json(tmp_path, cloud_path, ["--camera-pose", str(pose_path), "--seed", "0", *flags],
                       "demo/tabletop.npy")


def sim_json(name: str) -> str:
    """A simulated view (the benchmark's sensor) of a box or a can at a fixed pose, detected as
    the benchmark's planner detects it."""
    trimesh = pytest.importorskip("trimesh", reason="the sim views need trimesh (the sim or dev extra)")
    from normalgrasp.pipeline import detect
    from normalgrasp.sim.scene import TABLE_HALF, ObjectAsset, box_object, centre_world, seen_surface
    from normalgrasp.sim.sensor import SensorParams, random_camera, sense
    from normalgrasp.sim.trial import detector_config

    if name == "sim_box_partial":
        obj, mode, seed = box_object((0.06, 0.08, 0.12), 0.3), "partial", 1
        object2world = np.eye(4)
    else:
        can = trimesh.creation.cylinder(radius=0.034, height=0.1, sections=48)
        can.apply_translation((0, 0, 0.05))
        obj, mode, seed = ObjectAsset("can", can, [np.asarray(can.vertices)], 0.35, "given"), "complete", 2
        object2world = np.eye(4)
        object2world[:2, 3] = (0.02, -0.01)
    rng = np.random.default_rng(seed)
    sensor = SensorParams()
    camera2world = random_camera(centre_world(obj, object2world), sensor, rng)
    cloud = sense(seen_surface(obj, sensor.surface), object2world, TABLE_HALF, camera2world, mode, sensor, rng)
    config = detector_config(mode)
    result = detect(cloud.points_camera, cloud.normals_camera, config=config, camera2world=cloud.camera2world,
                    viewpoint_world=cloud.camera2world[:3, 3] if cloud.normals_camera is None else None)
    return normalised(json.dumps(result.to_dict(), indent=1, allow_nan=False), name)


def case_json(name: str, tmp_path: Path) -> str:
    if name in DEMO_CASES:
        return demo_json(tmp_path, DEMO_CASES[name])
    if name in REAL_CASES:
        capture, flags = REAL_CASES[name]
        if not (REAL / capture).is_file():
            pytest.skip(f"{REAL / capture} is absent (real captures are not shipped)")
        return detect_json(tmp_path, REAL / capture, flags, capture)
    return sim_json(name)


@pytest.mark.parametrize("name", [*DEMO_CASES, *REAL_CASES, *SIM_CASES])
def test_grasps_json_is_the_saved_one(name, tmp_path):
    golden = GOLDEN / f"{name}.json"
    assert golden.is_file(), f"{golden} is missing: write it from main with python tests/test_same_grasps.py"
    text = case_json(name, tmp_path)
    if text != golden.read_text():
        cpu = GOLDEN / "cpu.txt"
        if cpu.is_file() and cpu.read_text().strip() == host_cpu():
            pytest.fail(f"{name}: the JSON differs from {golden.name}, written on this CPU ({host_cpu()})")
        got, want = json.loads(text), json.loads(golden.read_text())
        if got["meta"]["config"] != want["meta"]["config"]:
            pytest.fail(f"{name}: the resolved configuration differs from {golden.name}'s")
        where = same_grasps(got["grasps"], want["grasps"])
        if where is not None:
            pytest.fail(f"{name}: the grasps differ from {golden.name}'s beyond another CPU's rounding, first at {where}")


def test_same_grasps_tolerates_rounding_and_nothing_more():
    want = [{"score": 0.8, "holding": 0.5, "pose": [[1.0, 0.0], [0.0, 1.0]], "guessed_contacts": True}]
    rounded = [{"score": 0.80003, "holding": 0.51, "pose": [[1.0, 3e-5], [0.0, 1.0]], "guessed_contacts": True}]
    assert same_grasps(rounded, want) is None
    assert same_grasps([{**rounded[0], "score": 0.8002}], want) == "grasps[0].score"
    assert same_grasps([{**rounded[0], "holding": 0.53}], want) == "grasps[0].holding"
    assert same_grasps([{**rounded[0], "guessed_contacts": False}], want) == "grasps[0].guessed_contacts"
    assert same_grasps(rounded + rounded, want) == "grasps"


def test_normalised_json_drops_only_timing_and_the_input_path():
    text = json.dumps({"grasps": [{"score": 0.5}], "meta": {"input": "/tmp/a.pcd", "seconds_total": 1.5,
                                                           "stages": [{"stage": "load", "seconds": 0.25, "in": 3}]}})
    data = json.loads(normalised(text, "a.pcd"))
    assert data == {"grasps": [{"score": 0.5}], "meta": {"input": "a.pcd", "seconds_total": None,
                                                          "stages": [{"stage": "load", "seconds": None, "in": 3}]}}


def write_golden() -> None:
    import tempfile

    GOLDEN.mkdir(parents=True, exist_ok=True)
    for name in [*DEMO_CASES, *REAL_CASES, *SIM_CASES]:
        with tempfile.TemporaryDirectory() as tmp:
            try:
                text = case_json(name, Path(tmp))
            except pytest.skip.Exception as why:
                print(f"{name}: skipped ({why})")
                continue
        (GOLDEN / f"{name}.json").write_text(text)
        print(f"{name}: {len(json.loads(text)['grasps'])} grasps -> {GOLDEN / name}.json")
    (GOLDEN / "cpu.txt").write_text(host_cpu() + "\n")


if __name__ == "__main__":
    write_golden()
