"""What the leaderboard runs: the benchmark configuration and its episode tasks."""

from __future__ import annotations

import hashlib
import inspect
import json
import math
import typing
from dataclasses import asdict, dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

from agents.hyperparams import agent_names, load_hyperparams
from baselines.policies import POLICIES
from softcontact_env.config import (
    convert,
    from_dict,
    load_scenario,
    read_yaml_file,
    replace,
    scenario_names,
)

__all__ = [
    "AgentsConfig",
    "BackendRuns",
    "BenchmarkConfig",
    "EpisodeTask",
    "load_benchmark",
    "load_split",
    "load_user_policy",
    "policy_label",
    "episode_seeds",
    "scenario_label",
    "shipped_splits",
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


#: the most episodes per scenario and policy on one backend (``backends.<name>.seeds``,
#: ``softcontact-eval --seeds``): a bound that no real run reaches, and a typo's ten zeros
#: a one-line error instead of a ``MemoryError``
MAX_EPISODE_SEEDS = 10_000

#: the most training seeds per agent (``agents.seeds``)
MAX_TRAINING_SEEDS = 1_000


@dataclass(frozen=True)
class BackendRuns:
    """How many episodes each scenario and policy gets on one backend.

    Attributes
    ----------
    seeds : int
        Episodes (seeds ``0..seeds-1``, or a procedural scenario's first test seeds), >= 1.
    """

    seeds: int

    def validate(self, path: str) -> None:
        if self.seeds < 1:
            raise ValueError(f"{path}.seeds={self.seeds!r}: must be an integer >= 1")
        if self.seeds > MAX_EPISODE_SEEDS:
            raise ValueError(
                f"{path}.seeds={self.seeds!r}: must be an integer <= {MAX_EPISODE_SEEDS}"
            )


@dataclass(frozen=True)
class AgentsConfig:
    """The learned agents a benchmark trains (``softcontact-train``) and ranks.

    Attributes
    ----------
    algos : list of str
        Agents of the hyperparameter file (``sac``, ``ppo``, ``td3``, ``tqc``, ...).
    seeds : list of int
        Training seeds (>= 0): one run per agent and seed.
    hyperparams : str or None
        A YAML file like ``configs/training/agents.yaml`` (None: the shipped one).
    overrides : dict
        Hyperparameters replacing the file's (``softcontact-train --set``), typed like them.
    budget : str
        A block of the file's ``budgets`` (``default``, ``full``).
    """

    algos: list[str] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)
    hyperparams: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    budget: str = "default"

    def validate(self, path: str) -> None:
        names = agent_names(self.hyperparams)
        for i, a in enumerate(self.algos):
            if a not in names:
                raise ValueError(f"{path}.algos[{i}]={a!r}: is not one of the agents {names}")
        if len(self.seeds) > MAX_TRAINING_SEEDS:
            raise ValueError(
                f"{path}.seeds: {len(self.seeds)} training seeds, at most {MAX_TRAINING_SEEDS}"
            )
        for i, s in enumerate(self.seeds):
            if s < 0:
                raise ValueError(f"{path}.seeds[{i}]={s!r}: must be an integer >= 0")
            if s >= 2**32:
                raise ValueError(f"{path}.seeds[{i}]={s!r}: must be an integer < 2**32")
        for a in self.algos:  # bad overrides and budgets fail here, not after training
            try:
                load_hyperparams(a, self.hyperparams, dict(self.overrides), self.budget)
            except ValueError as exc:
                raise ValueError(f"{path} ({a}): {exc}") from None


