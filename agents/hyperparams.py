"""The agents' hyperparameter file (``configs/training/agents.yaml``): its blocks read by the
scenarios' strict typed loader (:class:`HyperparamBlock`, :class:`BudgetConfig`), an agent's
resolved hyperparameters (:func:`load_hyperparams`: the ``default`` block, the agent's block,
the budget, the ``--set`` overrides, the range checks) and the digest that tells a run trained
with other ones (:func:`hyperparams_digest`)."""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from agents.algos import ALGOS

__all__ = [
    "NON_AGENT_BLOCKS",
    "RUN_KEYS",
    "BudgetConfig",
    "NormalizeArgs",
    "HyperparamBlock",
    "agent_names",
    "load_hyperparams",
    "hyperparams_digest",
]

#: blocks of the hyperparameter file that are not agents
NON_AGENT_BLOCKS = ("default", "budgets")

#: the reference policies whose motion filter an agent can observe (``observe_motion``)
MOTION_REFERENCES = ("predictive_ff", "predictive_ff_lockin", "adaptive_rls_ff")

#: keys of a hyperparameter block that configure the run, not the SB3 constructor
RUN_KEYS = (
    "algo",
    "domain_randomization",
    "domain_randomization_groups",
    "frame_stack",
    "residual",
    "residual_scale",
    "scenario",
    "action_mode",
    "n_envs",
    "total_timesteps",
    "normalize",
    "eval_freq",
    "n_eval_episodes",
    "action_noise_std",
    "observe_estimator",
    "observe_motion",
    "actor_output_init",
    "bias_integrator_s",
    "reward_overrides",
)

#: the task's reward weights an agent may train with instead of its scenario's
#: (``reward_overrides``; softcontact_env.task.ForceTrackingTask.reward_terms)
REWARD_FIELDS = ("weight_overshoot", "overshoot_tolerance_n", "weight_action_rate", "weight_unsafe")


def agent_names(path: str | os.PathLike | None = None) -> list[str]:
    """The agents a hyperparameter file defines: its blocks but ``default`` and ``budgets``
    (each an algorithm's name, or any name with an ``algo`` key)."""
    return [k for k in _read_file(path) if k not in NON_AGENT_BLOCKS]


def _read_file(path: str | os.PathLike | None) -> dict:
    """The hyperparameter file as ``{block: mapping}``, every block checked by the typed
    loader (``budgets`` as :class:`BudgetConfig` entries, the others as
    :class:`HyperparamBlock`): unknown keys and values of the wrong type raise ``ValueError``
    naming the dotted field (``sac.learning_rate``)."""
    from softcontact_env.config import convert, from_dict, read_yaml_file

    if path is None:
        res = resources.files("softcontact_env.configs") / "training" / "agents.yaml"
        path = Path(str(res))
    data = read_yaml_file(path, "hyperparams") or {}
    if not isinstance(data, dict):
        raise ValueError(f"hyperparams={str(path)!r}: the YAML file must hold a mapping")
    out = {}
    try:
        for block, value in data.items():
            if not isinstance(block, str):
                raise ValueError(f"{block!r}: a block name must be a string")
            if value is not None and not isinstance(value, dict):
                raise ValueError(f"{block}={value!r}: a block must be a mapping")
            if block == "budgets":
                out[block] = convert(dict[str, BudgetConfig], value or {}, block)
            else:
                out[block] = _set_keys(from_dict(HyperparamBlock, value, block))
    except ValueError as exc:
        raise ValueError(f"hyperparams={str(path)!r}: {exc}") from None
    return out


@dataclass(frozen=True)
class BudgetConfig:
    """A training budget of the hyperparameter file's ``budgets`` block.

    Attributes
    ----------
    timesteps_factor : float
        Multiplies ``total_timesteps`` and ``eval_freq`` (the same number of evaluations).
    """

    timesteps_factor: float


@dataclass(frozen=True)
class NormalizeArgs:
    """``VecNormalize`` arguments of a block's ``normalize`` (unset: SB3's default)."""

    norm_obs: bool | None = None
    norm_reward: bool | None = None
    clip_obs: float | None = None
    clip_reward: float | None = None
    gamma: float | None = None
    epsilon: float | None = None


