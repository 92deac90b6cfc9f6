"""Train a learned gain-scheduling agent (``softcontact-train``).

The agent picks the admittance controller's ``K_hat``, ``K_P`` and ``K_I`` multipliers every
step, like the reference policies do, from the same observation. It trains with a
stable-baselines3 / sb3-contrib algorithm (SAC, PPO, TD3, TQC, RecurrentPPO) on the batched
reduced backend (:class:`agents.vec_env.BatchedVecEnv`, N environments in one process;
residual agents: :class:`agents.residual.ResidualVecEnv`, single envs in a ``DummyVecEnv``
with their reference policies' RLS estimators stepped as one batch; domain-randomised
agents: a ``DummyVecEnv`` of single envs), with
``VecNormalize`` on observations and rewards and an ``EvalCallback`` on fixed held-out
validation seeds (:class:`agents.evaluation.FixedSeedEval`).

A run folder holds everything needed to reuse and to audit the agent::

    model.zip          the SB3 model
    vecnormalize.npz   the observation statistics the policy was trained with (plain
                       arrays, no pickle: :class:`agents.policy.LearnedPolicy` loads them
                       into a ``VecNormalize``)
    config.yaml        the resolved hyperparameters, the command line and the versions
    evaluations.npz    the periodic evaluations (deterministic, on the same held-out
                       validation seeds every time, :mod:`agents.evaluation`): returns,
                       episode lengths, the leaderboard's force RMSE and unsafe flags
    logs/progress.csv  SB3's training log (CSV logger)
    train.json         wall time, timesteps, final evaluation return and its ``eval_seeds``
                       (equal to SB3 ``evaluate_policy`` on those seeds; written last: a
                       folder without it is an interrupted run, which the leaderboard
                       retrains)

Hyperparameters come from ``configs/training/agents.yaml`` (``default`` block + one block per
algorithm, as rl-baselines3-zoo does), each block read by the scenarios' strict typed loader as
a :class:`agents.hyperparams.HyperparamBlock`; ``--set key=value`` overrides single (dotted)
keys, the value a YAML scalar or collection given the field's type (``--set
learning_rate=1e-3`` is a float). The algorithms are :mod:`agents.algos`'.

Examples
--------
.. code-block:: console

    softcontact-train --algo sac --seed 0 --out results/agents/sac-seed0
    softcontact-train --algo ppo --seed 1 --set total_timesteps=20000
    softcontact-train --algo ppo --optimize --n-trials 50 --n-timesteps 100000

``--optimize`` runs an Optuna search of the agent's hyperparameters instead
(:mod:`agents.optimize`; ``--n-trials``, ``--n-timesteps``, ``--n-startup-trials``,
``--n-evaluations``, ``--study-out``): every trial is a run built by :func:`build_run`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

# the names this module always had, re-exported from the modules that hold them now
# (``from agents.train import load_hyperparams`` keeps working)
from agents.algos import ALGOS, _algo_class  # noqa: F401
from agents.hyperparams import (  # noqa: F401
    NON_AGENT_BLOCKS,
    RUN_KEYS,
    HyperparamBlock,
    _parse_set,
    agent_names,
    hyperparams_digest,
    load_hyperparams,
)
from softcontact_env.tools.io import shell_join

__all__ = [
    "ALGOS",
    "TrainArgs",
    "TrainingRun",
    "build_run",
    "learn_run",
    "finish_run",
    "hyperparams_digest",
    "load_hyperparams",
    "make_eval_env",
    "train",
    "main",
]


@dataclass
class TrainArgs:
    """Settings of one training run.

    Attributes
    ----------
    algo : str
        An agent of the hyperparameter file (a block: ``sac``, ``ppo``, ``td3``, ``tqc``,
        ``recurrent_ppo``, ``sac_stack4``, ``residual_sac_adaptive_rls``, ...).
    seed : int
        Seeds SB3, torch and the environments (sub-environment ``i`` gets ``seed * n_envs + i``
        inside the scenario's train seeds).
    out : Path
        Run folder (created).
    hyperparams : path or None
        YAML file like ``configs/training/agents.yaml`` (None: the shipped one).
    overrides : dict
        Single hyperparameters replacing the file's.
    budget : str
        A block of the file's ``budgets`` (``default``: what ``make benchmark`` trains,
        ``full``: 10x longer).
    """

    algo: str
    seed: int = 0
    out: Path = Path("results/agents/run")
    hyperparams: str | None = None
    overrides: dict = field(default_factory=dict)
    budget: str = "default"


def _train_seed(cfg, seed: int, n_envs: int) -> int:
    """The first environment seed of a run: inside the scenario's train seeds when it has
    them (random_tissue), so that its test seeds stay unseen."""
    rt = cfg.random_tissue
    lo, hi = rt.train_seeds if rt is not None else (0, 2**31 - 1)
    first = lo + seed * n_envs
    if first + n_envs > hi:
        raise ValueError(f"seed={seed}: seeds {first}..{first + n_envs - 1} leave train_seeds")
    return first


@dataclass
class TrainingRun:
    """What :func:`build_run` sets up for one training run, before ``learn``: the one code
    path that builds a run's env, model and evaluation (:func:`train`, and every trial of
    ``softcontact-train --optimize``, :mod:`agents.optimize`).

    Attributes
    ----------
    args : TrainArgs
        The run's settings.
    hp : dict
        The SB3 / sb3-contrib constructor's resolved hyperparameters (``policy`` included).
    run : dict
        The run's resolved settings (:data:`agents.hyperparams.RUN_KEYS`).
    digest : str
        :func:`hyperparams_digest` of the resolved hyperparameters.
    seeds : list of int
        The validation seeds the evaluations reset to (:func:`agents.evaluation.validation_seeds`).
    venv : VecNormalize
        The training env.
    eval_env : VecNormalize
        The evaluation env (:func:`make_eval_env`).
    callback : FixedSeedEval
        The periodic evaluation (or the subclass given to :func:`build_run`).
    model : BaseAlgorithm
        The SB3 model, not trained yet.
    """

    args: TrainArgs
    hp: dict
    run: dict
    digest: str
    seeds: list
    venv: Any
    eval_env: Any
    callback: Any
    model: Any

    def close(self) -> None:
        """Close the training and the evaluation env."""
        self.venv.close()
        self.eval_env.close()


def build_run(
    args: TrainArgs, eval_callback: type | None = None, **callback_kwargs: Any
) -> TrainingRun:
    """Resolve ``args``' hyperparameters and build the run's env, evaluation and model.

    Parameters
    ----------
    args : TrainArgs
        The run; its ``out`` folder is the evaluation's ``log_path`` (not created here).
    eval_callback : type or None
        The periodic evaluation's class: :class:`agents.evaluation.FixedSeedEval` (None) or a
        subclass taking the same arguments plus ``callback_kwargs``.
    **callback_kwargs
        Further arguments of ``eval_callback``.

    Returns
    -------
    TrainingRun
        Ready for :func:`learn_run`.

    Raises
    ------
    ValueError
        Bad hyperparameters (named), also those SB3 or torch reject.
    """
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.evaluation import FixedSeedEval, validation_seeds
    from softcontact_env.config import load_scenario

    hp = load_hyperparams(args.algo, args.hyperparams, args.overrides, args.budget)
    digest = hyperparams_digest(args.algo, args.seed, hp)
    run = {k: hp.pop(k) for k in RUN_KEYS if k in hp}
    out = Path(args.out)
    cfg = load_scenario(run["scenario"])
    n = run["n_envs"]
    n_eval = run["n_eval_episodes"]
    seeds = validation_seeds(cfg, n_eval)

    first = _train_seed(cfg, args.seed, n)
    # (a batched domain randomisation's draws come from the run's first env seed)
    venv = _vec_env(run, n, (), randomize=True, draw_seed=first)
    venv.seed(first)
    venv = VecNormalize(venv, **run["normalize"])
    # evaluation on the held-out validation seeds (agents.evaluation), reset to the same
    # seeds every time, observations normalised with the training statistics (synchronised)
    eval_env = make_eval_env(run, n_eval)
    callback = (eval_callback or FixedSeedEval)(
        eval_env,
        first_seed=seeds[0],
        force_desired_n=cfg.task.force_desired_n,
        dt_s=cfg.task.dt_s,
        n_eval_episodes=n_eval,
        eval_freq=run["eval_freq"],
        log_path=str(out),
        deterministic=True,
        verbose=0,
        **callback_kwargs,
    )
    kwargs = dict(hp)
    policy = kwargs.pop("policy")
    if "action_noise_std" in run:
        dim = venv.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(
            np.zeros(dim), run["action_noise_std"] * np.ones(dim)
        )
    try:
        model = _algo_class(run["algo"])(
            policy, venv, seed=args.seed, device="cpu", verbose=0, **kwargs
        )
    except (TypeError, ValueError, KeyError, AssertionError) as exc:
        # SB3 and torch reject bad policy_kwargs, policies, ... with many exception types
        venv.close()
        eval_env.close()
        msg = " ".join(str(exc).split())
        raise ValueError(f"{args.algo} hyperparameters: {type(exc).__name__}: {msg}") from None
    # SB3's constructor seeds the env again, sub-env i with seed + i, which would give
    # training seeds 0-4 of a 256-env agent 252 of the same tissue streams: the run's own
    # streams first, first + 1, ... are set again here, for the first reset of learn()
    model.get_env().seed(first)
    if run["residual"] != "none":
        from agents.residual import zero_actor_output

        zero_actor_output(model)  # a residual agent starts as its reference policy
    elif run.get("actor_output_init") is not None:
        from agents.residual import init_actor_output

        init_actor_output(model, run["actor_output_init"])  # DDPG's small output layer
    return TrainingRun(args, hp, run, digest, seeds, venv, eval_env, callback, model)


def learn_run(r: TrainingRun, command: str | None = None) -> float:
    """Train ``r``'s model for its ``total_timesteps`` and write the run folder's
    ``model.zip``, ``vecnormalize.npz``, ``config.yaml`` and ``logs/``; returns the wall time
    of ``learn`` (s). The folder is created here: it exists only once everything was
    accepted."""
    import stable_baselines3
    import torch
    from stable_baselines3.common.logger import configure

    from softcontact_env.tools.io import write_text_atomic

    args, run, hp, model = r.args, r.run, r.hp, r.model
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # SB3's training log as CSV in the run folder (logs/progress.csv), not in the temp dir
    model.set_logger(configure(str(out / "logs"), ["csv"]))
    t0 = time.perf_counter()
    model.learn(total_timesteps=run["total_timesteps"], callback=r.callback)
    seconds = time.perf_counter() - t0
    model.save(out / "model.zip")
    save_normalization(r.venv, out / "vecnormalize.npz")
    resolved = {"agent": args.algo, "seed": args.seed, "budget": args.budget, **run, **hp}
    meta = {
        "command": command or f"softcontact-train --algo {args.algo} --seed {args.seed}",
        "hyperparams": resolved,
        "versions": {
            "softcontact": _version(),
            "stable_baselines3": stable_baselines3.__version__,
            "torch": str(torch.__version__),
            "numpy": np.__version__,
        },
    }
    write_text_atomic(out / "config.yaml", yaml.safe_dump(meta, sort_keys=False))
    return seconds


def finish_run(r: TrainingRun, seconds: float) -> None:
    """The run's last evaluation and ``train.json`` (written last: a folder without it is an
    interrupted run). ``seconds``: the wall time of ``learn`` (s, :func:`learn_run`)."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import sync_envs_normalization

    from softcontact_env.tools.io import write_text_atomic

    model, eval_env, seeds = r.model, r.eval_env, r.seeds
    n_eval = r.run["n_eval_episodes"]
    # a last evaluation with the final statistics, whatever eval_freq was: plain SB3
    # evaluate_policy on the validation seeds (reproducible from the saved files)
    sync_envs_normalization(r.venv, eval_env)
    eval_env.seed(seeds[0])
    final, _ = evaluate_policy(model, eval_env, n_eval_episodes=n_eval, deterministic=True)
    write_text_atomic(
        Path(r.args.out) / "train.json",
        json.dumps(
            {
                "hyperparams_digest": r.digest,
                "seconds": seconds,
                "timesteps": int(model.num_timesteps),
                "final_eval_return": float(final),
                "eval_seeds": seeds,
                "evaluations": len(r.callback.evaluations_results),
            },
            indent=2,
        ),
    )


