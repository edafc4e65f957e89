"""A few cases of ``benchmarks/bad_inputs.py`` (the table of docs/errors.md) as tests: the flag
mistakes argparse reports (one line, the configuration code, not its usage block and exit 2)
and the output checks added with the table."""

import pytest

from conftest import load_script


@pytest.fixture(scope="module")
def bad_inputs():
    module = load_script("bad_inputs")
    module.BOX = module.box_cloud()
    return module


@pytest.mark.parametrize("what", ["--top x", "--format xml", "an unknown flag", "no subcommand",
                                  "--intrinsics with three numbers", "-o and --html naming one file", "-o a socket",
                                  "-o under a file", "rotations = 360 (65 million candidates)", "a 2 MB config file"])
def test_a_bad_input_case_is_clean(bad_inputs, what):
    case = next(c for c in bad_inputs.CASES if c[1] == what)
    result = bad_inputs.run_case(case, timeout=300)
    assert result["clean"], result
    assert "/tmp" not in result["message"], result["message"]  # paths as the user gave them


def test_the_table_marks_a_case_that_is_not_clean(bad_inputs):
    result = bad_inputs.run_case(("flag", "a run that works", {}, ["detect", "box.npy", "-o", "g.json", "--quiet"], 3), 300)
    assert not result["clean"] and result["code"] == 0 and result["changed"] == ["g.json"]
    assert "| **no** |" in bad_inputs.table([result])
