"""Why the learned agents do not learn: the initial policy against the trained one, measured.

``python -m agents.diagnose --algo ppo [--budget-steps N] [--seed S]`` trains one agent with
the project's own training code (:func:`agents.train.train`, the shipped hyperparameters, only
``total_timesteps`` replaced by ``--budget-steps``), and measures, on the fixed validation
seeds of :func:`agents.evaluation.validation_seeds`:

* the initial policy (its weights before the first update, captured inside the same run) and
  the trained one, deterministic and stochastic (the exploration policy): each reward term's
  mean per step (``info["reward_<name>"]``), the return, the force RMSE (N, the leaderboard's
  window), unsafe episodes and their causes, episode lengths, the first contact, the action
  statistics per dimension (mean, std, fraction at the bounds ``|a| >= 0.99``) and the
  ``K_hat`` each policy selects against the true probe stiffness in contact;
* what a zero action means: the ``K_hat`` (N/m) and PI multipliers it selects against the
  validation tissues' operating probe stiffness range, and its episodes;
* whether exploration noise alone trips the safety terminations: the untrained stochastic
  policy (and, for off-policy algorithms, the uniform warm-up actions of ``learning_starts``)
  on ``--noise-episodes`` episodes, terminations counted by cause;
* the normalisation: ``VecNormalize``'s running observation mean/var and return variance after
  training, the raw rewards' scale, the share of normalised rewards at ``clip_reward``, the
  unsafe penalty after normalisation, the discount's effective horizon ``1/(1-gamma)`` against
  the episode's steps;
* the value targets at truncation, on the training run's own rollouts: every time-limit end
  must reach SB3 with ``terminal_observation`` and ``TimeLimit.truncated``; for on-policy
  algorithms the rollout buffer's rewards must equal the normalised rewards plus
  ``gamma V(terminal_observation)`` exactly there (checked at every rollout's end), for
  off-policy ones the replay buffer's ``timeouts`` must mark the same transitions.

How: inside :func:`diagnose` the run's algorithm class is a subclass (``agents.train``'s
``_algo_class`` replaced for the call, then restored) that keeps its initial weights and adds
a read-only callback (:class:`_TrainingProbe`); it changes no number of the training. The
results go to ``OUT/diagnosis.json`` and ``OUT/diagnosis.md`` (a Markdown table), beside the
run folder's usual files (``OUT`` default ``results/diagnose/ALGO-seedS``).

Residual agents (their own vector env) are not supported.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import json
import sys
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["DiagnoseSettings", "diagnose", "main", "to_markdown"]

#: the reward's terms (``info["reward_<name>"]``), in the order the task sums them
REWARD_TERMS = ("tracking", "overshoot", "action_rate", "unsafe")
#: the termination causes the backend flags (``info["unsafe_<cause>"]``)
UNSAFE_CAUSES = ("overforce", "contact_loss", "nonfinite")
#: the step info each evaluation rollout records
_INFO_KEYS = (
    "force_true_ticks",
    "stiffness_probe_true",
    "in_contact",
    "unsafe",
    *(f"unsafe_{c}" for c in UNSAFE_CAUSES),
    *(f"reward_{t}" for t in REWARD_TERMS),
)
#: an action component counts as at the bound when ``|a| >= BOUND_FRACTION``
BOUND_FRACTION = 0.99


@dataclass(frozen=True)
class DiagnoseSettings:
    """Settings of one diagnosis.

    Attributes
    ----------
    algo : str
        An agent of the hyperparameter file (``ppo``, ``sac``, ...; not a residual one).
    budget_steps : int or None
        Training env steps (``total_timesteps``); None: the file's budget.
    seed : int
        Training seed (as ``softcontact-train --seed``); also seeds the stochastic rollouts.
    out : Path or None
        Run folder (None: ``results/diagnose/ALGO-seedS``).
    noise_episodes : int
        Episodes of the exploration-noise check, in [1, 100] (the validation seeds).
    hyperparams : str or None
        Hyperparameter YAML file (None: the shipped one).
    overrides : dict
        ``--set`` overrides of single hyperparameters (e.g. ``n_envs``).
    """

    algo: str = "ppo"
    budget_steps: int | None = None
    seed: int = 0
    out: Path | None = None
    noise_episodes: int = 16
    hyperparams: str | None = None
    overrides: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.budget_steps is not None and self.budget_steps < 1:
            raise ValueError(f"budget_steps={self.budget_steps}: must be >= 1")
        if self.seed < 0:
            raise ValueError(f"seed={self.seed}: must be >= 0")
        if not 1 <= self.noise_episodes <= 100:
            raise ValueError(f"noise_episodes={self.noise_episodes}: must lie in [1, 100]")

    @property
    def folder(self) -> Path:
        return Path(self.out or f"results/diagnose/{self.algo}-seed{self.seed}")


# -- capturing the training run ----------------------------------------------------------------
@dataclass
class _Record:
    """What the probe sees of one training run (filled while it trains)."""

    model: Any = None
    initial_state: dict | None = None
    raw_rewards: list = field(default_factory=list)
    norm_rewards: list = field(default_factory=list)
    clip_reward: float = np.inf
    episodes_done: int = 0
    ends_truncated: int = 0
    ends_unsafe: int = 0
    ends_with_terminal_obs: int = 0
    truncated_flag_on_unsafe: int = 0
    unsafe_by_half: list = field(default_factory=lambda: [[0, 0], [0, 0]])  # [unsafe, ends]
    rollouts_checked: int = 0
    bootstrapped: int = 0
    bootstrap_max_abs_error: float = 0.0
    unbootstrapped_max_abs_error: float = 0.0


class _TrainingProbe:
    """Factory of the read-only SB3 callback (a class built on call: SB3 is imported late)."""

    @staticmethod
    def make(record: _Record, total_timesteps: int):
        from stable_baselines3.common.callbacks import BaseCallback

        class Probe(BaseCallback):
            """Reads each step's rewards, dones and infos; for on-policy algorithms checks the
            rollout buffer's rewards at every rollout's end (before the update)."""

            def _on_training_start(self) -> None:
                venv = self.model.get_vec_normalize_env()
                record.clip_reward = float(venv.clip_reward) if venv is not None else np.inf
                self._steps: list[np.ndarray] = []
                self._boot: list[np.ndarray] = []

            def _on_rollout_start(self) -> None:
                self._steps, self._boot = [], []

            def _on_step(self) -> bool:
                import torch as th

                loc = self.locals
                rewards = np.array(loc["rewards"], dtype=np.float64)  # before SB3 bootstraps
                dones, infos = loc["dones"], loc["infos"]
                venv = self.model.get_vec_normalize_env()
                raw = venv.get_original_reward() if venv is not None else rewards
                record.raw_rewards.append(np.asarray(raw, dtype=np.float64))
                record.norm_rewards.append(rewards)
                boot = np.zeros_like(rewards)
                half = int(self.model.num_timesteps > total_timesteps // 2)
                for i in np.flatnonzero(dones):
                    info = infos[i]
                    record.episodes_done += 1
                    trunc = bool(info.get("TimeLimit.truncated", False))
                    unsafe = bool(info.get("unsafe", False))
                    term_obs = info.get("terminal_observation")
                    record.ends_truncated += trunc
                    record.ends_unsafe += unsafe
                    record.ends_with_terminal_obs += term_obs is not None
                    record.truncated_flag_on_unsafe += trunc and unsafe
                    record.unsafe_by_half[half][0] += unsafe
                    record.unsafe_by_half[half][1] += 1
                    if trunc and term_obs is not None and hasattr(self.model, "rollout_buffer"):
                        policy = self.model.policy
                        with th.no_grad():
                            v = policy.predict_values(policy.obs_to_tensor(term_obs)[0])[0]
                        boot[i] = self.model.gamma * float(v.item())
                self._steps.append(rewards)
                self._boot.append(boot)
                return True

            def _on_rollout_end(self) -> None:
                buf = getattr(self.model, "rollout_buffer", None)
                if buf is None or not self._steps:
                    return
                got = np.asarray(buf.rewards[: len(self._steps)], dtype=np.float64)
                plain = np.stack(self._steps)
                boot = np.stack(self._boot)
                mask = boot != 0.0
                err = np.abs(got - (plain + boot))
                record.rollouts_checked += 1
                record.bootstrapped += int(mask.sum())
                if mask.any():
                    record.bootstrap_max_abs_error = max(
                        record.bootstrap_max_abs_error, float(err[mask].max())
                    )
                if (~mask).any():
                    record.unbootstrapped_max_abs_error = max(
                        record.unbootstrapped_max_abs_error, float(err[~mask].max())
                    )

        return Probe()


def _probe_class(cls, record: _Record, budget: int):
    """``cls`` (an SB3 algorithm) that keeps its weights before the first update and adds
    the read-only probe callback to ``learn``'s."""

    class Probed(cls):
        def learn(self, total_timesteps, callback=None, **kwargs):
            record.model = self
            record.initial_state = copy.deepcopy(self.policy.state_dict())
            probe = _TrainingProbe.make(record, budget)
            callbacks = [c for c in (callback, probe) if c is not None]
            return super().learn(total_timesteps, callback=callbacks, **kwargs)

    Probed.__name__ = Probed.__qualname__ = cls.__name__
    return Probed


