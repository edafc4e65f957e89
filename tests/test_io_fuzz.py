"""Fuzzing every loader with malformed files (header edits, truncation, byte flips) and generated
ones (gripper and config TOML, camera-pose JSON), and ``detect`` on small random clouds, in a
child process: anything but the library's own error, a process death or a hang fails. Bounded and
deterministic for CI (20 s measured on a loaded 2-core machine); ``benchmarks/fuzz.py`` runs long
campaigns."""

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings

import fuzzing

SEEDS = fuzzing.seed_files()
FAMILIES = {".ply": 200, ".pcd": 300, ".xyz": 100, ".np": 300, ".png": 100, "pose": 200, ".toml": 200}  # examples each
GENERATED = {"toml": (fuzzing.toml_documents(), 200), "pose json": (fuzzing.pose_json(), 150),
             "detect": (fuzzing.clouds(), 60)}


@pytest.fixture(scope="module")
def reader():
    reader = fuzzing.Reader()
    yield reader
    reader.close()


def test_every_seed_file_loads(reader):
    for name, data in SEEDS.items():
        assert reader(name, data) == ("ok", ""), name


def check_cases(reader, cases, examples):
    @settings(max_examples=examples, deadline=None, derandomize=True, database=None,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(cases)
    def check(case):
        name, data = case
        outcome, detail = reader(name, data)
        assert outcome in ("ok", "error"), f"{name}: {outcome}: {detail} (file: {data[:400]!r})"
        assert "\n" not in detail, detail

    check()


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_malformed_files_end_in_the_library_error(reader, family):
    names = [n for n in SEEDS if family in n and (family == "pose" or "pose" not in n)]
    assert names
    check_cases(reader, fuzzing.mutants(SEEDS, names), FAMILIES[family])


@pytest.mark.parametrize("kind", sorted(GENERATED))
def test_generated_inputs_end_in_the_library_error(reader, kind):
    cases, examples = GENERATED[kind]
    check_cases(reader, cases, examples)


def test_the_generated_cases_reach_every_outcome(reader):
    # the generators must make inputs the library accepts as well as refuses, or they test little
    for kind, (cases, _) in GENERATED.items():
        seen = set()

        @settings(max_examples=40, deadline=None, derandomize=True, database=None, phases=[Phase.generate],
                  suppress_health_check=list(HealthCheck))
        @given(cases)
        def collect(case):
            seen.add((case[0], reader(*case)[0]))

        collect()
        assert {outcome for _, outcome in seen} == {"ok", "error"}, (kind, seen)


# regressions that the campaigns of benchmarks/fuzz.py found

def test_coordinates_that_overflow_are_refused():
    # found by fuzzing detect: a point at 1e300 m overflowed RANSAC's least squares (LinAlgError) or
    # hung the neighbour grid
    from normalgrasp import detect
    from normalgrasp.errors import InputError

    points = np.random.default_rng(0).uniform(-0.2, 0.2, (500, 3)) + [0, 0, 0.8]
    points[7] = [1e300, 0, 0]
    with pytest.raises(InputError, match="1 points lie more than 100000 m from the origin"):
        detect(points)
    with pytest.raises(InputError, match="camera2world translation"):
        detect(points[:5], camera2world=np.diag([1.0, 1, 1, 1]) + np.eye(4, k=3) * 1e200)


def test_outward_normals_of_points_on_a_line():
    # found by fuzzing detect: Open3D's propagation raised "QH6239 Qhull precision error"
    from normalgrasp.normals import orient_outward

    points = np.outer(np.linspace(-0.1, 0.1, 100), [1.0, 2.0, 0.5])
    normals = np.tile([0.0, 0.0, 1.0], (100, 1))
    assert np.allclose(np.abs(orient_outward(points, normals)[:, 2]), 1.0)