def train(args: TrainArgs, command: str | None = None) -> Path:
    """Train one agent; returns its run folder (see the module docstring):
    :func:`build_run`, :func:`learn_run`, :func:`finish_run`."""
    r = build_run(args)
    try:
        seconds = learn_run(r, command)
        finish_run(r, seconds)
    finally:
        r.close()
    return Path(args.out)


#: residual runs on a ``DummyVecEnv`` of :class:`agents.residual.ResidualEnv` (one reference
#: policy and RLS estimator stepped per sub-env) instead of :class:`agents.residual.ResidualVecEnv`:
#: the former path, the same model bit for bit (tests/agents/test_residual_vec_env.py), slower; for
#: that test and for ``python -m agents.residual_timing``
_RESIDUAL_PER_ENV = False


def training_scenario(run: dict):
    """The scenario a run trains and validates on: its ``scenario`` with its
    ``reward_overrides`` (the task's reward weights, :data:`agents.hyperparams.REWARD_FIELDS`)
    applied; a :class:`~softcontact_env.config.ScenarioConfig`. The leaderboard evaluates the
    agent on the shipped scenarios: reward weights change what it learns, not how it is
    scored."""
    from softcontact_env.config import load_scenario

    overrides = {f"task.{k}": v for k, v in (run.get("reward_overrides") or {}).items()}
    return load_scenario(run["scenario"], **overrides)