@dataclass
class BenchmarkConfig:
    """The leaderboard's settings (``configs/benchmark/*.yaml``; see ``default.yaml``).

    Built from a YAML file by :func:`load_benchmark`, with the scenarios' strict typed loader
    (:func:`softcontact_env.config.from_dict`): unknown keys and values of the wrong type raise
    ``ValueError`` naming the dotted field (``agents.seeds[1]``) and the value. The constructor
    takes plain data (lists, mappings) or the typed sections and converts them the same way.

    Attributes
    ----------
    scenarios : list of str
        Shipped scenario names or scenario YAML paths (relative to the current folder),
        a file reported under its stem (``my_liver.yaml`` -> ``my_liver``).
    backends : dict of str to BackendRuns
        ``{"reduced": {"seeds": n}, "pybullet": {"seeds": m}}``: episodes per scenario and
        policy on each backend (either may be left out).
    policies : list of str
        Names of :data:`baselines.policies.POLICIES`, or ``module:Class`` of your own policy
        (see :func:`load_user_policy`).
    agents : AgentsConfig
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
    robustness : list of str
        Held-out splits (:func:`load_split`: a name of ``configs/benchmark/robustness/`` or a
        benchmark YAML), each run with this benchmark's policies and agents like ``stress``
        and reported as ``<scenario>@<split>``, its ``scenario_overrides`` applied on top of
        this benchmark's; each split is scored, and compared with the nominal episodes of the
        same scenarios and seeds (the ``Robustness`` table). A split lists no policies or
        agents, has no ``stress`` or ``robustness`` of its own, runs scenarios of this
        benchmark with at most its seeds, and the splits agree on their scenarios and seeds
        per backend (one nominal per table); a split is scored with this benchmark's
        ``score_low`` (it sets none of its own).
    name : str
        What the benchmark is reported as (default: the YAML file's stem).
    score_low : str
        The entry whose force RMSE is the normalised score's 0 on each scenario, backend and
        seed (:func:`leaderboard.score.episode_scores`; 100 is ``clairvoyant``): one of
        ``policies`` or a reference policy's name, never ``clairvoyant``. Default ``fixed``,
        the paper's fixed gains; the two-pass track (``two_pass.yaml``) uses
        ``adaptive_rls``, because fixed gains are unsafe there. It changes no episode, only
        the scores computed from them, so it is not part of :meth:`digest`.
    """

    scenarios: list[str]
    backends: dict[str, BackendRuns]
    policies: list[str]
    agents: AgentsConfig = field(default_factory=AgentsConfig)
    scenario_overrides: dict[str, Any] = field(default_factory=dict)
    settle_s: float = 1.0
    stress: str | None = None
    robustness: list[str] = field(default_factory=list)
    name: str = "custom"
    score_low: str = "fixed"

    def __post_init__(self):
        # the types first (a YAML file can hold anything), with the scenarios' converter
        hints = typing.get_type_hints(type(self))
        for f in fields(self):
            setattr(self, f.name, convert(hints[f.name], getattr(self, f.name), f.name))
        for i, s in enumerate(self.scenarios):
            if is_scenario_file(s):
                if not Path(s).is_file():
                    raise ValueError(f"scenarios[{i}]={s!r}: no such file")
            elif s not in scenario_names():
                raise ValueError(
                    f"scenarios[{i}]={s!r}: is not one of {sorted(scenario_names())} "
                    "nor a YAML path"
                )
        if not self.scenarios:
            raise ValueError("scenarios=[]: need at least one")
        labels = self.scenario_labels
        for s, label in zip(self.scenarios, labels, strict=True):
            if labels.count(label) > 1:
                raise ValueError(f"scenarios: {s!r} is reported as {label!r} like another entry")
        for b, spec in self.backends.items():
            if b not in BACKENDS:
                raise ValueError(f"backends.{b}: unknown backend; valid: {list(BACKENDS)}")
            spec.validate(f"backends.{b}")
        if not self.backends:
            raise ValueError("backends={}: need reduced and/or pybullet")
        for i, p in enumerate(self.policies):
            if ":" in p:
                load_user_policy(p)  # raises ValueError naming the entry
            elif p not in POLICIES:
                raise ValueError(
                    f"policies[{i}]={p!r}: is not one of {sorted(POLICIES)} nor 'module:Class'"
                )
        self.agents.validate("agents")
        self._check_score_low()
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0):
            raise ValueError(f"settle_s={self.settle_s!r}: must be a finite number >= 0")
        for s in self.scenarios:  # bad overrides fail here, not in a worker
            try:
                load_scenario(s, **self.scenario_overrides)
            except ValueError as exc:
                raise ValueError(f"scenario_overrides: {exc}") from None
        if self.stress is not None:
            self.stress_config()  # raises ValueError naming what is wrong
        self._check_splits()

    def _check_score_low(self) -> None:
        """``ValueError`` naming ``score_low`` unless it is an entry that can anchor 0."""
        from leaderboard.score import HIGH

        low = self.score_low
        if low == HIGH:
            raise ValueError(f"score_low={low!r}: is the score's 100; 0 needs another entry")
        known = [policy_label(p) for p in self.policies]
        if low not in known and low not in POLICIES:
            raise ValueError(
                f"score_low={low!r}: is not one of the benchmark's policies {known} nor a "
                f"reference policy {sorted(POLICIES)}"
            )

    def _check_splits(self) -> None:
        """``ValueError`` naming the entry of ``robustness`` that cannot be run or compared
        with this benchmark's nominal episodes (the class docstring says what is needed)."""
        first: dict[str, tuple[str, list[str], int]] = {}  # backend -> (split, scenarios, seeds)
        names: list[str] = []
        for i, entry in enumerate(self.robustness):
            where = f"robustness[{i}]={entry!r}"
            try:
                split = load_split(entry)
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from None
            if split.policies or split.agents.algos:
                raise ValueError(
                    f"{where}: lists policies or agents; a split runs the benchmark's own "
                    "(leave its policies empty and its agents out)"
                )
            if split.stress is not None or split.robustness:
                raise ValueError(f"{where}: a split has no stress or robustness of its own")
            if split.score_low != "fixed":
                raise ValueError(
                    f"{where}: score_low={split.score_low!r}: a split is scored with the "
                    f"benchmark's score_low ({self.score_low!r}); leave it out of the split"
                )
            if split.name == "stress" or split.name in names:
                raise ValueError(
                    f"{where}: is reported as {split.name!r} like the stress setting or "
                    "another split"
                )
            names.append(split.name)
            for s, label in zip(split.scenarios, split.scenario_labels, strict=True):
                if label not in self.scenario_labels:
                    raise ValueError(
                        f"{where}: scenario {label!r} is not one of the benchmark's "
                        f"{self.scenario_labels} (its drop compares with their episodes)"
                    )
                try:
                    load_scenario(s, **self._split_overrides(split))
                except ValueError as exc:
                    raise ValueError(
                        f"{where}: its scenario_overrides on the benchmark's: {exc}"
                    ) from None
            for b, spec in split.backends.items():
                if b not in self.backends:
                    continue  # not run (as stress)
                if spec.seeds > self.backends[b].seeds:
                    raise ValueError(
                        f"{where}: backends.{b}.seeds={spec.seeds} is more than the "
                        f"benchmark's {self.backends[b].seeds} (the drop compares each episode "
                        "with the nominal one of its seed); lower it, or set robustness=[]"
                    )
                mine = (split.name, split.scenario_labels, spec.seeds)
                other = first.setdefault(b, mine)
                if other[1:] != mine[1:]:
                    raise ValueError(
                        f"{where}: runs {mine[1]} with {mine[2]} seed(s) on {b}, split "
                        f"{other[0]!r} {other[1]} with {other[2]}: the splits share one "
                        "nominal, so they must agree"
                    )

    @property
    def scenario_labels(self) -> list[str]:
        """The names the scenarios are reported under (a YAML path's file stem)."""
        return [scenario_label(s) for s in self.scenarios]

    @property
    def agent_runs(self) -> list[tuple[str, int]]:
        """``(algo, training seed)`` of every agent."""
        return [(a, s) for a in self.agents.algos for s in self.agents.seeds]

    def digest(self, columns: tuple = ()) -> str:
        """A short hash of the settings and of the result ``columns`` (rows computed under
        other settings, or before a metric was added, are not reused); without
        ``score_low``, which changes no row."""
        stress_cfg = self.stress_config()
        stress = _episode_settings(stress_cfg) if stress_cfg is not None else None
        splits = [_episode_settings(load_split(s)) for s in self.robustness]
        blob = json.dumps(
            [_episode_settings(self), stress, splits, list(columns)], sort_keys=True, default=str
        ).encode()
        return hashlib.sha1(blob).hexdigest()[:10]

    def tasks(self, agents_dir: Path) -> list[EpisodeTask]:
        """Every episode, policies first, then agents; then the stress setting's, then each
        robustness split's."""
        out = self._tasks(self, agents_dir, None, self.scenario_overrides)
        stress = self.stress_config()
        if stress is not None:
            out += self._tasks(stress, agents_dir, "stress", stress.scenario_overrides)
        for entry in self.robustness:
            split = load_split(entry)
            out += self._tasks(split, agents_dir, split.name, self._split_overrides(split))
        return out

    def _split_overrides(self, split: BenchmarkConfig) -> dict[str, Any]:
        """A split's episodes are the nominal ones with its overrides on top."""
        return {**self.scenario_overrides, **split.scenario_overrides}

    def _tasks(
        self, spec_cfg: BenchmarkConfig, agents_dir: Path, tag: str | None, overrides: dict
    ) -> list:
        """This benchmark's entries on ``spec_cfg``'s scenarios and seeds, with
        ``overrides``."""
        items = tuple(sorted(overrides.items()))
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
                for seed in episode_seeds(scenario, spec.seeds):
                    for policy, run in entries:
                        out.append(
                            EpisodeTask(
                                policy,
                                scenario,
                                backend,
                                seed,
                                run,
                                items,
                                self.settle_s,
                                label,
                            )
                        )
        return out

    def stress_config(self) -> BenchmarkConfig | None:
        """The stress setting's benchmark (None without one), read once per config: a run
        reports under the settings it evaluated, and an edit of the YAML files while it runs
        (``configs/training/agents.yaml``, which the stress benchmark reads too) reaches the
        next run, not this one's report."""
        if self.stress is None:
            return None
        cached = self.__dict__.get("_stress_cache")
        if cached is None or cached[0] != self.stress:
            cached = (self.stress, load_benchmark(self.stress))
            self.__dict__["_stress_cache"] = cached
        return cached[1]

    @property
    def stress_scenarios(self) -> list[str]:
        """The labels the stress setting's episodes are reported under."""
        stress = self.stress_config()
        return [] if stress is None else [f"{s}@stress" for s in stress.scenario_labels]

    @property
    def robustness_splits(self) -> dict[str, list[str]]:
        """Each robustness split's name and the scenarios it runs (its episodes are reported
        as ``<scenario>@<name>``), in the order of ``robustness``."""
        splits = [load_split(entry) for entry in self.robustness]
        return {split.name: split.scenario_labels for split in splits}


