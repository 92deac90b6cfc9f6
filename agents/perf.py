"""Training throughput: ``python -m softcontact_env.perf train [--quick]`` (a perf plugin).

:mod:`softcontact_env.tools.perf` may not import :mod:`agents` (the layers,
``tests/test_layers.py``), so this figure reaches it through the entry-point group
``softcontact_env.perf`` of ``pyproject.toml`` (``train = "agents.perf:bench_train"``).

What it measures, one JSON line per figure (:func:`softcontact_env.tools.perf.emit`):

* ``train_ppo_env_steps_per_s`` (env-steps/s, ``N`` = n_envs = 64, 256, 1 024; ``--quick``:
  64 only): SB3 PPO with the shipped ``ppo`` block's settings but ``n_envs = N`` (so one
  rollout is ``N * n_steps`` env steps), on the env ``softcontact-train`` builds
  (:class:`agents.vec_env.BatchedVecEnv` in ``VecMonitor`` and ``VecNormalize``),
  ``model.learn`` timed over whole rollouts: rollout collection (policy forward,
  the wrappers, the env) and the update (``n_epochs`` x minibatches), no evaluation.
  ``update_share`` is the fraction of that time in ``PPO.train``;
* ``train_bare_env_steps_per_s`` (same ``N``): the bare :class:`BatchedVecEnv` stepped
  with uniform random actions over the same steps from the same episode position, right
  after the training figure (figures of one run compare);
* ``train_ppo_over_bare`` (x): their ratio, training / bare; the target of issue 25 is
  ``>= 0.25`` (the learner costing at most 3x the env);
* ``train_sac_*``: the same for SAC at its shipped ``n_envs`` (16), timed after its
  ``learning_starts`` (the gradient steps running);
* ``train_motion_features_env_steps_per_s`` (N = 16, the off-policy agents' n_envs):
  ``observe_motion``'s env (:class:`agents.features.VecMotionFeatures`, one ``predictive_ff``
  per sub-env) on the rows of the batched backend with the references' RLS estimators as one
  batch (what ``softcontact-train`` builds), beside ``..._per_env_env_steps_per_s``, the
  former form (a ``DummyVecEnv`` of single envs, each reference its own estimator), zero
  actions (the tool in contact: the motion filter runs), the same steps in one run, and
  ``train_motion_features_speedup`` (x), their ratio;
* ``train_dr_groups_env_steps_per_s`` (N = 256): the batched domain randomisation's env
  (:class:`agents.vec_env.RandomizedBatchedVecEnv`, ``ppo_ffs_dr``'s ranges and 16 groups)
  beside ``train_dr_plain_env_steps_per_s``, one :class:`BatchedVecEnv` of the same N, the
  same uniform random actions, one after the other, and ``train_dr_groups_over_plain`` (x),
  their ratio (the cost of the groups' separate steps).

Full mode times enough steps to include one episode end of every environment (all N
reset in the same step, as in training: 450 steps of 20 ms for the shipped scenario), after
a warm-up of one rollout (PPO) or ``learning_starts`` plus 2 vector steps (SAC) that is not
timed; ``--quick`` times one rollout (PPO) or 8 vector steps (SAC), without an episode end.
torch runs on one thread (as ``softcontact-train`` sets it; restored afterwards) and BLAS
on one thread (perf's ``threadpool_limits``). ``--seconds`` and the repeats do not apply:
the unit of this figure is whole rollouts.
"""

from __future__ import annotations

import math
import time

import numpy as np

from softcontact_env.tools.perf import emit

__all__ = ["bench_train", "PPO_N_ENVS"]

#: the n_envs of the PPO figures (``quick``: the first)
PPO_N_ENVS = (64, 256, 1024)