def _vec_env(run: dict, n: int, info_keys: tuple, randomize: bool = False, draw_seed: int = 0):
    """The SB3 env of a run's settings: the batched reduced backend, or (residual agents) a
    :class:`agents.residual.ResidualVecEnv` over the batched reduced backend, one reference
    policy per sub-env, their RLS estimators stepped as one batch; with ``observe_motion``, a
    :class:`agents.features.VecMotionFeatures` over the batched reduced backend (a residual
    agent that observes its reference: with ``residual_scale``, the same reference acting as
    its base; one that observes another reference's filter: a ``ResidualVecEnv`` over it, the
    filters following the sums that ran); the scheduling features
    (``observe_estimator``: :class:`agents.features.VecSchedulingFeatures`); with
    ``bias_integrator_s``, :class:`agents.integrator.VecBiasIntegrator` on the actions;
    ``VecMonitor``; ``VecFrameStack`` of the last
    ``frame_stack`` observations when it is > 1. With ``randomize`` and a run's
    ``domain_randomization``, a ``DummyVecEnv`` of :class:`agents.randomization.DomainRandomizedEnv`
    (a draw per episode), or with ``domain_randomization_groups`` an
    :class:`agents.vec_env.RandomizedBatchedVecEnv` (a draw per group of rows, from
    ``draw_seed``; with ``observe_motion`` its :class:`agents.features.VecMotionFeatures`
    references are told the nominal scenario); the evaluation env stays nominal. With
    ``reward_overrides``, every env is built on :func:`training_scenario`."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecFrameStack, VecMonitor

    from agents.vec_env import BatchedVecEnv

    if run.get("reward_overrides"):
        # the agent's own reward weights: the scenario with them, for training and validation
        run = {**run, "scenario": training_scenario(run)}
    venv: VecEnv  # the kinds below, then their wrappers
    motion = run.get("observe_motion", "none")
    if run["residual"] != "none" and motion not in ("none", run["residual"]):
        # a residual on one reference (adaptive_rls) that observes another's motion filter:
        # the filters follow the sums the residual wrapper sends (agents.residual)
        from agents.features import VecMotionFeatures
        from agents.residual import ResidualVecEnv

        plain = BatchedVecEnv(
            run["scenario"], num_envs=n, action_mode=run["action_mode"], info_keys=info_keys
        )
        venv = ResidualVecEnv(
            VecMotionFeatures(plain, motion), run["residual"], run["residual_scale"]
        )
    elif run["residual"] != "none" and motion != "none":
        # a residual on the motion reference it observes (hyperparams: the same policy): one
        # reference per row gives both the features and the base action (agents.features)
        from agents.features import VecMotionFeatures

        plain = BatchedVecEnv(
            run["scenario"], num_envs=n, action_mode=run["action_mode"], info_keys=info_keys
        )
        venv = VecMotionFeatures(plain, motion, residual_scale=run["residual_scale"])
    elif run["residual"] != "none":
        from agents.residual import ResidualEnv, ResidualVecEnv
        from softcontact_env.envs import SoftContactEnv

        def make_plain():
            return SoftContactEnv(
                run["scenario"], backend="reduced", action_mode=run["action_mode"]
            )

        def make():
            return ResidualEnv(make_plain(), run["residual"], run["residual_scale"])

        if _RESIDUAL_PER_ENV:  # the former path, kept for the bit-identity test and timing
            venv = DummyVecEnv([make for _ in range(n)])
        else:  # the rows of one batched backend, each with its reference
            plain = BatchedVecEnv(
                run["scenario"], num_envs=n, action_mode=run["action_mode"], info_keys=info_keys
            )
            venv = ResidualVecEnv(plain, run["residual"], run["residual_scale"])
    elif randomize and run["domain_randomization"] and run.get("domain_randomization_groups"):
        from agents.vec_env import RandomizedBatchedVecEnv

        venv = RandomizedBatchedVecEnv(
            run["scenario"],
            n,
            run["action_mode"],
            run["domain_randomization"],
            run["domain_randomization_groups"],
            draw_seed,
            info_keys,
        )
        if motion != "none":
            from agents.features import VecMotionFeatures

            venv = VecMotionFeatures(venv, motion)
    elif randomize and run["domain_randomization"]:
        from agents.randomization import DomainRandomizedEnv

        def make_dr():
            return DomainRandomizedEnv(
                run["scenario"], run["action_mode"], run["domain_randomization"]
            )

        venv = DummyVecEnv([make_dr for _ in range(n)])
    elif motion != "none":
        # one reference policy per row of the batched backend follows the agent's actions,
        # their RLS estimators as one batch (agents.features)
        from agents.features import VecMotionFeatures

        plain = BatchedVecEnv(
            run["scenario"], num_envs=n, action_mode=run["action_mode"], info_keys=info_keys
        )
        venv = VecMotionFeatures(plain, motion)
    else:
        venv = BatchedVecEnv(
            run["scenario"], num_envs=n, action_mode=run["action_mode"], info_keys=info_keys
        )
    if run.get("observe_estimator", "none") != "none":
        from agents.features import VecSchedulingFeatures

        venv = VecSchedulingFeatures(venv, run["observe_estimator"])
    if run.get("bias_integrator_s") is not None:
        # above the features: their filters follow the sums that ran (agents.integrator)
        from agents.integrator import VecBiasIntegrator

        venv = VecBiasIntegrator(venv, run["bias_integrator_s"])
    venv = VecMonitor(venv)
    if run["frame_stack"] > 1:
        venv = VecFrameStack(venv, run["frame_stack"])
    return venv


def make_eval_env(run: dict, n_episodes: int):
    """The evaluation env of a run (``run``: its resolved settings, as in ``config.yaml``):
    one sub-env per episode, ``VecMonitor`` (episode returns of the raw reward), the frame
    stack if any, and a non-training ``VecNormalize`` of the observations only (its
    statistics are set from the training env's or from ``vecnormalize.npz``). Seed it with
    ``train.json``'s first ``eval_seeds`` entry before ``evaluate_policy``."""
    from stable_baselines3.common.vec_env import VecNormalize

    venv = _vec_env(run, n_episodes, ("force_true_ticks",))
    obs_only = _obs_only(run["normalize"])
    return VecNormalize(venv, training=False, norm_reward=False, **obs_only)


def save_normalization(venv, path: Path) -> None:
    """The observation statistics of a ``VecNormalize`` as plain arrays (``.npz``, written
    atomically): what :class:`agents.policy.LearnedPolicy` needs, without a pickle."""
    from softcontact_env.tools.io import atomic_output

    rms = venv.obs_rms
    with atomic_output(path) as tmp:
        np.savez(
            tmp,
            obs_mean=np.asarray(rms.mean, dtype=np.float64),
            obs_var=np.asarray(rms.var, dtype=np.float64),
            obs_count=np.float64(rms.count),
            clip_obs=np.float64(venv.clip_obs),
            epsilon=np.float64(venv.epsilon),
            norm_obs=np.bool_(venv.norm_obs),
        )


def _obs_only(normalize: dict) -> dict:
    """The ``VecNormalize`` arguments of the observations' normalisation (an evaluation env
    normalises as the training env did: its ``epsilon`` too)."""
    return {k: v for k, v in normalize.items() if k in ("norm_obs", "clip_obs", "epsilon")}


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("softcontact")
    except Exception:  # pragma: no cover - running from a source tree without install
        return "unknown"


#: the options of ``--optimize`` only
_OPTIMIZE_FLAGS = ("n_trials", "n_timesteps", "n_startup_trials", "n_evaluations", "study_out")


def _optimize(args: argparse.Namespace, overrides: dict, command: str) -> int:
    """``--optimize``: :func:`agents.optimize.optimize`, its summary line printed; 1 when no
    trial completed."""
    from agents.optimize import OptimizeArgs, optimize

    for flag in ("n_trials", "n_timesteps"):
        if getattr(args, flag) is None:
            raise ValueError(f"--{flag.replace('_', '-')}: required with --optimize")
    if args.out is not None:
        raise ValueError("--out: not used by --optimize (its folder is --study-out)")
    if args.budget != "default":
        raise ValueError(f"--budget={args.budget!r}: not used by --optimize (--n-timesteps is)")
    oargs = OptimizeArgs(
        args.algo,
        args.n_trials,
        args.n_timesteps,
        n_startup_trials=5 if args.n_startup_trials is None else args.n_startup_trials,
        n_evaluations=10 if args.n_evaluations is None else args.n_evaluations,
        seed=args.seed,
        study_out=Path(args.study_out) if args.study_out else None,
        hyperparams=args.hyperparams,
        overrides=overrides,
    )
    result = optimize(oargs, command)
    print(result.summary)
    return 0 if result.best_yaml is not None else 1


def main(argv: list[str] | None = None) -> int:
    from softcontact_env.tools.helptext import parser_for

    parser = parser_for("softcontact-train", __doc__)
    parser.add_argument("--algo", required=True, help="an agent of the file (sac, ppo, ...)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads (default 1: the fastest for these small MLPs, and what the "
        "leaderboard trains with; a model is bit for bit the same only at the same count)",
    )
    parser.add_argument(
        "--out", default=None, help="run folder (default results/agents/ALGO-seedN)"
    )
    parser.add_argument("--hyperparams", default=None, help="YAML file (default: the shipped one)")
    parser.add_argument(
        "--budget", default="default", help="a block of the file's budgets (default, full)"
    )
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override one key"
    )
    opt = parser.add_argument_group("hyperparameter search (agents.optimize)")
    opt.add_argument(
        "--optimize", action="store_true", help="an Optuna study instead of one training run"
    )
    opt.add_argument("--n-trials", type=int, default=None, help="finished trials of the study")
    opt.add_argument("--n-timesteps", type=int, default=None, help="env steps of each trial")
    opt.add_argument(
        "--n-startup-trials", type=int, default=None, help="random trials before TPE (5)"
    )
    opt.add_argument(
        "--n-evaluations", type=int, default=None, help="evaluations of each trial (10)"
    )
    opt.add_argument(
        "--study-out", default=None, help="study folder (default results/optimize/ALGO)"
    )
    args = parser.parse_args(argv)
    import torch

    # the command's process trains one small MLP: one thread is fastest (train() itself leaves
    # the caller's thread settings alone)
    if args.threads < 1:
        print(f"softcontact-train: --threads={args.threads}: must be >= 1", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    try:
        if args.seed < 0:
            raise ValueError(f"--seed={args.seed}: must be >= 0")
        overrides = _parse_set(args.set)
        command = shell_join(["softcontact-train", *(argv if argv is not None else sys.argv[1:])])
        if args.optimize:
            return _optimize(args, overrides, command)
        for flag in _OPTIMIZE_FLAGS:
            if getattr(args, flag) is not None:
                raise ValueError(f"--{flag.replace('_', '-')}: only with --optimize")
        out = Path(args.out or f"results/agents/{args.algo}-seed{args.seed}")
        targs = TrainArgs(args.algo, args.seed, out, args.hyperparams, overrides, args.budget)
        run = train(targs, command)
    except (ValueError, FileNotFoundError) as exc:
        print(f"softcontact-train: {exc}", file=sys.stderr)
        return 2
    info = json.loads((run / "train.json").read_text())
    print(
        f"trained {args.algo} seed {args.seed}: {info['timesteps']} steps in "
        f"{info['seconds']:.0f} s, final eval return {info['final_eval_return']:.2f} -> {run}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
