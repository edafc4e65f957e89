"""The detector configuration: one frozen dataclass per stage, nested in :class:`DetectorConfig`.

Defaults are written once, in the stage modules' dataclasses. A TOML file has one table per
stage (``[preprocess]``, ``[normals]``, ``[segmentation]``, ``[completion]``, ``[sampling]``, ``[contacts]``, ``[collision]``,
``[robustness]``, ``[ranking]``) and an optional ``[gripper]`` table; unknown keys and values of the
wrong type are refused by name (:func:`checked`).
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass, field
from pathlib import Path

from .collision import CollisionParams
from .completion import CompletionParams
from .contacts import ContactParams
from .errors import ConfigError
from .gripper import GripperGeometry, gripper_from_dict, load_gripper
from .normals import NormalParams
from .preprocess import PreprocessParams
from .ranking import RankingParams
from .robustness import RobustnessParams
from .sampling import SamplingParams
from .segmentation import SegmentationParams

STAGES = {
    "preprocess": PreprocessParams,
    "normals": NormalParams,
    "segmentation": SegmentationParams,
    "completion": CompletionParams,
    "sampling": SamplingParams,
    "contacts": ContactParams,
    "collision": CollisionParams,
    "robustness": RobustnessParams,
    "ranking": RankingParams,
}


@dataclass(frozen=True)
class DetectorConfig:
    """Everything :func:`normalgrasp.detect` needs besides the cloud."""

    gripper: GripperGeometry = field(default_factory=GripperGeometry)
    preprocess: PreprocessParams = field(default_factory=PreprocessParams)
    normals: NormalParams = field(default_factory=NormalParams)
    segmentation: SegmentationParams = field(default_factory=SegmentationParams)
    completion: CompletionParams = field(default_factory=CompletionParams)
    sampling: SamplingParams = field(default_factory=SamplingParams)
    contacts: ContactParams = field(default_factory=ContactParams)
    collision: CollisionParams = field(default_factory=CollisionParams)
    robustness: RobustnessParams = field(default_factory=RobustnessParams)
    ranking: RankingParams = field(default_factory=RankingParams)
    seed: int = 0

    def __post_init__(self):
        if not _is_int(self.seed) or self.seed < 0:
            raise ConfigError(f"config seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))

    def replace(self, **stages) -> "DetectorConfig":
        """A copy with whole stages or stage fields replaced: ``replace(ranking={'top_k': 5})``;
        the fields given are checked by :func:`checked`."""
        updates = {}
        for name, value in stages.items():
            current = getattr(self, name)
            if dataclasses.is_dataclass(current) and not isinstance(value, type(current)):
                value = dataclasses.replace(current, **checked(type(current), value, f"config [{name}]"))
            updates[name] = value
        return dataclasses.replace(self, **updates)

    def to_dict(self) -> dict:
        out = {name: _plain(dataclasses.asdict(getattr(self, name))) for name in STAGES}
        out["gripper"] = self.gripper.to_dict()
        out["seed"] = self.seed
        return out


def _plain(d: dict) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


def _is_int(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and value == value  # not NaN


KINDS = {  # a field's annotation -> what its value must be, the test, the conversion
    "bool": ("true or false", lambda v: isinstance(v, bool), bool),
    "int": ("an integer", _is_int, int),
    "float": ("a number", _is_number, float),
    "str": ("a string", lambda v: isinstance(v, str), str),
    "tuple": ("a list of numbers", lambda v: isinstance(v, (list, tuple)) and all(map(_is_number, v)),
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


def read_toml_text(path: Path) -> str:
    """The text of a TOML file, refused in one line when it is not UTF-8 (as TOML must be)."""
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start} is {exc.object[exc.start]:#04x}); TOML files are UTF-8") from None


def parse_toml(text: str, source: str) -> dict:
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML ({exc})") from None


def apply(config: DetectorConfig, data, where: str) -> DetectorConfig:
    """``config`` with the tables of ``data`` applied: what a configuration file holds (one table per
    stage, a ``gripper`` table with every field, a ``seed``), as a dict; ``DetectorConfig.to_dict()``
    is one. Unknown sections are refused in one line starting with ``where``."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a table of sections, got {data!r}"[:200])
    unknown = sorted(set(data) - set(STAGES) - {"gripper", "seed"})
    if unknown:
        raise ConfigError(f"{where}: unknown section '{unknown[0]}' (known: {', '.join(sorted(STAGES))}, gripper, seed)")
    for name, values in data.items():
        if name == "seed":
            config = dataclasses.replace(config, seed=values)
        elif name == "gripper":
            config = dataclasses.replace(config, gripper=gripper_from_dict(values, "config [gripper]"))
        else:
            config = config.replace(**{name: values})
    return config


PRESETS = ("thesis",)  # configurations shipped with the package (normalgrasp/configs/NAME.toml)


def load_config(path: "str | Path | None" = None, gripper=None, **overrides) -> DetectorConfig:
    """Read a TOML configuration file or preset (``'thesis'``: the thesis's method with nothing
    added, see ``normalgrasp/configs/thesis.toml``) and apply a gripper and per-stage overrides."""
    config = DetectorConfig()
    if path is not None:
        if str(path) in PRESETS:
            from importlib import resources

            text, path = resources.files("normalgrasp").joinpath(f"configs/{path}.toml").read_text(), Path(f"{path}.toml")
        else:
            path = Path(path)
            if not path.is_file():
                raise ConfigError(f"config file '{path}' not found (presets: {', '.join(PRESETS)})")
            text = read_toml_text(path)
        config = apply(config, parse_toml(text, str(path)), str(path))
    if gripper is not None:
        config = dataclasses.replace(config, gripper=load_gripper(gripper))
    seed = overrides.pop("seed", None)
    if seed is not None:
        config = dataclasses.replace(config, seed=seed)
    return config.replace(**overrides) if overrides else config