@contextlib.contextmanager
def _probed_training(record: _Record, total_timesteps: int):
    """``agents.train``'s algorithm lookup replaced by :func:`_probe_class` for the block."""
    import agents.train as train_module

    original = train_module._algo_class
    train_module._algo_class = lambda name: _probe_class(original(name), record, total_timesteps)
    try:
        yield
    finally:
        train_module._algo_class = original


# -- evaluation rollouts -----------------------------------------------------------------------
def _eval_env(run: dict, n: int, obs_rms):
    """The evaluation env of :func:`agents.train.make_eval_env`, recording the reward terms
    and unsafe causes in its infos, observations normalised with ``obs_rms``."""
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.train import _obs_only, _vec_env

    env = VecNormalize(
        _vec_env(run, n, _INFO_KEYS),
        training=False,
        norm_reward=False,
        **_obs_only(run["normalize"]),
    )
    env.obs_rms = copy.deepcopy(obs_rms)
    return env


def _rollout(env, act, first_seed: int) -> dict:
    """One episode per sub-env from seeds ``first_seed + i``; ``act(obs) -> actions`` (the
    actions the env receives, in [-1, 1])."""
    cfg = env.unwrapped.scenario
    t = cfg.task
    n = env.num_envs
    env.seed(first_seed)
    obs = env.reset()
    sim = env.unwrapped.sim
    tissues = list(sim.tissue_configs)
    mapper = sim.mapper
    alive = np.ones(n, bool)
    actions, terms = [], {k: [] for k in REWARD_TERMS}
    ret, length = np.zeros(n), np.zeros(n, int)
    first_contact = np.full(n, -1)
    forces: list[list[np.ndarray]] = [[] for _ in range(n)]
    log_ratio = []  # log(K_hat / K_probe_true) in contact
    gains = []  # (K_hat N/m, K_P / K_hat m/N, K_I / K_hat m/(N s)) per step
    causes: list[str] = [""] * n
    while alive.any():
        a = np.asarray(act(obs), dtype=np.float64).reshape(n, -1)
        obs, reward, dones, infos = env.step(a.astype(np.float32))
        clipped = np.clip(a, -1.0, 1.0)
        k_hat, kp, ki, _ = mapper.to_params(clipped)
        for i in np.flatnonzero(alive):
            info = infos[i]
            actions.append(clipped[i])
            gains.append((k_hat[i], kp[i] / k_hat[i], ki[i] / k_hat[i]))
            for k in REWARD_TERMS:
                terms[k].append(float(info[f"reward_{k}"]))
            ret[i] += float(reward[i])
            length[i] += 1
            forces[i].append(np.asarray(info["force_true_ticks"], dtype=float))
            if info["in_contact"]:
                if first_contact[i] < 0:
                    first_contact[i] = length[i]
                k_true = float(info["stiffness_probe_true"])
                if k_true > 0:
                    log_ratio.append(np.log(k_hat[i] / k_true))
            if dones[i]:
                alive[i] = False
                if info.get("unsafe", False):
                    hit = [c for c in UNSAFE_CAUSES if info[f"unsafe_{c}"]]
                    causes[i] = "+".join(hit) or "unknown"
    from softcontact_env.metrics import force_metrics

    rmse = [
        force_metrics(np.concatenate(f), t.force_desired_n, t.dt_s, 1.0)["rmse_n"] for f in forces
    ]
    acts = np.asarray(actions)
    g = np.asarray(gains)
    k0, kp0, ki0, _ = (float(v[0]) for v in mapper.to_params(np.zeros((1, mapper.dim))))
    return {
        "episodes": n,
        "return_mean": float(ret.mean()),
        "return_per_episode": ret.round(3).tolist(),
        "terms_mean_per_step": {k: float(np.mean(v)) for k, v in terms.items()},
        "rmse_n_mean": _nanmean(rmse),
        "rmse_n_per_episode": [None if not np.isfinite(r) else round(float(r), 4) for r in rmse],
        "unsafe": int(sum(bool(c) for c in causes)),
        "unsafe_causes": dict(Counter(c for c in causes if c)),
        "length_mean": float(length.mean()),
        "length_min": int(length.min()),
        "length_max": int(length.max()),
        "first_contact_step_mean": _nanmean(np.where(first_contact > 0, first_contact, np.nan)),
        "actions": _action_stats(acts),
        "k_hat_over_k_true_median": float(np.exp(np.median(log_ratio))) if log_ratio else None,
        "k_hat_over_k_true_iqr": (
            np.exp(np.percentile(log_ratio, [25, 75])).round(4).tolist() if log_ratio else None
        ),
        # the admittance law's increment is linear in C K_P and C K_I (C = 1/(c K_hat)): their
        # mean over the steps against the zero action's is the loop's effective gain
        "k_hat_geometric_mean_n_per_m": float(np.exp(np.log(g[:, 0]).mean())),
        "k_hat_harmonic_mean_n_per_m": float(1.0 / (1.0 / g[:, 0]).mean()),
        "kp_over_k_hat_vs_zero_action": float(g[:, 1].mean() / (kp0 / k0)),
        "ki_over_k_hat_vs_zero_action": float(g[:, 2].mean() / (ki0 / k0)),
        "_tissues": tissues,
    }