def _episode_settings(cfg: BenchmarkConfig) -> dict:
    """The settings of ``cfg`` an episode's row depends on (what :meth:`BenchmarkConfig.digest`
    hashes): all but ``score_low``, which only moves the scores computed from the rows."""
    out = asdict(cfg)
    del out["score_low"]
    return out


def load_user_policy(spec: str):
    """The class (or factory) ``module:attr`` names: called with the env, it returns an
    object with ``reset(info)`` and ``act(obs, info) -> action``, like the reference
    policies. The module must be importable by the worker processes (installed, or on
    ``PYTHONPATH``)."""
    import importlib

    if not isinstance(spec, str):
        raise ValueError(f"policies: {spec!r} must be a 'module:Class' string")
    module, _, attr = spec.partition(":")
    dotted = module.split(".")
    if not (all(part.isidentifier() for part in dotted) and attr.isidentifier()):
        raise ValueError(
            f"policies: {spec!r}: must be 'module:Class', an absolute dotted module name and "
            "a name in it (no relative '.module', no empty part)"
        )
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


def shipped_benchmarks() -> tuple[str, ...]:
    """The names of the shipped benchmark configs (``configs/benchmark/*.yaml``: ``default``,
    ``full``, ``quick``, ``stress``), sorted."""
    folder = resources.files("softcontact_env.configs") / "benchmark"
    return tuple(
        sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))
    )


