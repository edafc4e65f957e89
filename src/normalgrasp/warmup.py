"""``normalgrasp warmup``: compile every numba kernel once, into numba's on-disk cache.

The kernels of :mod:`normalgrasp._kernels` are compiled on first use and cached (``cache=True``):
in ``__pycache__`` beside the package, or in ``NUMBA_CACHE_DIR`` when it is set. With an empty
cache the first ``detect`` after installing spends tens of seconds compiling; every later process
loads the cache in about a second. ``scripts/setup.sh`` runs the warm-up at install time, the
service runs it in each worker before it reports ready, and a process that finds the cache cold
says so in one line on stderr (:func:`announce_if_cold`) instead of sitting silent.
"""

from __future__ import annotations

import sys
import time

COMPILE_SECONDS = 40  # compiling every kernel, measured on 2 cores (docs/speed.md; 38 s with the machine loaded)
_announced = False


def kernels() -> dict:
    """The compiled entry points of :mod:`normalgrasp._kernels` by name (the inlined helpers aside)."""
    import numba

    from . import _kernels

    return {name: obj for name, obj in vars(_kernels).items()
            if isinstance(obj, numba.core.registry.CPUDispatcher) and not name.startswith("_")
            and obj.targetoptions.get("inline") != "always"}


def cache_is_cold(kernel) -> bool:
    """True when numba's cache holds no usable entry for ``kernel`` (a missing index, or one
    written for another version of its source file), so that its first call compiles."""
    try:
        return not kernel._cache._cache_file._load_index()
    except Exception:  # numba's cache internals changed: say nothing rather than guess
        return False


def announce_if_cold(kernel) -> None:
    """One line on stderr, once a process, when ``kernel`` (the costliest to compile) is not cached."""
    global _announced
    if not _announced and cache_is_cold(kernel):
        _announced = True
        print(f"normalgrasp: compiling kernels once (about {COMPILE_SECONDS} s on 2 cores; later runs load them from "
              f"numba's cache; 'normalgrasp warmup' does it ahead)...", file=sys.stderr, flush=True)


def warmup(gripper=None, config=None) -> dict:
    """Run every kernel once, on synthetic scenes, with the gripper and configuration given (the
    defaults otherwise); returns the seconds taken and the kernels still not compiled (none, once
    every code path ran)."""
    import numpy as np

    from ._kernels import lzf_decompress
    from .config import load_config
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