def _nanmean(values) -> float | None:
    v = np.asarray(values, dtype=float)
    return float(np.nanmean(v)) if np.isfinite(v).any() else None


def _action_stats(a: np.ndarray) -> dict:
    """Per action dimension: mean, std and the fraction with ``|a| >= BOUND_FRACTION``."""
    names = ["k_hat", "kp_mult", "ki_mult", "v_ff"][: a.shape[1]]
    return {
        name: {
            "mean": round(float(a[:, j].mean()), 4),
            "std": round(float(a[:, j].std()), 4),
            "frac_at_bounds": round(float((np.abs(a[:, j]) >= BOUND_FRACTION).mean()), 4),
        }
        for j, name in enumerate(names)
    }


def _actor(policy, deterministic: bool, noise_std: float = 0.0, rng=None):
    """``obs -> action`` of an SB3 policy (``policy.predict``: PPO's Gaussian clipped, SAC's
    squashed); ``noise_std``: TD3's Gaussian exploration noise added and clipped."""

    def act(obs):
        a, _ = policy.predict(obs, deterministic=deterministic)
        if noise_std > 0:
            a = np.clip(a + rng.normal(0.0, noise_std, a.shape), -1.0, 1.0)
        return a

    return act


# -- the diagnosis -----------------------------------------------------------------------------
def _zero_action(run: dict, cfg, tissues, zero_rollout: dict) -> dict:
    """The parameters a zero action selects, against the tissues' operating stiffness."""
    from baselines.stability import LoopModel, critically_damped_gains
    from softcontact_env.groundtruth import operating_stiffness
    from softcontact_env.task import ActionMapper

    mapper = ActionMapper(cfg, run["action_mode"])
    k_hat, kp, ki, vff = (float(v[0]) for v in mapper.to_params(np.zeros((1, mapper.dim))))
    t = cfg.task
    ops = [operating_stiffness(cfg, tissue)["stiffness_probe_n_per_m"] for tissue in tissues]
    k_min = [float(np.min(o)) for o in ops]
    k_max = [float(np.max(o)) for o in ops]
    tuned_kp, tuned_ki = critically_damped_gains(LoopModel.from_scenario(cfg), t.kp_nominal)
    return {
        "k_hat_n_per_m": k_hat,
        "kp": kp,
        "ki_per_s": ki,
        "kp_mult": kp / t.kp_nominal,
        "ki_mult": ki / t.ki_nominal,
        "v_ff_m_s": vff,
        "stiffness_range_n_per_m": list(t.stiffness_range_n_per_m),
        "gain_multiplier_range": list(t.gain_multiplier_range),
        "validation_probe_stiffness_min_n_per_m": min(k_min),
        "validation_probe_stiffness_max_n_per_m": max(k_max),
        "episodes_where_zero_k_hat_below_stiffest_patch": int(sum(k > k_hat for k in k_max)),
        "fixed_policy_k_hat_per_episode_n_per_m": [round(k, 1) for k in k_max],
        "reference_tuned_kp_mult": tuned_kp / t.kp_nominal,
        "reference_tuned_ki_mult": tuned_ki / t.ki_nominal,
        "zero_action_episodes": _public(zero_rollout),
    }