def _splits_folder():
    return resources.files("softcontact_env.configs") / "benchmark" / "robustness"


def shipped_splits() -> tuple[str, ...]:
    """The names of the shipped robustness splits (``configs/benchmark/robustness/*.yaml``:
    ``heart_rate_+30``, ``arrhythmic``, ...), sorted."""
    return tuple(
        sorted(
            p.name[: -len(".yaml")] for p in _splits_folder().iterdir() if p.name.endswith(".yaml")
        )
    )


def load_split(name_or_path: str | Path) -> BenchmarkConfig:
    """A robustness split (an entry of ``BenchmarkConfig.robustness``): a shipped split
    (:func:`shipped_splits`) or a benchmark YAML file, reported under its ``name`` (default:
    the file's stem). ``ValueError`` as :func:`load_benchmark`, or naming the shipped
    splits."""
    text = str(name_or_path)
    if is_scenario_file(text):  # a YAML path
        return load_benchmark(text)
    res = _splits_folder() / f"{text}.yaml"
    if not res.is_file():
        shipped = ", ".join(shipped_splits())
        raise ValueError(f"not a shipped split ({shipped}) nor a YAML path")
    return load_benchmark(str(res))


def load_benchmark(name_or_path: str | Path, **overrides: Any) -> BenchmarkConfig:
    """A shipped benchmark (:func:`shipped_benchmarks`) or a YAML file, read by the scenarios'
    strict typed loader; ``overrides`` are dotted keys applied on top
    (``{"backends.reduced.seeds": 2}``, ``softcontact-bench --set``).

    Raises
    ------
    ValueError
        On a missing file, an unknown key or a value of the wrong type (naming the dotted
        field and the value), or any setting that fails validation.
    """
    text = str(name_or_path)
    path = Path(text)
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise ValueError(f"config={text!r}: no such file")
        name = path.stem
    else:
        res = resources.files("softcontact_env.configs") / "benchmark" / f"{text}.yaml"
        if not res.is_file():
            shipped = ", ".join(shipped_benchmarks())
            raise ValueError(f"config={text!r}: not a shipped benchmark ({shipped})")
        path, name = Path(str(res)), text
    data = read_yaml_file(path, "config")
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"config={text!r}: must hold a mapping of settings, not {data!r}")
    data.setdefault("name", name)
    try:
        cfg = from_dict(BenchmarkConfig, data)
        return replace(cfg, **overrides) if overrides else cfg
    except ValueError as exc:
        raise ValueError(f"config={text!r}: {exc}") from None
