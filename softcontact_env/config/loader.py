"""The shipped scenarios and :func:`load_scenario`: a scenario by name or YAML path."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from softcontact_env.config.codec import from_dict, replace
from softcontact_env.config.schema import ScenarioConfig
from softcontact_env.config.yaml_io import read_yaml_file

__all__ = ["scenario_dir", "scenario_names", "load_scenario"]


def scenario_dir() -> Path:
    """The folder that holds the shipped scenario YAML files (clone or installed wheel)."""
    from importlib import resources

    try:
        root = resources.files("softcontact_env.configs") / "scenarios"
        if root.is_dir():
            return Path(str(root))
    except ModuleNotFoundError:  # pragma: no cover - only without the package mapping
        pass
    return Path(__file__).resolve().parents[2] / "configs" / "scenarios"


def scenario_names() -> list[str]:
    """Names of the shipped scenarios (the YAML file stems)."""
    return sorted(p.stem for p in scenario_dir().glob("*.yaml"))


def load_scenario(name_or_path: str | Path | ScenarioConfig, **overrides: Any) -> ScenarioConfig:
    """Load a scenario by shipped name (``"static_cubes"``) or by path to a YAML file.

    ``overrides`` are dotted keys applied on top, e.g. ``{"task.duration_s": 2.0}``.
    """
    if isinstance(name_or_path, ScenarioConfig):
        cfg = name_or_path
    else:
        text = str(name_or_path)
        path = Path(text)
        if not (text.endswith((".yaml", ".yml")) or path.exists()):
            path = scenario_dir() / f"{text}.yaml"
            if not path.exists():
                raise ValueError(
                    f"scenario={text!r}: no such scenario; shipped scenarios are "
                    f"{scenario_names()}, or give a path to a YAML file"
                )
        elif not path.exists():
            raise ValueError(f"scenario={text!r}: file not found")
        data = read_yaml_file(path, "scenario") or {}
        if not isinstance(data, dict):
            raise ValueError(f"scenario={text!r}: the YAML file must hold a mapping")
        data.setdefault("name", path.stem)
        cfg = from_dict(ScenarioConfig, data)
    return replace(cfg, **overrides) if overrides else cfg