def _public(r: dict) -> dict:
    return {k: v for k, v in r.items() if not k.startswith("_")}


def _normalisation(record: _Record, run: dict, hp: dict, cfg) -> dict:
    """``VecNormalize``'s statistics after training and the scale of the rewards."""
    from softcontact_env.task import obs_layout

    venv = record.model.get_vec_normalize_env()
    raw = np.concatenate(record.raw_rewards) if record.raw_rewards else np.zeros(1)
    norm = np.concatenate(record.norm_rewards) if record.norm_rewards else np.zeros(1)
    t = cfg.task
    steps = t.max_episode_steps
    gamma = float(hp.get("gamma", 0.99))
    out: dict[str, Any] = {
        "raw_reward": {
            "mean": float(raw.mean()),
            "std": float(raw.std()),
            "min": float(raw.min()),
            "p01": float(np.percentile(raw, 1)),
            "median": float(np.median(raw)),
            "max": float(raw.max()),
            "steps": int(raw.size),
            "steps_below_minus_1": int((raw < -1.0).sum()),
        },
        "normalised_reward": {
            "mean": float(norm.mean()),
            "std": float(norm.std()),
            "min": float(norm.min()),
            "max": float(norm.max()),
            "clip_reward": record.clip_reward,
            "frac_at_clip": float((np.abs(norm) >= record.clip_reward * (1 - 1e-6)).mean()),
        },
        "gamma": gamma,
        "effective_horizon_steps": 1.0 / (1.0 - gamma) if gamma < 1 else None,
        "episode_steps": steps,
        "step_dt_s": t.step_dt_s,
        "normalize": run["normalize"],
    }
    if venv is None:
        return out
    ret_std = float(np.sqrt(venv.ret_rms.var + venv.epsilon))
    out["return_rms_std"] = ret_std
    out["return_rms_count"] = float(venv.ret_rms.count)
    # the unsafe term, -(w_u + steps left), once normalised and clipped, at a few steps left
    penalties = {}
    for left in (0, 50, 100, 200, steps - 1):
        p = -(t.weight_unsafe + left) / ret_std
        penalties[str(left)] = {"normalised": p, "after_clip": max(p, -record.clip_reward)}
    out["unsafe_penalty_normalised_by_steps_left"] = penalties
    # the worst tracking reward per step (-1) normalised: its discounted sum over the horizon
    out["tracking_minus1_normalised"] = -1.0 / ret_std
    rms = venv.obs_rms
    layout = obs_layout(record.model.action_space.shape[0], t.decision_ticks)
    if run["frame_stack"] == 1:
        obs = {}
        for name, sl in layout.items():
            m, v = rms.mean[sl], rms.var[sl]
            obs[name] = {
                "mean": _fmt(m),
                "std": _fmt(np.sqrt(v)),
                # the std the policy sees: VecNormalize divides by sqrt(var + epsilon)
                "normalised_std": _fmt(np.sqrt(v / (v + venv.epsilon))),
            }
        out["obs_rms"] = obs
    out["obs_rms_count"] = float(rms.count)
    return out


