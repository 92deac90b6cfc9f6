"""Typed, frozen, validated configuration for every part of a softcontact scenario.

Every quantity is SI (m, s, N, Pa, N/m, Hz) and says its unit in its name. Configs are built
from plain dictionaries (YAML files in ``configs/scenarios/``) with :func:`from_dict`, which
rejects unknown keys, and each dataclass validates its values in ``__post_init__``. Bad input
raises :class:`ValueError` naming the field (as a dotted path such as ``tissue.patches[1].
youngs_modulus_pa``) and the offending value; nothing is silently clamped.

Defaults come from the paper (Wijayarathne & Hammond; its equations and parameters are in
``docs/physics.md``) where it gives a value, and are marked "(chosen)" where it does not.
"""

from softcontact_env.config.codec import convert, from_dict, parse_set, replace, set_dotted, to_dict
from softcontact_env.config.loader import load_scenario, scenario_dir, scenario_names
from softcontact_env.config.schema import (
    CONTACT_LAWS,
    EcgConfig,
    FilterConfig,
    ImagingConfig,
    LayerConfig,
    MotionConfig,
    NoduleConfig,
    PatchConfig,
    ProbeConfig,
    RandomTissueConfig,
    RobotConfig,
    ScenarioConfig,
    SensorConfig,
    TaskConfig,
    TissueConfig,
    ToolConfig,
)
from softcontact_env.config.yaml_io import load_yaml, read_yaml_file

__all__ = [
    "CONTACT_LAWS",
    "PatchConfig",
    "LayerConfig",
    "NoduleConfig",
    "TissueConfig",
    "MotionConfig",
    "ProbeConfig",
    "ToolConfig",
    "SensorConfig",
    "ImagingConfig",
    "EcgConfig",
    "FilterConfig",
    "RobotConfig",
    "TaskConfig",
    "RandomTissueConfig",
    "ScenarioConfig",
    "convert",
    "from_dict",
    "to_dict",
    "set_dotted",
    "load_scenario",
    "load_yaml",
    "read_yaml_file",
    "parse_set",
    "scenario_names",
    "scenario_dir",
    "replace",
]