def bench_train(
    seconds: float = 1.0,
    scenario: str | None = None,
    repeats: int = 1,
    quick: bool = False,
    hyperparams: str | None = None,
    n_envs: tuple[int, ...] | None = None,
) -> list[dict]:
    """Training env-steps/s beside the bare vector env's, and their ratio (module docstring).

    Parameters
    ----------
    seconds, repeats : float, int
        perf's arguments, unused: the figure times whole rollouts.
    scenario : str or None
        The scenario (None: the ``ppo`` / ``sac`` blocks' own, ``random_tissue``).
    quick : bool
        PPO at the first ``n_envs`` only, one rollout; SAC over 8 vector steps.
    hyperparams : path or None
        The hyperparameter file (None: the shipped one).
    n_envs : tuple of int or None
        The PPO figures' n_envs (None: :data:`PPO_N_ENVS`).

    Returns
    -------
    list of dict
        The rows printed.

    Raises
    ------
    ValueError
        On ``n_envs`` that are not positive integers.
    """
    import torch

    sizes = tuple(n_envs or PPO_N_ENVS)
    if not sizes or any(not isinstance(n, int) or n < 1 for n in sizes):
        raise ValueError(f"n_envs={n_envs!r}: must be positive integers")
    if quick:
        sizes = sizes[:1]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    rows: list[dict] = []
    try:
        for n in sizes:
            rows += _bench_algo("ppo", n, scenario, quick, hyperparams)
        rows += _bench_algo("sac", None, scenario, quick, hyperparams)
        rows += _bench_motion_features(16, scenario or "random_tissue", quick)
        rows += _bench_dr_groups(256, 16, scenario or "random_tissue", quick, hyperparams)
    finally:
        torch.set_num_threads(threads)
    return rows


