import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
# the shared data: beside the checkout, or where NORMALGRASP_SHARED says (a git worktree has none beside it)
SHARED = Path(os.environ.get("NORMALGRASP_SHARED") or ROOT.parent / "shared")
REAL = SHARED / "data" / "real"

def load_script(name: str):
    """The benchmark script ``benchmarks/<name>.py`` as a module (registered as ``name``)."""
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


needs_shared = pytest.mark.skipif(not REAL.is_dir(), reason="../shared/data/real is absent (real captures are not shipped)")


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def random_rigid(rng) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    T[:3, 3] = rng.uniform(-1, 1, 3)
    return T


@pytest.fixture(scope="module")
def ray_cluster():
    """A real local Ray cluster of 2 CPUs for a test module (skipped when the ray extra is missing)."""
    ray = pytest.importorskip("ray", reason="the ray extra is not installed: pip install 'normalgrasp[ray]'")
    import logging

    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
    yield ray
    ray.shutdown()
