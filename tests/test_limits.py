"""Memory bounds: an input larger than the point limit is refused before it is read, in one line
naming the limit and the option that raises it; parameters whose size sets the memory a run takes
are range-checked (the limits are made small here: no test allocates gigabytes)."""

import numpy as np
import pytest

import fuzzing
from test_cli import check_fails, run

from normalgrasp import untrusted
from normalgrasp.errors import ConfigError, InputError
from normalgrasp.io import load_cloud


def cloud_files(tmp_path, n):
    """The same ``n`` points as NPY, binary PLY, ascii PCD and XYZ, and a depth PNG of n pixels."""
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.1, 0.1, (n, 3)) + [0, 0, 0.6]
    normals = np.tile([0.0, 0.0, -1.0], (n, 1))
    files = {"c.npy": fuzzing._npy(points), "c.ply": fuzzing._ply(points, normals, binary=True),
             "c.pcd": fuzzing._pcd(["x", "y", "z"], points, "ascii"),
             "c.xyz": "".join(f"{x:.5f} {y:.5f} {z:.5f}\n" for x, y, z in points).encode(),
             "d.png": fuzzing._png16(np.full((n // 50, 50), 700, np.uint16))}
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    return [tmp_path / name for name in files]


def test_a_cloud_over_the_point_limit_is_refused_naming_the_option(tmp_path, monkeypatch):
    from normalgrasp import detect

    paths = cloud_files(tmp_path, 2000)
    for path in paths:  # within the limit: read
        assert len(load_cloud(path, intrinsics=(50, 50, 25, 20))) == 2000
    monkeypatch.setattr(untrusted, "MAX_POINTS", 1999)
    for path in paths:
        with pytest.raises(InputError) as caught:
            load_cloud(path, intrinsics=(50, 50, 25, 20))
        message = str(caught.value)
        assert "2000" in message and "limit of 1999" in message and "--max-points" in message, message
        assert "\n" not in message
    with pytest.raises(InputError, match="2000 points, more than the limit of 1999"):  # arrays given to the API
        detect(np.random.default_rng(0).uniform(-0.1, 0.1, (2000, 3)) + [0, 0, 0.6])
    with untrusted.point_limit(2000):
        assert len(load_cloud(paths[0])) == 2000
    assert untrusted.MAX_POINTS == 1999


def test_the_limit_states_the_memory_it_bounds():
    # measured (benchmarks/peak_memory.py): 0.42 GB at 1 million points, 3.5 GB at 20 million
    assert 0.38e9 < untrusted.memory_needed(10**6) < 0.5e9 and 3.3e9 < untrusted.memory_needed(20 * 10**6) < 3.7e9
    with pytest.raises(InputError, match=r"about 4\.3 GB"):
        untrusted.check_size("x.npy", untrusted.MAX_POINTS + 1, 0)


def test_max_points_on_the_command_line(tmp_path):
    from normalgrasp import scenes

    points, normals = scenes.box_on_table(spacing=0.003)
    path = tmp_path / "box.npy"
    np.save(path, np.concatenate([points - [0.5, 0.0, 0.6], normals], axis=1))
    out = tmp_path / "g.json"
    proc = run("detect", path, "-o", out, "--max-points", len(points) - 1)
    check_fails(proc, out, f"{len(points)} points", f"limit of {len(points) - 1}", "--max-points")
    assert proc.returncode == InputError.exit_code
    proc = run("detect", path, "-o", out, "--max-points", 0)
    check_fails(proc, out, "--max-points must be >= 1")
    assert proc.returncode == ConfigError.exit_code
    assert run("detect", path, "-o", out, "--max-points", len(points), "--quiet").returncode == 0


def test_plane_iterations_and_the_fusion_voxel_are_bounded(tmp_path):
    from normalgrasp.config import DetectorConfig
    from normalgrasp.fusion import MAX_RESOLUTION, fuse
    from normalgrasp.preprocess import MAX_PLANE_ITERATIONS

    for iterations in (10**9, MAX_PLANE_ITERATIONS + 1):
        with pytest.raises(ConfigError, match=f"plane_iterations must be at most {MAX_PLANE_ITERATIONS}"):
            DetectorConfig().replace(preprocess={"plane_iterations": iterations})
    assert DetectorConfig().replace(preprocess={"plane_iterations": MAX_PLANE_ITERATIONS}).preprocess.plane_iterations
    for voxel in (1e-9, 0.0, -0.002, float("nan"), 1.0):
        with pytest.raises(ConfigError, match="voxel must be in"):
            fuse([], voxel=voxel)
    assert 49 * MAX_RESOLUTION**3 < 3.2e9  # Open3D's TSDF volume: ~49 bytes a voxel (6.6 GB measured at 512^3)
    depth, pose, fused = tmp_path / "d.npy", tmp_path / "p.txt", tmp_path / "f.ply"
    np.save(depth, np.full((48, 64), 0.8))
    np.savetxt(pose, np.eye(4))
    proc = run("fuse", depth, "--poses", pose, "--intrinsics", 50, 50, 32, 24, "--voxel", 1e-9, "-o", fused)
    check_fails(proc, fused, "--voxel must be in [0.0005, 0.1] m", "1e-09")
    assert proc.returncode == ConfigError.exit_code
    config = tmp_path / "c.toml"
    config.write_text("[preprocess]\nplane_iterations = 1000000000\n")
    out = tmp_path / "g.json"
    proc = run("detect", depth, "--intrinsics", 50, 50, 32, 24, "--config", config, "-o", out)
    check_fails(proc, out, "plane_iterations must be at most")
    assert proc.returncode == ConfigError.exit_code


@pytest.mark.parametrize("stage,values,words", [
    ("normals", {"max_nn": 10**7}, "normals.max_nn must be in [3, 100]"),
    ("sampling", {"samples": 10**9}, "sampling.samples must be at most 100000"),
    ("sampling", {"max_samples": 10**6}, "sampling.max_samples must be at most 100000"),
    ("sampling", {"rotations": 360}, "20000 samples x 360 rotations x 10 widths"),
    ("sampling", {"samples": 100_000, "widths": [0.01 * k for k in range(1, 31)]}, "more than 30000000"),
])
def test_parameters_that_set_the_candidates_memory_are_bounded(stage, values, words):
    from normalgrasp.config import DetectorConfig

    with pytest.raises(ConfigError) as caught:
        DetectorConfig().replace(**{stage: values})
    assert words in str(caught.value)


def test_the_default_and_largest_accepted_sampling(tmp_path):
    from normalgrasp.config import DetectorConfig, load_config

    DetectorConfig().replace(sampling={"samples": 100_000}, normals={"max_nn": 100})
    DetectorConfig().replace(sampling={"rotations": 120})  # 20000 x 120 x 10 = 24M candidates
    config = tmp_path / "c.toml"
    config.write_text("# padding\n" * (2**20 // 10 + 1))
    with pytest.raises(ConfigError, match="larger than 1024 KiB"):
        load_config(config)


def test_outputs_naming_one_file_are_refused_before_the_work(tmp_path):
    from normalgrasp import scenes

    points, normals = scenes.box_on_table(spacing=0.003)
    path = tmp_path / "box.npy"
    np.save(path, np.concatenate([points - [0.5, 0.0, 0.6], normals], axis=1))
    out = tmp_path / "v.json"
    proc = run("detect", path, "-o", out, "--html", tmp_path / "." / "v.json")
    check_fails(proc, out, "name one file")
    assert proc.returncode == InputError.exit_code
