"""Physics benchmark of grasp detection in MuJoCo (issue 3).

One module per stage, in the order data flows:

* :mod:`.params`    -- every physical and protocol parameter, one frozen dataclass;
* :mod:`.scene`     -- table and one object (V-HACD parts as mesh geoms), placed and settled;
* :mod:`.sensor`    -- a virtual Kinect-v2-like depth camera (partial or complete clouds);
* :mod:`.hand`      -- the parallel-jaw hand built from the detector's :class:`GripperGeometry` boxes;
* :mod:`.planners`  -- grasps from ``normalgrasp.detect`` or the random baseline;
* :mod:`.trial`     -- approach, close, lift 5 cm, hold 5 s (thesis section 4.2);
* :mod:`.benchmark` -- objects x trials in worker processes, results.json and report.md;
* :mod:`.clutter`   -- clutter removal: piles of objects grasped one at a time, its own report.

Needs the ``sim`` extra (``mujoco``, ``trimesh``); importing this package does not import them.
"""

from .params import SimParams

__all__ = ["SimParams", "run_benchmark", "run_clutter", "run_trial"]


def __getattr__(name):
    if name == "run_benchmark":
        from .benchmark import run_benchmark

        return run_benchmark
    if name == "run_clutter":
        from .clutter import run_clutter

        return run_clutter
    if name == "run_trial":
        from .trial import run_trial

        return run_trial
    raise AttributeError(name)
