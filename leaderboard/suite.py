"""What the leaderboard runs: the benchmark configuration and its episode tasks."""

from __future__ import annotations

import hashlib
import inspect
import json
import math
import numbers
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from agents.train import agent_names
from baselines.policies import POLICIES
from softcontact_env.config import load_scenario, read_yaml_file, scenario_names

__all__ = [
    "BenchmarkConfig",
    "EpisodeTask",
    "load_benchmark",
    "load_user_policy",
    "policy_label",
    "episode_seeds",
    "scenario_label",
]

BACKENDS = ("reduced", "pybullet")


@dataclass(frozen=True)
class EpisodeTask:
    """One evaluation episode: a policy (a classical name, or ``algo-seedK`` with the run
    folder of a trained agent) on a scenario, backend and seed."""

    policy: str
    scenario: str
    backend: str
    seed: int
    agent_dir: str | None = None
    scenario_overrides: tuple = ()
    settle_s: float = 1.0
    #: the scenario name the row is reported under (default: ``scenario``)
    label: str | None = None

    @property
    def reported_scenario(self) -> str:
        return self.label or self.scenario

    @property
    def key(self) -> tuple[str, str, str, int]:
        """(reported policy name, reported scenario, backend, seed): the row it fills."""
        return (policy_label(self.policy), self.reported_scenario, self.backend, self.seed)


