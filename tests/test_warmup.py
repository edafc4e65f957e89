"""No silent cold start: a process that is about to compile the kernels says so in one line, and
``normalgrasp warmup`` runs every kernel, so that later processes find them all in numba's cache."""

import os
import subprocess
import sys
from pathlib import Path

import normalgrasp
from normalgrasp.cli import main

SRC = Path(normalgrasp.__file__).resolve().parents[1]
NOTICE = "normalgrasp: compiling kernels once"


def import_kernels(**env) -> str:
    """stderr of a fresh process that imports the kernels (and compiles none)."""
    run = subprocess.run([sys.executable, "-c", "import normalgrasp._kernels"], capture_output=True, text=True,
                         timeout=300, env={**os.environ, "PYTHONPATH": str(SRC), **env})
    assert run.returncode == 0, run.stderr
    return run.stderr


def test_an_empty_cache_is_announced_in_one_line(tmp_path):
    err = import_kernels(NUMBA_CACHE_DIR=str(tmp_path))
    assert err.startswith(NOTICE) and err.count("\n") == 1, err


def test_warmup_runs_every_kernel_and_then_a_process_is_silent(capsys):
    assert main(["warmup"]) == 0
    assert "kernels compiled and cached in" in capsys.readouterr().out
    from normalgrasp.warmup import kernels, warmup

    assert warmup()["uncompiled"] == []
    assert all(k.signatures for k in kernels().values())
    assert NOTICE not in import_kernels()