def _fmt(a: np.ndarray):
    a = np.asarray(a, dtype=float)
    if a.size == 1:
        return float(a[0])
    return {"min": float(a.min()), "median": float(np.median(a)), "max": float(a.max())}


def _truncation(record: _Record, cfg) -> dict:
    """Did SB3 see every time-limit end, and did it bootstrap there (see the module doc)?"""
    model = record.model
    out = {
        "episodes_ended": record.episodes_done,
        "ended_truncated": record.ends_truncated,
        "ended_unsafe": record.ends_unsafe,
        "ended_with_terminal_observation": record.ends_with_terminal_obs,
        "truncated_flag_on_unsafe_end": record.truncated_flag_on_unsafe,
        "unsafe_share_first_half": _share(*record.unsafe_by_half[0]),
        "unsafe_share_second_half": _share(*record.unsafe_by_half[1]),
    }
    if hasattr(model, "rollout_buffer"):
        out.update(
            kind="on-policy: rollout buffer rewards == normalised reward + gamma V(terminal obs)",
            rollouts_checked=record.rollouts_checked,
            bootstrapped_entries=record.bootstrapped,
            bootstrap_max_abs_error=record.bootstrap_max_abs_error,
            other_entries_max_abs_error=record.unbootstrapped_max_abs_error,
        )
    if hasattr(model, "replay_buffer"):
        rb = model.replay_buffer
        pos = rb.buffer_size if rb.full else rb.pos
        dones = rb.dones[:pos] > 0.5
        timeouts = getattr(rb, "timeouts", np.zeros_like(rb.dones))[:pos] > 0.5
        out.update(
            kind="off-policy: replay buffer timeouts mark the truncated ends (no bootstrap cut)",
            handle_timeout_termination=bool(rb.handle_timeout_termination),
            buffer_dones=int(dones.sum()),
            buffer_dones_with_timeout=int((dones & timeouts).sum()),
            buffer_full=bool(rb.full),
        )
    return out


