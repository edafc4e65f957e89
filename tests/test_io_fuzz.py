"""Fuzzing every loader with malformed files (header edits, truncation, byte flips), in a child
process: anything but the library's own error, a process death or a hang fails. Bounded and
deterministic for CI (about 10 s); ``benchmarks/fuzz.py`` runs long campaigns."""

import pytest
from hypothesis import HealthCheck, Phase, given, settings

import fuzzing

SEEDS = fuzzing.seed_files()
FAMILIES = {".ply": 200, ".pcd": 300, ".xyz": 100, ".np": 300, ".png": 100, "pose": 200}  # examples each


@pytest.fixture(scope="module")
def reader():
    reader = fuzzing.Reader()
    yield reader
    reader.close()


def test_every_seed_file_loads(reader):
    for name, data in SEEDS.items():
        assert reader(name, data) == ("ok", ""), name


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_malformed_files_end_in_the_library_error(reader, family):
    names = [n for n in SEEDS if family in n and (family == "pose" or "pose" not in n)]
    assert names

    @settings(max_examples=FAMILIES[family], deadline=None, derandomize=True, database=None,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))
    @given(fuzzing.mutants(SEEDS, names))
    def check(case):
        name, data = case
        outcome, detail = reader(name, data)
        assert outcome in ("ok", "error"), f"{name}: {outcome}: {detail} (file: {data[:400]!r})"
        assert "\n" not in detail, detail

    check()
