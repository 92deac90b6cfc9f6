"""Hyperparameters found by an Optuna search (``softcontact-train --optimize``).

As rl-baselines3-zoo's ``--optimize`` does (its ``exp_manager.py`` and
``hyperparams_opt.py``), a study of ``n_trials`` trials, each one a training run of an agent
of ``configs/training/agents.yaml`` with some hyperparameters drawn from the algorithm's
search space (:data:`SEARCH_SPACES`) and the block's others, for ``n_timesteps`` environment
steps. Every trial is built by the same code as a plain training run
(:func:`agents.train.build_run`) and writes a full run folder; its periodic evaluations on
the held-out validation seeds (:class:`agents.evaluation.FixedSeedEval`) are reported to the
trial, which the pruner stops when it falls behind the other trials.

The objective (maximised) is the negated mean validation force RMSE (N) at the trial's last
evaluation, the leaderboard's ranking metric (:func:`validation_objective`): the force RMSE
after first contact + 1 s of each validation episode, where an episode that never touched
the tissue or ended unsafe counts as at least ``force_desired_n`` (the RMSE of not pressing
at all), averaged over the ``n_eval_episodes`` episodes. ``-0.25`` is a mean RMSE of 0.25 N.

Sampler and pruner: ``TPESampler(n_startup_trials=K, seed=S, multivariate=True)`` (the first
K trials random) and ``MedianPruner(n_startup_trials=K, n_warmup_steps=n_evaluations // 3 +
1)`` (a trial is stopped after an evaluation whose value is below the median of the earlier
trials' at the same evaluation, never in its first ``n_evaluations // 3`` evaluations nor
while fewer than K trials have finished). The pruner's steps are the evaluations (1, 2, ...;
Optuna prunes from ``step == n_warmup_steps`` on, hence the + 1): a trial
evaluates every ``eval_freq = n_timesteps // (n_evaluations * n_envs)`` steps of its
sub-environments (unless ``--set eval_freq`` fixes it). Every trial trains with seed S.

Keys given with ``--set`` are fixed: they are not sampled (``--set n_steps=32`` searches the
other PPO hyperparameters). Sampled combinations that SB3 cannot use are repaired or
rejected, recorded in the trial's user attributes ``repaired`` / ``rejected``: a PPO
``batch_size`` larger than the rollout ``n_steps * n_envs`` is cut to the rollout; a rollout
longer than ``n_timesteps``, or (SAC, TD3, TQC) ``learning_starts >= n_timesteps``, is rejected
(the trial is recorded as pruned, without training). A trial whose training raises (SB3's
``ValueError``/``AssertionError`` on NaN) is pruned as well, its ``error`` recorded.

The study folder (``--study-out``, default ``results/optimize/AGENT``)::

    study.db      the Optuna study (SQLite, optuna.storages.RDBStorage): the same command
                  again resumes it up to n_trials finished (complete or pruned) trials;
                  another budget in the same folder is an error
    trials.csv    study.trials_dataframe(): every trial's value, parameters, state, and
                  user attributes (the hyperparameters it trained with, repairs, RMSE in N)
    best.yaml     the best trial's hyperparameters as a block of agents.yaml, complete
                  (default block merged: it trains as ``--hyperparams best.yaml``), its
                  total_timesteps and eval_freq the block's, not the study's; a comment header
                  with the study's budget, sampler, pruner, wall time and command
    trials/trial_N/   each trial's run folder (agents.train; no train.json if pruned)

Examples
--------
.. code-block:: console

    softcontact-train --algo ppo --optimize --n-trials 50 --n-timesteps 100000
    softcontact-train --algo sac --optimize --n-trials 20 --n-timesteps 30000 --seed 1 \\
        --study-out results/optimize/sac-seed1
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import yaml

from agents.evaluation import FixedSeedEval
from agents.hyperparams import load_hyperparams
from agents.train import TrainArgs, build_run, finish_run, learn_run

__all__ = [
    "SEARCH_SPACES",
    "OptimizeArgs",
    "OptimizeResult",
    "TrialEval",
    "optimize",
    "sample_on_policy",
    "sample_off_policy",
    "sample_residual",
    "validation_objective",
]


def validation_objective(rmse_n, unsafe, force_desired_n: float) -> float:
    """The study's objective of one evaluation: ``-mean(RMSE)`` (N) over its episodes.

    Parameters
    ----------
    rmse_n : array_like
        Force RMSE (N) of each validation episode (NaN: the tool never touched).
    unsafe : array_like of bool
        Whether each episode ended unsafe.
    force_desired_n : float
        The desired force (N): an episode that never touched or ended unsafe counts as at
        least this RMSE (that of a zero force), so that failing never scores better than
        tracking badly.

    Returns
    -------
    float
        The negated mean (N); higher is better.
    """
    r = np.asarray(rmse_n, dtype=float)
    bad = ~np.isfinite(r) | np.asarray(unsafe, dtype=bool)
    # fmax ignores NaN: an episode without contact counts as force_desired_n
    penalised = np.where(bad, np.fmax(r, force_desired_n), r)
    return -float(np.mean(penalised))


class TrialEval(FixedSeedEval):
    """:class:`agents.evaluation.FixedSeedEval` reporting every evaluation to an Optuna trial
    (:func:`validation_objective`, step = the evaluation's number from 1) and stopping the
    training when the trial's pruner says so (``is_pruned``).

    Parameters
    ----------
    *args, **kwargs :
        :class:`agents.evaluation.FixedSeedEval`'s.
    trial : optuna.Trial
        The trial to report to.
    """

    def __init__(self, *args, trial: optuna.Trial, **kwargs):
        super().__init__(*args, **kwargs)
        self.trial = trial
        self.is_pruned = False
        self.last_value: float | None = None

    def _on_step(self) -> bool:
        evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        keep_going = super()._on_step()
        if evaluating:
            value = validation_objective(self.rmse_n[-1], self.unsafe[-1], self.force_desired_n)
            self.last_value = value
            self.trial.report(value, len(self.rmse_n))
            if self.trial.should_prune():
                self.is_pruned = True
                return False
        return keep_going


#: the named network sizes of the search spaces (``policy_kwargs.net_arch``)
NET_ARCHS = {"small": [64, 64], "medium": [256, 256], "big": [400, 300]}


def sample_on_policy(trial: optuna.Trial, fixed: set[str]) -> dict[str, Any]:
    """PPO / RecurrentPPO hyperparameters (dotted keys of the block) drawn for ``trial``;
    keys in ``fixed`` are not drawn.

    ``learning_rate`` log-uniform in [1e-5, 2e-3]; ``n_steps`` (steps per sub-env and
    rollout) in {16, ..., 512}; ``batch_size`` in {32, ..., 2048}; ``n_epochs`` in {1, 5, 10,
    20}; ``gamma = 1 - one_minus_gamma``, the latter log-uniform in [1e-3, 0.1] (horizons of
    10 to 1000 steps, 0.2 to 20 s at 50 Hz); ``gae_lambda = 1 - one_minus_gae_lambda``, the
    latter log-uniform in [1e-3, 0.2]; ``clip_range`` in {0.1, 0.2, 0.3, 0.4}; ``ent_coef``
    log-uniform in [1e-8, 0.1]; ``policy_kwargs.log_std_init`` (log of the initial action
    std, actions in [-1, 1]) uniform in [-3, 0]; ``policy_kwargs.net_arch`` small (64, 64)
    or medium (256, 256).
    """
    out: dict[str, Any] = {}

    def draw(key: str, fn: Callable[[], Any]) -> None:
        if key not in fixed:
            out[key] = fn()

    draw("learning_rate", lambda: trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True))
    draw("n_steps", lambda: trial.suggest_categorical("n_steps", [16, 32, 64, 128, 256, 512]))
    draw(
        "batch_size",
        lambda: trial.suggest_categorical("batch_size", [32, 64, 128, 256, 512, 1024, 2048]),
    )
    draw("n_epochs", lambda: trial.suggest_categorical("n_epochs", [1, 5, 10, 20]))
    draw("gamma", lambda: 1.0 - trial.suggest_float("one_minus_gamma", 1e-3, 0.1, log=True))
    draw(
        "gae_lambda",
        lambda: 1.0 - trial.suggest_float("one_minus_gae_lambda", 1e-3, 0.2, log=True),
    )
    draw("clip_range", lambda: trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3, 0.4]))
    draw("ent_coef", lambda: trial.suggest_float("ent_coef", 1e-8, 0.1, log=True))
    draw(
        "policy_kwargs.log_std_init",
        lambda: trial.suggest_float("log_std_init", -3.0, 0.0),
    )
    draw(
        "policy_kwargs.net_arch",
        lambda: NET_ARCHS[trial.suggest_categorical("net_arch", ["small", "medium"])],
    )
    return out


def sample_off_policy(trial: optuna.Trial, fixed: set[str]) -> dict[str, Any]:
    """SAC / TD3 / TQC hyperparameters (dotted keys of the block) drawn for ``trial``; keys
    in ``fixed`` are not drawn.

    ``learning_rate`` log-uniform in [1e-5, 2e-3]; ``batch_size`` in {64, ..., 1024};
    ``gamma = 1 - one_minus_gamma``, the latter log-uniform in [1e-3, 0.1]; ``tau`` (Polyak
    coefficient) log-uniform in [1e-3, 0.08]; ``train_freq`` (steps per sub-env between
    updates) and ``gradient_steps`` (per update) in {1, 2, 4, 8}; ``policy_kwargs.net_arch``
    small (64, 64), medium (256, 256) or big (400, 300); ``learning_starts`` (env steps of
    random actions before the first update) in {500, 1000, 2000, 5000, 10000}.
    """
    out: dict[str, Any] = {}

    def draw(key: str, fn: Callable[[], Any]) -> None:
        if key not in fixed:
            out[key] = fn()

    draw("learning_rate", lambda: trial.suggest_float("learning_rate", 1e-5, 2e-3, log=True))
    draw("batch_size", lambda: trial.suggest_categorical("batch_size", [64, 128, 256, 512, 1024]))
    draw("gamma", lambda: 1.0 - trial.suggest_float("one_minus_gamma", 1e-3, 0.1, log=True))
    draw("tau", lambda: trial.suggest_float("tau", 1e-3, 0.08, log=True))
    draw("train_freq", lambda: trial.suggest_categorical("train_freq", [1, 2, 4, 8]))
    draw("gradient_steps", lambda: trial.suggest_categorical("gradient_steps", [1, 2, 4, 8]))
    draw(
        "policy_kwargs.net_arch",
        lambda: NET_ARCHS[trial.suggest_categorical("net_arch", ["small", "medium", "big"])],
    )
    draw(
        "learning_starts",
        lambda: trial.suggest_categorical("learning_starts", [500, 1000, 2000, 5000, 10000]),
    )
    return out


def sample_residual(trial: optuna.Trial, fixed: set[str]) -> dict[str, Any]:
    """A residual agent's ``residual_scale`` (the agent's action is scaled by it before it
    is added to its reference's, :mod:`agents.residual`), log-uniform in [0.05, 1], unless
    ``fixed``."""
    if "residual_scale" in fixed:
        return {}
    return {"residual_scale": trial.suggest_float("residual_scale", 0.05, 1.0, log=True)}


#: the search space of each algorithm (:data:`agents.algos.ALGOS`)
SEARCH_SPACES: dict[str, Callable[[optuna.Trial, set[str]], dict[str, Any]]] = {
    "ppo": sample_on_policy,
    "recurrent_ppo": sample_on_policy,
    "sac": sample_off_policy,
    "td3": sample_off_policy,
    "tqc": sample_off_policy,
}


@dataclass
class OptimizeArgs:
    """Settings of one study.

    Attributes
    ----------
    algo : str
        An agent of the hyperparameter file (its block's ``algo`` picks the search space).
    n_trials : int
        Finished (complete or pruned) trials the study should hold, >= 1.
    n_timesteps : int
        Environment steps (all sub-envs) each trial trains for.
    n_startup_trials : int
        Random trials before TPE, and trials before the pruner prunes, >= 0.
    n_evaluations : int
        Evaluations per trial, >= 1 (sets ``eval_freq`` unless ``overrides`` does).
    seed : int
        Seeds the sampler and every trial's training.
    study_out : Path or None
        The study folder (None: ``results/optimize/ALGO``).
    hyperparams : str or None
        The hyperparameter file (None: the shipped one).
    overrides : dict
        ``--set`` keys: fixed for every trial, not sampled.
    """

    algo: str
    n_trials: int
    n_timesteps: int
    n_startup_trials: int = 5
    n_evaluations: int = 10
    seed: int = 0
    study_out: Path | None = None
    hyperparams: str | None = None
    overrides: dict = field(default_factory=dict)


@dataclass
class OptimizeResult:
    """What :func:`optimize` did: the study, its folder, the best block's file (None when
    no trial completed) and the summary line."""

    study: optuna.Study
    folder: Path
    best_yaml: Path | None
    summary: str


def _check(args: OptimizeArgs) -> dict:
    """Validate ``args``; returns the block's resolved hyperparameters with the user's
    overrides (a ``ValueError`` names the bad field)."""
    for name, low in (("n_trials", 1), ("n_timesteps", 1), ("n_evaluations", 1)):
        value = getattr(args, name)
        if not isinstance(value, int) or value < low:
            raise ValueError(f"--{name.replace('_', '-')}={value!r}: must be an integer >= {low}")
    if not isinstance(args.n_startup_trials, int) or args.n_startup_trials < 0:
        raise ValueError(f"--n-startup-trials={args.n_startup_trials!r}: must be an integer >= 0")
    if args.seed < 0:
        raise ValueError(f"--seed={args.seed}: must be >= 0")
    if "total_timesteps" in args.overrides:
        raise ValueError("--set total_timesteps: --n-timesteps sets it for --optimize")
    hp = load_hyperparams(args.algo, args.hyperparams, args.overrides)
    if hp["algo"] not in SEARCH_SPACES:  # pragma: no cover - every ALGOS entry has one
        raise ValueError(f"{args.algo}.algo={hp['algo']!r}: no search space")
    per_eval = args.n_evaluations * hp["n_envs"]
    if "eval_freq" not in args.overrides and args.n_timesteps < per_eval:
        raise ValueError(
            f"--n-timesteps={args.n_timesteps}: fewer than n_evaluations * n_envs = "
            f"{args.n_evaluations} * {hp['n_envs']} steps"
        )
    return hp


def _fixed_keys(overrides: dict) -> set[str]:
    """The dotted keys ``overrides`` sets (a mapping's keys one level down too:
    ``policy_kwargs={net_arch: [32]}`` fixes ``policy_kwargs.net_arch``)."""
    out = set(overrides)
    for key, value in overrides.items():
        if isinstance(value, dict):
            out.update(f"{key}.{k}" for k in value)
    return out


def _repair(
    sampled: dict, base: dict, n_timesteps: int, trial: optuna.Trial
) -> tuple[dict, str | None]:
    """Repair the sampled ``sampled`` against the block's ``base`` (the trial's user attribute
    ``repaired``); returns them and the reason to reject the trial (None: trains)."""
    hp = {**base, **sampled}
    n_envs = hp["n_envs"]
    if hp["algo"] in ("ppo", "recurrent_ppo"):
        rollout = hp["n_steps"] * n_envs
        if rollout > n_timesteps:
            return sampled, (
                f"rollout n_steps * n_envs = {hp['n_steps']} * {n_envs} > n_timesteps={n_timesteps}"
            )
        if hp.get("batch_size", 64) > rollout:
            trial.set_user_attr(
                "repaired", f"batch_size {hp['batch_size']} -> {rollout} (n_steps * n_envs)"
            )
            sampled = {**sampled, "batch_size": rollout}
    elif hp.get("learning_starts", 100) >= n_timesteps:
        return sampled, f"learning_starts={hp['learning_starts']} >= n_timesteps={n_timesteps}"
    return sampled, None


def _budget(args: OptimizeArgs) -> dict:
    """What defines the study: resuming it with other values is an error."""
    return {
        "agent": args.algo,
        "n_timesteps": args.n_timesteps,
        "n_evaluations": args.n_evaluations,
        "n_startup_trials": args.n_startup_trials,
        "seed": args.seed,
        "hyperparams": str(args.hyperparams) if args.hyperparams else None,
        "overrides": {k: args.overrides[k] for k in sorted(args.overrides)},
    }


def optimize(
    args: OptimizeArgs,
    command: str | None = None,
    pruner: optuna.pruners.BasePruner | None = None,
) -> OptimizeResult:
    """Run (or resume) the study of ``args`` and write its folder (the module docstring).

    Parameters
    ----------
    args : OptimizeArgs
        The study.
    command : str or None
        The command line, recorded in the study and ``best.yaml``.
    pruner : optuna.pruners.BasePruner or None
        None: ``MedianPruner(n_startup_trials, n_warmup_steps=n_evaluations // 3 + 1)``.

    Returns
    -------
    OptimizeResult

    Raises
    ------
    ValueError
        Bad settings (named), or a study in the folder with another budget.
    """
    import json

    from optuna.trial import TrialState

    base = _check(args)
    fixed = _fixed_keys(args.overrides)
    sample = SEARCH_SPACES[base["algo"]]
    folder = Path(args.study_out or f"results/optimize/{args.algo}")
    eval_freq = args.overrides.get(
        "eval_freq", max(1, args.n_timesteps // (args.n_evaluations * base["n_envs"]))
    )
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    sampler = optuna.samplers.TPESampler(
        n_startup_trials=args.n_startup_trials, seed=args.seed, multivariate=True
    )
    if pruner is None:
        # the steps are the evaluations from 1; Optuna prunes from step == n_warmup_steps on:
        # the first n_evaluations // 3 evaluations are never pruned
        warmup = args.n_evaluations // 3 + 1
        pruner = optuna.pruners.MedianPruner(
            n_startup_trials=args.n_startup_trials, n_warmup_steps=warmup
        )
        pruner_name = (
            f"MedianPruner(n_startup_trials={args.n_startup_trials}, n_warmup_steps={warmup})"
        )
    else:
        pruner_name = type(pruner).__name__
    folder.mkdir(parents=True, exist_ok=True)
    storage = optuna.storages.RDBStorage(
        f"sqlite:///{(folder / 'study.db').resolve()}", heartbeat_interval=60, grace_period=180
    )
    study = optuna.create_study(
        study_name=args.algo,
        storage=storage,
        sampler=sampler,
        pruner=pruner,
        direction="maximize",
        load_if_exists=True,
    )
    budget = _budget(args)
    stored = study.user_attrs.get("budget")
    if stored is None:
        study.set_user_attr("budget", budget)
        study.set_user_attr("command", command)
    elif json.dumps(stored, sort_keys=True) != json.dumps(budget, sort_keys=True):
        changed = sorted(k for k in budget if stored.get(k) != budget[k])
        raise ValueError(
            f"--study-out={str(folder)!r}: holds a study with other "
            + ", ".join(f"{k}={stored.get(k)!r}" for k in changed)
            + "; use another folder"
        )

    def objective(trial: optuna.Trial) -> float:
        drawn = sample(trial, fixed)
        if base["residual"] != "none":  # and the residual's scale
            drawn.update(sample_residual(trial, fixed))
        sampled, rejected = _repair(drawn, base, args.n_timesteps, trial)
        trial.set_user_attr("hyperparams", _plain(sampled))
        if rejected is not None:
            trial.set_user_attr("rejected", rejected)
            raise optuna.TrialPruned(rejected)
        overrides = {
            **args.overrides,
            **sampled,
            "total_timesteps": args.n_timesteps,
            "eval_freq": eval_freq,
        }
        out = folder / "trials" / f"trial_{trial.number}"
        targs = TrainArgs(args.algo, args.seed, out, args.hyperparams, overrides)
        r = build_run(targs, TrialEval, trial=trial)
        try:
            try:
                seconds = learn_run(r, command)
            except (AssertionError, ValueError) as exc:
                # divergent hyperparameters: NaN in the networks (SB3 / torch raise)
                msg = " ".join(str(exc).split())
                trial.set_user_attr("error", f"{type(exc).__name__}: {msg}")
                raise optuna.TrialPruned(msg) from None
            cb = r.callback
            trial.set_user_attr("evaluations", len(cb.rmse_n))
            if cb.last_value is not None:
                trial.set_user_attr("rmse_n", -cb.last_value)
            if cb.is_pruned:
                raise optuna.TrialPruned(f"pruned after {len(cb.rmse_n)} evaluations")
            finish_run(r, seconds)
        finally:
            r.close()
        if cb.last_value is None:
            raise ValueError(
                f"eval_freq={eval_freq}: no evaluation in n_timesteps={args.n_timesteps}"
            )
        return cb.last_value

    finished = (TrialState.COMPLETE, TrialState.PRUNED)
    todo = args.n_trials - len(study.get_trials(deepcopy=False, states=finished))
    t0 = time.perf_counter()
    interrupted = False
    if todo > 0:
        try:
            study.optimize(objective, n_trials=todo, gc_after_trial=True)
        except KeyboardInterrupt:
            interrupted = True
    seconds = time.perf_counter() - t0
    best = _write_outputs(study, args, folder, command, seconds, pruner_name)
    trials = study.get_trials(deepcopy=False)
    counts = {s: sum(t.state == s for t in trials) for s in TrialState}
    states = ", ".join(
        f"{counts[s]} {s.name.lower()}" for s in TrialState if counts[s] and s != TrialState.WAITING
    )
    head = f"optimized {args.algo}" + (" (interrupted)" if interrupted else "")
    n_trials = f"{len(trials)} trial{'' if len(trials) == 1 else 's'}"
    if best is None:
        summary = f"{head}: {n_trials} ({states}), none completed -> {folder}"
    else:
        t = study.best_trial
        summary = (
            f"{head}: {n_trials} ({states}) of {args.n_timesteps} steps in "
            f"{seconds:.0f} s, best trial {t.number}: validation RMSE {-study.best_value:.4g} N -> {best}"
        )
    return OptimizeResult(study, folder, best, summary)


def _plain(value: Any) -> Any:
    """``value`` as plain YAML/JSON data (numpy scalars as Python numbers)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def best_block(args: OptimizeArgs, trial: optuna.trial.FrozenTrial) -> dict:
    """The block of ``args.algo`` that ``trial`` trained with, complete: the file's
    ``default`` and agent blocks merged, the study's ``--set`` keys and the trial's sampled
    hyperparameters set; ``total_timesteps`` and ``eval_freq`` those of the blocks (unless
    ``--set eval_freq``). Checked by the typed loader."""
    from agents.hyperparams import HyperparamBlock, _read_file, _set_keys
    from softcontact_env.config import from_dict, set_dotted

    data = _read_file(args.hyperparams)
    block = {**data.get("default", {}), **data[args.algo]}
    for key, value in {**args.overrides, **trial.user_attrs["hyperparams"]}.items():
        set_dotted(block, HyperparamBlock, key, value, "")
    return _plain(_set_keys(from_dict(HyperparamBlock, block, args.algo)))


def _write_outputs(
    study: optuna.Study,
    args: OptimizeArgs,
    folder: Path,
    command: str | None,
    seconds: float,
    pruner_name: str,
) -> Path | None:
    """``trials.csv`` and (when a trial completed) ``best.yaml``; returns the latter's
    path. ``seconds``: this session's wall time (s)."""
    from optuna.trial import TrialState

    from softcontact_env.tools.io import atomic_output, write_text_atomic

    with atomic_output(folder / "trials.csv") as tmp:
        study.trials_dataframe().to_csv(tmp, index=False)
    trials = study.get_trials(deepcopy=False)
    if not any(t.state == TrialState.COMPLETE for t in trials):
        return None
    best = study.best_trial
    n = {s: sum(t.state == s for t in trials) for s in (TrialState.COMPLETE, TrialState.PRUNED)}
    total_s = sum(
        (t.datetime_complete - t.datetime_start).total_seconds()
        for t in trials
        if t.datetime_complete is not None and t.datetime_start is not None
    )
    sampled = sorted(best.user_attrs["hyperparams"])
    header = [
        f"The best trial of an Optuna study (softcontact-train --optimize): the `{args.algo}` block",
        "of configs/training/agents.yaml, complete (the default block merged in): paste it over",
        f"that block, or train it as is: softcontact-train --algo {args.algo} --hyperparams best.yaml",
        f"study: {len(trials)} trials ({n[TrialState.COMPLETE]} complete, "
        f"{n[TrialState.PRUNED]} pruned; n_trials={args.n_trials}), "
        f"n_timesteps={args.n_timesteps} per trial, n_evaluations={args.n_evaluations}, "
        f"seed={args.seed}",
        f"sampler: TPESampler(n_startup_trials={args.n_startup_trials}, seed={args.seed}, "
        f"multivariate=True); pruner: {pruner_name}",
        f"wall time: {total_s:.0f} s over the trials ({seconds:.0f} s in the last session)",
        f"best: trial {best.number}, mean validation force RMSE {-study.best_value:.4g} N "
        f"(objective {study.best_value:.6g} = -RMSE at its last evaluation)",
        "sampled: " + ", ".join(sampled),
        "total_timesteps, eval_freq: the block's, not the study's",
        f"command: {command or 'agents.optimize.optimize'}",
    ]
    body = yaml.safe_dump(
        {args.algo: best_block(args, best)}, sort_keys=False, default_flow_style=None
    )
    text = "".join(f"# {line}\n" for line in header) + body
    write_text_atomic(folder / "best.yaml", text)
    return folder / "best.yaml"