@dataclass
class BenchmarkConfig:
    """The leaderboard's settings (``configs/benchmark/*.yaml``; see ``default.yaml``).

    Attributes
    ----------
    scenarios : list of str
        Shipped scenario names or scenario YAML paths (relative to the current folder),
        a file reported under its stem (``my_liver.yaml`` -> ``my_liver``).
    backends : dict
        ``{"reduced": {"seeds": n}, "pybullet": {"seeds": m}}``: episodes per scenario and
        policy on each backend (either may be left out).
    policies : list of str
        Names of :data:`baselines.policies.POLICIES`, or ``module:Class`` of your own policy
        (see :func:`load_user_policy`).
    agents : dict
        ``algos`` (agents of the hyperparameter file: ``sac``, ``ppo``, ``td3``, ``tqc``, ...),
        training ``seeds``, ``hyperparams`` (YAML path or None), ``overrides`` and ``budget``
        (``default`` or ``full``) for ``softcontact-train``.
    scenario_overrides : dict
        Dotted scenario keys applied to every evaluation episode.
    settle_s : float
        Start of the RMSE window after first contact, s.
    stress : str or None
        A benchmark (name or YAML) whose scenarios, seeds and overrides are run with this
        benchmark's policies and agents as a safety check: its episodes are reported as
        ``<scenario>@stress``, counted in the ``stress unsafe`` column, never scored.
    """

    scenarios: list[str]
    backends: dict[str, dict[str, int]]
    policies: list[str]
    agents: dict[str, Any] = field(default_factory=dict)
    scenario_overrides: dict[str, Any] = field(default_factory=dict)
    settle_s: float = 1.0
    stress: str | None = None
    name: str = "custom"

    def __post_init__(self):
        self._check_types()
        for s in self.scenarios:
            if is_scenario_file(s):
                if not Path(s).is_file():
                    raise ValueError(f"scenarios: {s!r}: no such file")
            elif s not in scenario_names():
                raise ValueError(
                    f"scenarios: {s!r} is not one of {sorted(scenario_names())} nor a YAML path"
                )
        if not self.scenarios:
            raise ValueError("scenarios=[]: need at least one")
        labels = self.scenario_labels
        for s, label in zip(self.scenarios, labels, strict=True):
            if labels.count(label) > 1:
                raise ValueError(f"scenarios: {s!r} is reported as {label!r} like another entry")
        for b, spec in self.backends.items():
            if b not in BACKENDS:
                raise ValueError(f"backends: {b!r} is not one of {BACKENDS}")
            seeds = spec.get("seeds") if isinstance(spec, dict) else None
            if not (_is_int(seeds) and seeds >= 1) or set(spec) != {"seeds"}:
                raise ValueError(f"backends.{b}={spec!r}: expected {{seeds: <int >= 1>}}")
        if not self.backends:
            raise ValueError("backends={}: need reduced and/or pybullet")
        for p in self.policies:
            if ":" in p:
                load_user_policy(p)  # raises ValueError naming the entry
            elif p not in POLICIES:
                raise ValueError(
                    f"policies: {p!r} is not one of {sorted(POLICIES)} nor 'module:Class'"
                )
        unknown = set(self.agents) - {"algos", "seeds", "hyperparams", "overrides", "budget"}
        if unknown:
            raise ValueError(f"agents: unknown keys {sorted(unknown)}")
        names = agent_names(self.agents.get("hyperparams"))
        for a in self.agents.get("algos", []):
            if a not in names:
                raise ValueError(f"agents.algos: {a!r} is not one of the agents {names}")
        for s in self.agents.get("seeds", []):
            if not (_is_int(s) and s >= 0):
                raise ValueError(f"agents.seeds: {s!r} must be an integer >= 0")
        if not self.settle_s >= 0:
            raise ValueError(f"settle_s={self.settle_s!r}: must be >= 0")
        for s in self.scenarios:  # bad overrides fail here, not in a worker
            load_scenario(s, **self.scenario_overrides)
        if self.stress is not None:
            if not isinstance(self.stress, str):
                raise ValueError(f"stress={self.stress!r}: must be a benchmark name or YAML path")
            load_benchmark(self.stress)  # raises ValueError naming what is wrong

    def _check_types(self) -> None:
        """The shape of each setting (a YAML file can hold anything): ``ValueError`` naming
        it, before any value is looked at."""

        def str_list(name, value):
            if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
                raise ValueError(f"{name}={value!r}: must be a list of names, e.g. [a, b]")

        str_list("scenarios", self.scenarios)
        str_list("policies", self.policies)
        for name in ("backends", "agents", "scenario_overrides"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name}={getattr(self, name)!r}: must be a mapping")
        if not all(isinstance(k, str) for k in self.scenario_overrides):
            raise ValueError(f"scenario_overrides={self.scenario_overrides!r}: keys are strings")
        if isinstance(self.settle_s, bool) or not isinstance(self.settle_s, numbers.Real):
            raise ValueError(f"settle_s={self.settle_s!r}: must be a number of seconds")
        if not math.isfinite(self.settle_s):
            raise ValueError(f"settle_s={self.settle_s!r}: must be finite")
        for key in ("algos", "seeds"):
            if not isinstance(self.agents.get(key, []), list):
                raise ValueError(f"agents.{key}={self.agents[key]!r}: must be a list")
        hp = self.agents.get("hyperparams")
        if hp is not None and not isinstance(hp, str):
            raise ValueError(f"agents.hyperparams={hp!r}: must be a YAML path or null")
        if not isinstance(self.agents.get("overrides") or {}, dict):
            raise ValueError(f"agents.overrides={self.agents['overrides']!r}: must be a mapping")
        if not isinstance(self.agents.get("budget", "default"), str):
            raise ValueError(f"agents.budget={self.agents['budget']!r}: must be a budget name")

    @property
    def scenario_labels(self) -> list[str]:
        """The names the scenarios are reported under (a YAML path's file stem)."""
        return [scenario_label(s) for s in self.scenarios]

    @property
    def agent_runs(self) -> list[tuple[str, int]]:
        """``(algo, training seed)`` of every agent."""
        return [(a, s) for a in self.agents.get("algos", []) for s in self.agents.get("seeds", [])]

    def digest(self, columns: tuple = ()) -> str:
        """A short hash of the settings and of the result ``columns`` (rows computed under
        other settings, or before a metric was added, are not reused)."""
        stress = asdict(load_benchmark(self.stress)) if self.stress is not None else None
        blob = json.dumps(
            [asdict(self), stress, list(columns)], sort_keys=True, default=str
        ).encode()
        return hashlib.sha1(blob).hexdigest()[:10]

    def tasks(self, agents_dir: Path) -> list[EpisodeTask]:
        """Every episode, policies first, then agents; then the stress setting's."""
        out = self._tasks(self, agents_dir, None)
        if self.stress is not None:
            out += self._tasks(load_benchmark(self.stress), agents_dir, "stress")
        return out

    def _tasks(self, spec_cfg: BenchmarkConfig, agents_dir: Path, tag: str | None) -> list:
        """This benchmark's entries on ``spec_cfg``'s scenarios, seeds and overrides."""
        overrides = tuple(sorted(spec_cfg.scenario_overrides.items()))
        entries = [(p, None) for p in self.policies] + [
            (f"{a}-seed{s}", str(agents_dir / f"{a}-seed{s}")) for a, s in self.agent_runs
        ]
        out = []
        for backend, spec in spec_cfg.backends.items():
            if backend not in self.backends:
                continue
            for scenario in spec_cfg.scenarios:
                name = scenario_label(scenario)
                label = f"{name}@{tag}" if tag else (name if name != scenario else None)
                for seed in episode_seeds(scenario, spec["seeds"]):
                    for policy, run in entries:
                        out.append(
                            EpisodeTask(
                                policy,
                                scenario,
                                backend,
                                seed,
                                run,
                                overrides,
                                self.settle_s,
                                label,
                            )
                        )
        return out

    @property
    def stress_scenarios(self) -> list[str]:
        """The labels the stress setting's episodes are reported under."""
        if self.stress is None:
            return []
        return [f"{s}@stress" for s in load_benchmark(self.stress).scenario_labels]