def _share(hits: int, total: int) -> float | None:
    return hits / total if total else None


def diagnose(settings: DiagnoseSettings, command: str | None = None) -> dict:
    """Train one agent (:func:`agents.train.train`) and measure it; returns the results
    (also written to ``diagnosis.json`` and ``diagnosis.md`` in the run folder)."""
    import torch

    from agents.evaluation import validation_seeds
    from agents.hyperparams import RUN_KEYS, load_hyperparams
    from agents.train import TrainArgs, train
    from softcontact_env.config import load_scenario
    from softcontact_env.tools.io import write_text_atomic

    overrides = dict(settings.overrides)
    if settings.budget_steps is not None:
        overrides["total_timesteps"] = settings.budget_steps
    hp = load_hyperparams(settings.algo, settings.hyperparams, overrides)
    run = {k: hp.pop(k) for k in RUN_KEYS if k in hp}
    if run["residual"] != "none":
        raise ValueError(f"algo={settings.algo!r}: residual agents are not supported")
    cfg = load_scenario(run["scenario"])
    out = settings.folder
    record = _Record()
    targs = TrainArgs(settings.algo, settings.seed, out, settings.hyperparams, overrides)
    with _probed_training(record, run["total_timesteps"]):
        train(targs, command or "python -m agents.diagnose")
    train_json = json.loads((out / "train.json").read_text())
    model = record.model
    obs_rms = model.get_vec_normalize_env().obs_rms
    seeds = validation_seeds(cfg, run["n_eval_episodes"])
    noise_seeds = validation_seeds(cfg, settings.noise_episodes)
    noise_std = float(run.get("action_noise_std", 0.0))
    torch.manual_seed(settings.seed)
    rng = np.random.default_rng(settings.seed)

    initial = copy.deepcopy(model.policy)
    initial.load_state_dict(record.initial_state)
    initial.set_training_mode(False)
    trained = model.policy
    trained.set_training_mode(False)

    def evaluate(act, n=run["n_eval_episodes"], first=seeds[0]):
        env = _eval_env(run, n, obs_rms)
        return _rollout(env, act, first)

    policies = {
        "initial_deterministic": _actor(initial, True),
        "initial_stochastic": _actor(initial, False, noise_std, rng),
        "trained_deterministic": _actor(trained, True),
        "trained_stochastic": _actor(trained, False, noise_std, rng),
    }
    results = {name: evaluate(act) for name, act in policies.items()}
    dim = model.action_space.shape[0]
    zero = evaluate(lambda obs: np.zeros((obs.shape[0], dim)))
    noise = {
        "episodes": settings.noise_episodes,
        "seeds": [noise_seeds[0], noise_seeds[-1]],
        "initial_deterministic": evaluate(
            _actor(initial, True), settings.noise_episodes, noise_seeds[0]
        ),
        "initial_stochastic": evaluate(
            _actor(initial, False, noise_std, rng), settings.noise_episodes, noise_seeds[0]
        ),
    }
    if hasattr(model, "replay_buffer") and hp.get("learning_starts", 0) > 0:
        noise["uniform_warmup"] = evaluate(
            lambda obs: rng.uniform(-1.0, 1.0, (obs.shape[0], dim)),
            settings.noise_episodes,
            noise_seeds[0],
        )
    for k in [k for k in noise if isinstance(noise[k], dict)]:
        noise[k] = {
            kk: noise[k][kk]
            for kk in ("unsafe", "unsafe_causes", "length_mean", "length_min", "actions")
        }
    report = {
        "exploration_scale": _exploration_scale(model, record),
        "settings": {**asdict(settings), "out": str(out)},
        "command": command,
        "algo": run["algo"],
        "total_timesteps": run["total_timesteps"],
        "n_envs": run["n_envs"],
        "train_seconds": train_json["seconds"],
        "final_eval_return": train_json["final_eval_return"],
        "validation_seeds": [seeds[0], seeds[-1]],
        "policies": {k: _public(v) for k, v in results.items()},
        "zero_action": _zero_action(run, cfg, results["initial_deterministic"]["_tissues"], zero),
        "exploration_noise": noise,
        "normalisation": _normalisation(record, run, hp, cfg),
        "truncation": _truncation(record, cfg),
    }
    write_text_atomic(out / "diagnosis.json", json.dumps(report, indent=2, default=_json))
    write_text_atomic(out / "diagnosis.md", to_markdown(report))
    return report


