"""Configuration text: TOML parsing, and the check of a table against a dataclass's fields.

Imported by :mod:`normalgrasp.config` and :mod:`normalgrasp.gripper`, and imports neither, so
that the detector configuration and the gripper can both read TOML without importing each
other. Unknown keys and values of the wrong type are refused by name (:func:`checked`).
"""

from __future__ import annotations

import dataclasses
import numbers
from pathlib import Path

from .errors import ConfigError


def is_int(value) -> bool:
    """An integer that is not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def is_number(value) -> bool:
    """A real number that is not a bool, nor NaN."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and value == value  # not NaN


KINDS = {  # a field's annotation -> what its value must be, the test, the conversion
    "bool": ("true or false", lambda v: isinstance(v, bool), bool),
    "int": ("an integer", is_int, int),
    "float": ("a number", is_number, float),
    "str": ("a string", lambda v: isinstance(v, str), str),
    "tuple": ("a list of numbers", lambda v: isinstance(v, (list, tuple)) and all(map(is_number, v)),
              lambda v: tuple(map(float, v))),
}


def checked(cls, values, where: str) -> dict:
    """``values`` (a dict of field name -> value) for the dataclass ``cls``, each tested against
    its field's annotation (``int``, ``float``, ``bool``, ``str``, ``tuple``, or one of them
    ``| None``) and converted: bool is not an int, an int is accepted for a float, a list of
    numbers for a tuple. A value that is not a table, an unknown key or a value of the wrong type
    is refused in one line starting with ``where``; ranges are the dataclass's own checks."""
    if not isinstance(values, dict):
        raise ConfigError(f"{where} must be a table of keys, got {values!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = {}
    for key, value in values.items():
        if key not in fields:
            raise ConfigError(f"{where}: unknown key '{key}' (known: {', '.join(sorted(fields))})")
        annotation = fields[key].type  # a string such as "float" or "'tuple | None'" (postponed annotations)
        text = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", str(annotation))
        kinds = [k.strip(" '\"") for k in text.split("|")]
        if (value is None and "None" in kinds) or any(k not in KINDS for k in kinds if k != "None"):
            out[key] = value
            continue
        kind = next((k for k in kinds if k in KINDS and KINDS[k][1](value)), None)
        if kind is None:
            wanted = " or ".join(KINDS[k][0] for k in kinds if k in KINDS)
            raise ConfigError(f"{where} {key} must be {wanted}, got {value!r}")
        out[key] = KINDS[kind][2](value)
    return out


MAX_TOML_BYTES = 2**20  # a configuration or gripper file larger than this is refused before it is parsed


def read_toml_text(path: Path) -> str:
    """The text of a TOML file, refused in one line when it is larger than MAX_TOML_BYTES or not
    UTF-8 (as TOML must be)."""
    if path.stat().st_size > MAX_TOML_BYTES:
        raise ConfigError(f"{path}: larger than {MAX_TOML_BYTES // 1024} KiB; not a configuration file")
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start} is {exc.object[exc.start]:#04x}); TOML files are UTF-8") from None


def parse_toml(text: str, source: str) -> dict:
    """The tables of a TOML text; invalid TOML is refused in one line naming ``source``."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML ({exc})") from None