def load_user_policy(spec: str):
    """The class (or factory) ``module:attr`` names: called with the env, it returns an
    object with ``reset(info)`` and ``act(obs, info) -> action``, like the reference
    policies. The module must be importable by the worker processes (installed, or on
    ``PYTHONPATH``)."""
    import importlib

    if not isinstance(spec, str):
        raise ValueError(f"policies: {spec!r} must be a 'module:Class' string")
    module, _, attr = spec.partition(":")
    try:
        obj = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"policies: {spec!r} cannot be imported ({exc})") from None
    if not callable(obj):
        raise ValueError(f"policies: {spec!r} is not a class or factory")
    if isinstance(obj, type):
        for method in ("reset", "act"):
            if not callable(getattr(obj, method, None)):
                raise ValueError(f"policies: {spec!r} has no {method}() method")
    try:
        signature = inspect.signature(obj)
    except (TypeError, ValueError):  # some builtins have none: the preflight builds it
        return obj
    try:
        signature.bind(object())
    except TypeError:
        raise ValueError(
            f"policies: {spec!r} must take the env as its one argument (signature {signature})"
        ) from None
    return obj


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def policy_label(spec: str) -> str:
    """The name a policy entry is reported under (``module:Class`` -> ``Class``)."""
    return spec.rpartition(":")[2] if ":" in spec else spec


def is_scenario_file(scenario: str) -> bool:
    """True if a scenario entry is a YAML path (else a shipped scenario's name)."""
    return Path(scenario).suffix in (".yaml", ".yml")


def scenario_label(scenario: str) -> str:
    """The name a scenario entry is reported under: a shipped name as is, a YAML path's file
    stem (``tissues/my_liver.yaml`` -> ``my_liver``)."""
    return Path(scenario).stem if is_scenario_file(scenario) else scenario


def episode_seeds(scenario: str, n: int) -> list[int]:
    """The evaluation seeds: the held-out test seeds for a procedural scenario, else 0..n-1."""
    rt = load_scenario(scenario).random_tissue
    if rt is None:
        return list(range(n))
    lo, hi = rt.test_seeds
    if n > hi - lo:
        raise ValueError(f"seeds={n}: {scenario} has only {hi - lo} test seeds")
    return list(range(lo, lo + n))


def load_benchmark(name_or_path: str) -> BenchmarkConfig:
    """A shipped benchmark (``default``, ``quick``) or a YAML file; unknown keys raise."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise ValueError(f"config={name_or_path!r}: no such file")
        name = path.stem
    else:
        res = resources.files("softcontact_env.configs") / "benchmark" / f"{name_or_path}.yaml"
        if not res.is_file():
            raise ValueError(f"config={name_or_path!r}: not a shipped benchmark (default, quick)")
        path, name = Path(str(res)), name_or_path
    data = read_yaml_file(path, "config")
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"config={name_or_path!r}: must hold a mapping of settings, not {data!r}")
    known = {
        "scenarios",
        "backends",
        "policies",
        "agents",
        "scenario_overrides",
        "settle_s",
        "stress",
    }
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"config={name_or_path!r}: unknown keys {sorted(map(str, unknown))}")
    return BenchmarkConfig(**data, name=name)
