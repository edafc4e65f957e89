"""Typed errors. Every message is one line a user can act on; the CLI prints it and exits non-zero."""


class NormalGraspError(Exception):
    """Base class of every error normalgrasp raises on purpose."""

    exit_code = 1


class InputError(NormalGraspError):
    """The input cloud, depth image or file cannot be used as given."""

    exit_code = 2


class ConfigError(NormalGraspError):
    """A parameter, gripper file or configuration file is invalid."""

    exit_code = 3


class MissingExtraError(NormalGraspError, ImportError):
    """An optional dependency is not installed; the message names the pip command."""

    exit_code = 4


def missing_package(exc: ImportError) -> "str | None":
    """The package whose absence ``exc`` reports (``'mujoco'`` for ``import mujoco.viewer``), or
    None when ``exc`` is something else: a name missing from an installed module, or a module of
    normalgrasp itself (a bug, never a missing extra)."""
    name = getattr(exc, "name", None)
    if not isinstance(exc, ModuleNotFoundError) or not name or name.split(".")[0] == "normalgrasp":
        return None
    return name.split(".")[0]


def optional(module: str):
    """Import an optional module, or None when that module itself is not installed; any other
    ImportError (one raised inside it: a bug or a broken install) propagates."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        if missing_package(exc) != module.split(".")[0]:
            raise
        return None


def require(module: str, extra: str):
    """Import an optional module, or raise MissingExtraError naming the pip command when that
    module itself is not installed; any other ImportError (one raised inside it) propagates."""
    found = optional(module)
    if found is None:
        raise MissingExtraError(
            f"this feature needs the optional package '{module.split('.')[0]}': "
            f"pip install 'normalgrasp[{extra}]'"
        )
    return found