def _exploration_scale(model, record: _Record) -> dict:
    """PPO's state-independent ``log_std`` before and after training; SAC's entropy
    coefficient after training."""
    out: dict[str, Any] = {}
    if "log_std" in record.initial_state:
        out["log_std_initial"] = record.initial_state["log_std"].tolist()
        out["log_std_trained"] = model.policy.log_std.detach().numpy().round(4).tolist()
    if getattr(model, "log_ent_coef", None) is not None:
        out["ent_coef_trained"] = float(model.log_ent_coef.exp().item())
    elif getattr(model, "ent_coef_tensor", None) is not None:
        out["ent_coef_trained"] = float(model.ent_coef_tensor.item())
    return out


def _json(o):
    if isinstance(o, (np.integer, np.floating, np.bool_)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _g(v, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def to_markdown(report: dict) -> str:
    """The report's main numbers as Markdown tables."""
    lines = [
        f"# Diagnosis: {report['settings']['algo']} seed {report['settings']['seed']}, "
        f"{report['total_timesteps']} steps ({report['train_seconds']:.0f} s)",
        "",
        f"Command: `{report['command']}`; validation seeds {report['validation_seeds']}.",
        "",
        "| policy | return | "
        + " | ".join(f"r_{t}/step" for t in REWARD_TERMS)
        + " | RMSE (N) | unsafe (causes) | length mean [min] | first contact step "
        "| K_hat/K_true median | K_hat harmonic (N/m) | C K_P, C K_I vs zero action |",
        "|---" * (10 + len(REWARD_TERMS)) + "|",
    ]
    rows = dict(report["policies"])
    rows["zero_action"] = report["zero_action"]["zero_action_episodes"]
    for name, r in rows.items():
        causes = ", ".join(f"{k} {v}" for k, v in r["unsafe_causes"].items()) or "-"
        lines.append(
            f"| {name} | {_g(r['return_mean'])} | "
            + " | ".join(_g(r["terms_mean_per_step"][t]) for t in REWARD_TERMS)
            + f" | {_g(r['rmse_n_mean'])} | {r['unsafe']}/{r['episodes']} ({causes}) "
            f"| {r['length_mean']:.0f} [{r['length_min']}] | {_g(r['first_contact_step_mean'])} "
            f"| {_g(r['k_hat_over_k_true_median'])} | {_g(r['k_hat_harmonic_mean_n_per_m'])} "
            f"| {_g(r['kp_over_k_hat_vs_zero_action'], 3)}, "
            f"{_g(r['ki_over_k_hat_vs_zero_action'], 3)} |"
        )
    lines += ["", "Actions (mean / std / fraction at |a| >= 0.99) per dimension:", ""]
    dims = list(next(iter(rows.values()))["actions"])
    lines += ["| policy | " + " | ".join(dims) + " |", "|---" * (1 + len(dims)) + "|"]
    for name, r in rows.items():
        cells = [
            f"{s['mean']:+.3f} / {s['std']:.3f} / {s['frac_at_bounds']:.3f}"
            for s in r["actions"].values()
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    z = report["zero_action"]
    lines += [
        "",
        f"Zero action: K_hat = {z['k_hat_n_per_m']:.1f} N/m, K_P x{z['kp_mult']:.3g}, "
        f"K_I x{z['ki_mult']:.3g} (references' tuned multipliers: K_P x"
        f"{z['reference_tuned_kp_mult']:.3g}, K_I x{z['reference_tuned_ki_mult']:.3g}); "
        f"validation tissues' operating probe stiffness "
        f"{z['validation_probe_stiffness_min_n_per_m']:.0f}-"
        f"{z['validation_probe_stiffness_max_n_per_m']:.0f} N/m; zero's K_hat below the "
        f"stiffest patch in {z['episodes_where_zero_k_hat_below_stiffest_patch']} of "
        f"{len(z['fixed_policy_k_hat_per_episode_n_per_m'])} episodes.",
        "",
        "Exploration noise alone (episodes ending unsafe, by cause):",
        "",
    ]
    noise = report["exploration_noise"]
    for k, v in noise.items():
        if isinstance(v, dict):
            lines.append(
                f"- {k}: {v['unsafe']}/{noise['episodes']} unsafe {v['unsafe_causes'] or ''}, "
                f"length mean {v['length_mean']:.0f} min {v['length_min']}"
            )
    n = report["normalisation"]
    lines += [
        "",
        f"Normalisation: raw reward per step mean {_g(n['raw_reward']['mean'])}, std "
        f"{_g(n['raw_reward']['std'])}, min {_g(n['raw_reward']['min'])}; return RMS std "
        f"{_g(n.get('return_rms_std'))}; normalised reward std "
        f"{_g(n['normalised_reward']['std'])}, {_g(n['normalised_reward']['frac_at_clip'])} of "
        f"steps at clip {n['normalised_reward']['clip_reward']}; gamma {n['gamma']}: horizon "
        f"{_g(n['effective_horizon_steps'])} steps against {n['episode_steps']} per episode.",
        "",
        f"Exploration scale: {report['exploration_scale']}",
        "",
        "Truncation: " + ", ".join(f"{k} {_g(v)}" for k, v in report["truncation"].items()),
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from agents.hyperparams import _parse_set

    parser = argparse.ArgumentParser(
        prog="python -m agents.diagnose", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--algo", default="ppo", help="an agent of the file (ppo, sac, ...)")
    parser.add_argument("--budget-steps", type=int, default=None, help="training env steps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="run folder (results/diagnose/ALGO-seedS)")
    parser.add_argument("--noise-episodes", type=int, default=16)
    parser.add_argument("--hyperparams", default=None, help="YAML file (default: the shipped one)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override one key"
    )
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    command = " ".join(["python -m agents.diagnose", *(argv if argv is not None else sys.argv[1:])])
    try:
        settings = DiagnoseSettings(
            algo=args.algo,
            budget_steps=args.budget_steps,
            seed=args.seed,
            out=Path(args.out) if args.out else None,
            noise_episodes=args.noise_episodes,
            hyperparams=args.hyperparams,
            overrides=_parse_set(args.set),
        )
        report = diagnose(settings, command)
    except (ValueError, FileNotFoundError) as exc:
        print(f"agents.diagnose: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    print(to_markdown(report))
    print(f"-> {settings.folder / 'diagnosis.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
