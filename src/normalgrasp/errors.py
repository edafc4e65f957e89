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


def require(module: str, extra: str):
    """Import an optional module, or raise MissingExtraError naming the pip command."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(
            f"this feature needs the optional package '{module.split('.')[0]}': "
            f"pip install 'normalgrasp[{extra}]'"
        ) from exc