@dataclass(frozen=True)
class HyperparamBlock:
    """One block of ``configs/training/agents.yaml`` (``default`` or an agent), typed.

    Every key is optional (``None``: not set by this block, the ``default`` block's or SB3's
    value applies). The run's keys (:data:`RUN_KEYS`) configure the env and the training
    loop; every other key is an argument of the SB3 / sb3-contrib algorithm's constructor
    (see its documentation), passed as given. ``policy_kwargs`` and the buffers' kwargs are
    free-form mappings for the policy class (their numbers are numbers: the YAML loader reads
    ``1e-3`` as a float).
    """

    # the run (not passed to SB3)
    algo: str | None = None
    scenario: str | None = None
    action_mode: str | None = None
    n_envs: int | None = None
    total_timesteps: int | None = None
    normalize: NormalizeArgs | None = None
    eval_freq: int | None = None
    n_eval_episodes: int | None = None
    frame_stack: int | None = None
    residual: str | None = None
    residual_scale: float | None = None
    domain_randomization: dict[str, dict[str, list[float]]] | None = None
    domain_randomization_groups: int | None = None
    action_noise_std: float | None = None
    observe_estimator: str | None = None
    observe_motion: str | None = None
    actor_output_init: float | None = None
    bias_integrator_s: float | None = None
    reward_overrides: dict[str, float] | None = None
    # the SB3 / sb3-contrib constructors'
    policy: str | None = None
    learning_rate: float | None = None
    gamma: float | None = None
    policy_kwargs: dict[str, Any] | None = None
    batch_size: int | None = None
    buffer_size: int | None = None
    learning_starts: int | None = None
    tau: float | None = None
    train_freq: int | tuple[int, str] | None = None
    gradient_steps: int | None = None
    optimize_memory_usage: bool | None = None
    replay_buffer_kwargs: dict[str, Any] | None = None
    ent_coef: float | str | None = None
    target_update_interval: int | None = None
    target_entropy: float | str | None = None
    use_sde: bool | None = None
    sde_sample_freq: int | None = None
    use_sde_at_warmup: bool | None = None
    stats_window_size: int | None = None
    n_steps: int | None = None
    n_epochs: int | None = None
    gae_lambda: float | None = None
    clip_range: float | None = None
    clip_range_vf: float | None = None
    normalize_advantage: bool | None = None
    vf_coef: float | None = None
    max_grad_norm: float | None = None
    target_kl: float | None = None
    rollout_buffer_kwargs: dict[str, Any] | None = None
    policy_delay: int | None = None
    target_policy_noise: float | None = None
    target_noise_clip: float | None = None
    top_quantiles_to_drop_per_net: int | None = None
    tensorboard_log: str | None = None


def _set_keys(block: HyperparamBlock) -> dict[str, Any]:
    """The keys a block sets, as plain data (``normalize`` a mapping of its set keys)."""
    from dataclasses import fields

    out = {}
    for f in fields(block):
        value = getattr(block, f.name)
        if isinstance(value, NormalizeArgs):
            value = {k: v for k, v in vars(value).items() if v is not None}
        if value is not None:
            out[f.name] = value
    return out


#: the most observations an agent stacks (``frame_stack``): the stack is a buffer of
#: n_envs x frame_stack observations, so a typo's extra zeros would be a ``MemoryError``
MAX_FRAME_STACK = 1024

#: open/closed bounds of numeric hyperparameters: (low, high, low included, high included)
BOUNDS = {
    "gamma": (0.0, 1.0, False, True),
    "gae_lambda": (0.0, 1.0, True, True),
    "tau": (0.0, 1.0, False, True),
    "learning_rate": (0.0, math.inf, False, False),
    "clip_range": (0.0, math.inf, False, False),
    "ent_coef": (0.0, math.inf, True, False),
    "action_noise_std": (0.0, math.inf, True, False),
    "residual_scale": (0.0, math.inf, False, False),
    "actor_output_init": (0.0, math.inf, True, False),
    "bias_integrator_s": (0.0, math.inf, False, False),
    "batch_size": (1, math.inf, True, False),
    "buffer_size": (1, math.inf, True, False),
    "n_steps": (1, math.inf, True, False),
    "n_epochs": (1, math.inf, True, False),
    "learning_starts": (0, math.inf, True, False),
    "train_freq": (1, math.inf, True, False),
    "n_envs": (1, math.inf, True, False),
    "total_timesteps": (1, math.inf, True, False),
    "eval_freq": (1, math.inf, True, False),
    "n_eval_episodes": (1, math.inf, True, False),
    "frame_stack": (1, MAX_FRAME_STACK, True, True),
}


