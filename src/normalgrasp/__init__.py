"""normalgrasp: analytical 6-DOF parallel-jaw grasp detection from point clouds.

>>> import normalgrasp
>>> result = normalgrasp.detect(points_camera, camera2world=camera2world)   # doctest: +SKIP
>>> result.grasps2world[0], result.widths[0], result.scores[0]              # doctest: +SKIP

Only NumPy is imported here; Open3D and numba load when a stage first needs them.
"""

__version__ = "0.1.0"

__all__ = [
    "detect", "GraspResult", "DetectorConfig", "load_config", "GripperGeometry", "load_gripper",
    "load_cloud", "make_cloud", "Cloud", "write_json", "write_graspnet", "NormalGraspError", "Client",
]

_LAZY = {
    "detect": "pipeline", "GraspResult": "pipeline", "DetectorConfig": "config", "load_config": "config",
    "GripperGeometry": "gripper", "load_gripper": "gripper", "load_cloud": "io", "make_cloud": "io",
    "Cloud": "io", "write_json": "io", "write_graspnet": "io", "NormalGraspError": "errors",
    "Client": "client",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'normalgrasp' has no attribute {name!r}")
