"""``normalgrasp warmup``: compile every numba kernel once, into numba's on-disk cache.

The kernels of the :mod:`normalgrasp.kernels` package are compiled on first use and cached
(``cache=True``): in ``__pycache__`` beside each kernel module, or in ``NUMBA_CACHE_DIR`` when it
is set. With an empty cache the first ``detect`` after installing spends tens of seconds
compiling; every later process loads the cache in about a second. ``scripts/setup.sh`` runs the
warm-up at install time, the service runs it in each worker before it reports ready, and a
process that finds the cache cold says so in one line on stderr
(:func:`normalgrasp.kernels.announce_if_cold`) instead of sitting silent.
"""

from __future__ import annotations

import time


def kernels() -> dict:
    """The compiled entry points of the :mod:`normalgrasp.kernels` modules by name (the inlined helpers aside)."""
    import importlib

    import numba

    from . import kernels as package

    found = {}
    for module in (importlib.import_module(f"{package.__name__}.{name}") for name in package.MODULES):
        found.update({name: obj for name, obj in vars(module).items()
                      if isinstance(obj, numba.core.registry.CPUDispatcher) and not name.startswith("_")
                      and obj.targetoptions.get("inline") != "always"})
    return found


def warmup(gripper=None, config=None) -> dict:
    """Run every kernel once, on synthetic scenes, with the gripper and configuration given (the
    defaults otherwise); returns the seconds taken and the kernels still not compiled (none, once
    every code path ran)."""
    import numpy as np

    from .config import load_config
    from .kernels.lzf import lzf_decompress
    from .pipeline import detect
    from .scenes import tabletop

    t0 = time.perf_counter()
    base = load_config(config, gripper=gripper)
    points_camera, camera2world = tabletop(width=320, height=240, fx=262.5)
    detect(points_camera, config=base, camera2world=camera2world)
    detect(points_camera, config=base.replace(sampling={"samples": 200}), camera2world=camera2world)  # exact FPS
    lzf_decompress(np.frombuffer(b"\x02abc\x20\x02", np.uint8), np.empty(6, np.uint8))  # binary_compressed PCD
    idle = sorted(name for name, k in kernels().items() if not k.signatures)
    return {"seconds": time.perf_counter() - t0, "uncompiled": idle}