def _finite(v) -> bool:
    """``v`` is a finite number (an int beyond the largest float is not: it overflows)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _check_hyperparams(hp: dict) -> None:
    """Ranges of the (typed) hyperparameters SB3 would otherwise take silently."""
    for key, (lo, hi, lo_in, hi_in) in BOUNDS.items():
        v = hp.get(key)
        if isinstance(v, str) and key == "ent_coef" and v.startswith("auto"):
            continue  # SAC's learned entropy coefficient
        if not isinstance(v, (int, float)):
            continue  # not set, or train_freq as (n, "episode")
        if not _finite(v):
            text = f"<an integer of {v.bit_length()} bits>" if isinstance(v, int) else repr(v)
            raise ValueError(f"{key}={text}: must be a finite number")
        if (v < lo or (v == lo and not lo_in)) or (v > hi or (v == hi and not hi_in)):
            interval = f"{'[' if lo_in else '('}{lo}, {hi}{']' if hi_in else ')'}"
            raise ValueError(f"{key}={v!r}: must lie in {interval}")
    if isinstance(hp.get("ent_coef"), str) and not hp["ent_coef"].startswith("auto"):
        raise ValueError(f"ent_coef={hp['ent_coef']!r}: must be a number or 'auto[_<init>]'")
    est = hp.get("observe_estimator", "none")
    if est != "none":
        from baselines.scheduling import ESTIMATORS_OBSERVED

        if est not in ESTIMATORS_OBSERVED:
            raise ValueError(
                f"observe_estimator={est!r}: must be 'none' or one of {ESTIMATORS_OBSERVED}"
            )
    groups = hp.get("domain_randomization_groups")
    if groups is not None:
        if isinstance(groups, bool) or not isinstance(groups, int) or groups < 1:
            raise ValueError(f"domain_randomization_groups={groups!r}: must be an int >= 1")
        if not hp.get("domain_randomization"):
            raise ValueError(
                f"domain_randomization_groups={groups}: needs domain_randomization ranges"
            )
        n_envs = hp.get("n_envs")
        if isinstance(n_envs, int) and n_envs % groups:
            raise ValueError(f"domain_randomization_groups={groups}: must divide n_envs={n_envs}")
    motion = hp.get("observe_motion", "none")
    if motion != "none":
        if motion not in MOTION_REFERENCES:
            raise ValueError(
                f"observe_motion={motion!r}: must be 'none' or one of {MOTION_REFERENCES}"
            )
        if hp.get("action_mode") != "gains_ff":
            raise ValueError(
                f"observe_motion={motion!r}: needs action_mode='gains_ff' "
                f"(is {hp.get('action_mode')!r})"
            )
        if hp.get("domain_randomization") and not hp.get("domain_randomization_groups"):
            raise ValueError(
                f"observe_motion={motion!r}: domain randomisation with a motion filter needs "
                "domain_randomization_groups (the batched form)"
            )
    tau_b = hp.get("bias_integrator_s")
    if tau_b is not None:
        if hp.get("action_mode") != "gains_ff":
            raise ValueError(
                f"bias_integrator_s={tau_b!r}: needs action_mode='gains_ff' "
                f"(is {hp.get('action_mode')!r})"
            )
        if hp.get("residual", "none") != "none":
            raise ValueError(
                f"bias_integrator_s={tau_b!r}: not available for residual agents "
                f"(residual={hp['residual']!r})"
            )
    for key, value in (hp.get("reward_overrides") or {}).items():
        if key not in REWARD_FIELDS:
            raise ValueError(
                f"reward_overrides.{key}={value!r}: not a reward weight; must be one of "
                f"{REWARD_FIELDS}"
            )
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"reward_overrides.{key}={value!r}: must be a number")
        if not (_finite(value) and value >= 0):
            raise ValueError(f"reward_overrides.{key}={value!r}: must be a finite number >= 0")
    if hp.get("domain_randomization") and not groups and est != "none":
        raise ValueError(
            f"observe_estimator={est!r}: domain randomisation with an estimator needs "
            "domain_randomization_groups (the batched form)"
        )
    if hp.get("domain_randomization"):
        from agents.randomization import check_ranges

        check_ranges(hp["domain_randomization"], hp.get("scenario", "random_tissue"))
        if hp.get("residual", "none") != "none":
            raise ValueError("domain_randomization: not available for residual agents")


def load_hyperparams(
    algo: str,
    path: str | os.PathLike | None = None,
    overrides: dict | None = None,
    budget: str = "default",
) -> dict[str, Any]:
    """The resolved hyperparameters of ``algo``: the file's ``default`` block updated by the
    algorithm's block, its ``total_timesteps`` and ``eval_freq`` scaled by the ``budget``'s
    ``timesteps_factor`` (the file's ``budgets`` block; the same number of evaluations
    whatever the budget), then updated by ``overrides`` (dotted keys of
    :class:`HyperparamBlock`, ``normalize.clip_obs``; a mapping is merged into its section).
    Every block and override goes through the scenarios' typed loader
    (:func:`softcontact_env.config.from_dict`): an override takes its field's type (``"1e-3"``
    and ``1e-3`` are floats); unknown keys, values of the wrong type and values out of range
    (``gamma`` in (0, 1], ...) raise ``ValueError`` naming the dotted key."""
    from softcontact_env.config import from_dict, set_dotted

    data = _read_file(path)
    if algo in NON_AGENT_BLOCKS or algo not in data:
        names = [k for k in data if k not in NON_AGENT_BLOCKS]
        raise ValueError(f"algo={algo!r}: must be one of the file's agents {names}")
    hp = copy.deepcopy(data.get("default", {}))
    hp.update(copy.deepcopy(data[algo]))
    hp.setdefault("algo", algo)
    hp.setdefault("frame_stack", 1)
    hp.setdefault("residual", "none")
    hp.setdefault("residual_scale", 1.0)
    hp.setdefault("domain_randomization", {})
    hp.setdefault("observe_estimator", "none")
    hp.setdefault("observe_motion", "none")
    if hp["algo"] not in ALGOS:
        raise ValueError(f"{algo}.algo={hp['algo']!r}: must be one of {ALGOS}")
    factor = _budget_factor(data.get("budgets", {}), budget)
    for key in ("total_timesteps", "eval_freq"):
        if isinstance(hp.get(key), int):
            hp[key] = max(1, int(round(hp[key] * factor)))
    if overrides:
        for key, value in overrides.items():
            set_dotted(hp, HyperparamBlock, key, value, "")
        hp = _set_keys(from_dict(HyperparamBlock, hp))
    for key in ("scenario", "action_mode", "n_envs", "total_timesteps", "normalize"):
        if key not in hp:
            raise ValueError(f"{algo}.{key}: missing (neither its block nor default sets it)")
    for key in ("eval_freq", "n_eval_episodes", "policy"):
        if key not in hp:
            raise ValueError(f"{algo}.{key}: missing (neither its block nor default sets it)")
    _check_hyperparams(hp)
    return hp


def _budget_factor(budgets: dict, budget: str) -> float:
    """``timesteps_factor`` of the named budget (1 for ``default`` when the file has none)."""
    if budget == "default" and "default" not in budgets:
        return 1.0
    if budget not in budgets:
        raise ValueError(f"budget={budget!r}: must be one of {sorted(budgets) or ['default']}")
    factor = budgets[budget].timesteps_factor
    if not (math.isfinite(factor) and factor > 0):
        raise ValueError(f"budgets.{budget}.timesteps_factor={factor!r}: must be a number > 0")
    return factor


def hyperparams_digest(algo: str, seed: int, hyperparams: dict) -> str:
    """A short hash of what defines a run: algorithm, seed and resolved hyperparameters."""
    blob = json.dumps({"algo": algo, "seed": seed, **hyperparams}, sort_keys=True, default=str)
    return hashlib.sha1(blob.encode()).hexdigest()[:10]


def _parse_set(items: list[str]) -> dict:
    """``key=value`` pairs, each value a YAML scalar or collection (``1e-3`` is a float):
    :func:`softcontact_env.config.parse_set`; :func:`load_hyperparams` then gives it the
    type of its field."""
    from softcontact_env.config import parse_set

    return parse_set(items)
