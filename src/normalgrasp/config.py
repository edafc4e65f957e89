"""The detector configuration: one frozen dataclass per stage, nested in :class:`DetectorConfig`.

Defaults are written once, in the stage modules' dataclasses. A TOML file has one table per
stage (``[preprocess]``, ``[normals]``, ``[segmentation]``, ``[completion]``, ``[sampling]``, ``[contacts]``, ``[collision]``,
``[robustness]``, ``[holding]``, ``[ranking]``) and an optional ``[gripper]`` table; unknown keys and values of the
wrong type are refused by name (:func:`normalgrasp.configfile.checked`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from .collision import CollisionParams
from .completion import CompletionParams
from .configfile import checked, is_int, parse_toml, read_toml_text
from .contacts import ContactParams
from .errors import ConfigError
from .gripper import GripperGeometry, gripper_from_dict, load_gripper
from .holding import HoldingParams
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
    "holding": HoldingParams,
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
    holding: HoldingParams = field(default_factory=HoldingParams)
    ranking: RankingParams = field(default_factory=RankingParams)
    seed: int = 0

    def __post_init__(self):
        if not is_int(self.seed) or self.seed < 0:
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