def _bench_algo(
    algo: str, n: int | None, scenario: str | None, quick: bool, hyperparams: str | None
) -> list[dict]:
    """Train ``algo`` (``n`` envs, None: its block's) over whole rollouts, then the bare env
    over the same steps; the three rows."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.algos import _algo_class
    from agents.hyperparams import RUN_KEYS, load_hyperparams
    from agents.train import _train_seed, _vec_env
    from softcontact_env.config import load_scenario

    overrides: dict = {} if n is None else {"n_envs": n}
    if scenario is not None:
        overrides["scenario"] = scenario
    hp = load_hyperparams(algo, hyperparams, overrides)
    run = {k: hp.pop(k) for k in RUN_KEYS if k in hp}
    n = run["n_envs"]
    cfg = load_scenario(run["scenario"])
    episode = cfg.task.max_episode_steps
    if algo == "ppo":
        # one rollout of warm-up, then whole rollouts: one (quick) or enough to cover an
        # episode end of every env (which resets all of them in one step)
        per = hp["n_steps"]
        warm = per
        timed = per if quick else per * math.ceil(episode / per)
    else:
        warm = -(-hp.get("learning_starts", 0) // n) + 2
        timed = 8 if quick else episode
    first_seed = _train_seed(cfg, 0, n)
    venv = VecNormalize(_vec_env(run, n, (), randomize=True), **run["normalize"])
    kwargs = dict(hp)
    policy = kwargs.pop("policy")
    model = _algo_class(run["algo"])(policy, venv, seed=0, device="cpu", verbose=0, **kwargs)
    venv.seed(first_seed)  # the model's constructor seeded it with 0, 1, ... (agents.train)
    update = [0.0]
    if hasattr(model, "train"):
        learner_train = model.train

        def timed_train(*args, **kw):
            t0 = time.perf_counter()
            learner_train(*args, **kw)
            update[0] += time.perf_counter() - t0

        model.train = timed_train
    model.learn(total_timesteps=warm * n)
    update[0] = 0.0
    t0 = time.perf_counter()
    model.learn(total_timesteps=timed * n, reset_num_timesteps=False)
    train_s = time.perf_counter() - t0
    steps = model.num_timesteps - warm * n
    venv.close()
    bare_s = _bare_seconds(run, n, first_seed, warm, timed)
    train_rate, bare_rate = steps / train_s, timed * n / bare_s
    extra = {"steps": int(steps), "episode_end": warm < episode <= warm + timed}
    name = f"train_{algo}"
    # the target is PPO's (on-policy, one update per rollout); SAC's 4 gradient
    # steps per vector step cannot reach it and are printed for reference
    target = {"target": ">= 0.25"} if algo == "ppo" else {}
    return [
        emit(
            f"{name}_env_steps_per_s",
            train_rate,
            "env-steps/s",
            n,
            update_share=round(update[0] / train_s, 3),
            **extra,
        ),
        emit("train_bare_env_steps_per_s", bare_rate, "env-steps/s", n, **extra),
        emit(f"{name}_over_bare", train_rate / bare_rate, "x", n, **target),
    ]


def _bare_seconds(run: dict, n: int, first_seed: int, warm: int, timed: int) -> float:
    """Seconds of ``timed`` steps of the bare :class:`BatchedVecEnv` (uniform random
    actions, drawn before), after ``warm`` untimed steps from a reset."""
    from agents.vec_env import BatchedVecEnv

    env = BatchedVecEnv(run["scenario"], num_envs=n, action_mode=run["action_mode"])
    env.seed(first_seed)
    env.reset()
    rng = np.random.default_rng(0)
    dim = env.sim.mapper.dim
    for a in rng.uniform(-1.0, 1.0, (warm, n, dim)).astype(np.float32):
        env.step(a)
    actions = rng.uniform(-1.0, 1.0, (timed, n, dim)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    return time.perf_counter() - t0


def _bench_motion_features(n: int, scenario: str, quick: bool) -> list[dict]:
    """``observe_motion``'s env on the batched rows against the former per-env form, the
    same zero actions, one after the other (module docstring)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.features import VecMotionFeatures
    from agents.vec_env import BatchedVecEnv
    from softcontact_env.envs import SoftContactEnv

    warm, timed = (20, 30) if quick else (100, 450)

    def per_env():
        return SoftContactEnv(scenario, backend="reduced", action_mode="gains_ff")

    def seconds(venv) -> float:
        venv.seed(0)
        venv.reset()
        a = np.zeros((n, 4), dtype=np.float32)
        for _ in range(warm):
            venv.step(a)
        t0 = time.perf_counter()
        for _ in range(timed):
            venv.step(a)
        return time.perf_counter() - t0

    rows_s = seconds(VecMotionFeatures(BatchedVecEnv(scenario, n, "gains_ff")))
    single_s = seconds(VecMotionFeatures(DummyVecEnv([per_env] * n), batch_estimators=False))
    steps = n * timed
    return [
        emit("train_motion_features_env_steps_per_s", steps / rows_s, "env-steps/s", n),
        emit("train_motion_features_per_env_env_steps_per_s", steps / single_s, "env-steps/s", n),
        emit("train_motion_features_speedup", single_s / rows_s, "x", n),
    ]


def _bench_dr_groups(
    n: int, groups: int, scenario: str, quick: bool, hyperparams: str | None
) -> list[dict]:
    """The batched domain randomisation's env against one batched backend of the same size,
    the same random actions, one after the other (module docstring)."""
    from agents.hyperparams import load_hyperparams
    from agents.vec_env import BatchedVecEnv, RandomizedBatchedVecEnv

    ranges = load_hyperparams("ppo_ffs_dr", hyperparams)["domain_randomization"]
    warm, timed = (5, 10) if quick else (50, 450)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (warm + timed, n, 4)).astype(np.float32)

    def seconds(venv) -> float:
        venv.seed(0)
        venv.reset()
        for a in actions[:warm]:
            venv.step(a)
        t0 = time.perf_counter()
        for a in actions[warm:]:
            venv.step(a)
        return time.perf_counter() - t0

    plain_s = seconds(BatchedVecEnv(scenario, n, "gains_ff"))
    dr_s = seconds(RandomizedBatchedVecEnv(scenario, n, "gains_ff", ranges, groups, 0))
    steps = n * timed
    return [
        emit("train_dr_groups_env_steps_per_s", steps / dr_s, "env-steps/s", n),
        emit("train_dr_plain_env_steps_per_s", steps / plain_s, "env-steps/s", n),
        emit("train_dr_groups_over_plain", plain_s / dr_s, "x", n),
    ]
