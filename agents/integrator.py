"""A second force-error integrator on a learned feed-forward: ``bias_integrator_s``.

The env's controller is the paper's PI admittance law in incremental form (one 1 kHz tick,
``C = 1 / (c K_hat)``)::

    dz_k = v_ff dt - C K_P (e_k - e_{k-1}) - C K_I e_k dt,     e_k = F_d - F_k

Its reference integrates the feed-forward velocity, so the loop has one integrator between
``v_ff`` and the force: a feed-forward whose mean is not exactly zero is a ramp it follows
with a constant force error. With constant gains and a stationary tool, summing the law over a
window gives ``mean(e) = mean(v_ff) / (C K_I)`` (the P term telescopes): a mean of 1 % of the
feed-forward range (0.2 mm/s) is a 0.1-0.5 N error on 1 000-5 000 N/m. That is where the learned
agents' negative mean error comes from (docs/agents.md, "Where the bias comes from"): a
learned feed-forward's mean is never exactly zero, and gain modulations correlated with the
error add their own offset.

:class:`BiasIntegrator` adds the classical remedy, a second integrator (a type-2 loop),
to the agent's feed-forward action, scaled by the gains the agent selected::

    v_c,n = -(C_n K_I,n / tau_b) * I_n,      I_n = int_{t_c}^{t_n} (F_d - F_f) dt

with ``t_c`` the first contact (the first observation with a positive low-passed force),
``I_n`` the env's own ``force_error_integral`` observation less its value at ``t_c`` (N s),
``C_n K_I,n = K_I / (c K_hat)`` of the action (m / (N s)) and ``tau_b`` the time constant of
the mean error's decay (s): in the window sum above, ``d v_c / dt = -(C K_I / tau_b) e`` drives
``mean(e)`` to 0 with time constant ``tau_b`` whatever the tissue. The quasi-static
argument needs ``tau_b`` above the inner loop's own time constant ``1 / (K_I C K)`` (0.4 s at
the nominal gains and ``C K = 1``): the two integrators in series are a second-order loop of
damping ``sqrt(tau_b K_I C K) / 2``, 0.79 at 1 s. The action sent is
``clip(a_3 + v_c / v_max, -1, 1)``, ``v_max`` the feed-forward range (``ff_velocity_limit``).
The agent observes the sum that ran (its ``last_action``), and with ``observe_motion`` the
motion filter follows it.

The same numbers, in plain floats per row, run in training (:class:`VecBiasIntegrator`) and
in evaluation (:class:`agents.policy.LearnedPolicy`), so an agent's actions are the same bit
for bit (``tests/agents/test_integrator.py``).

``python -m agents.integrator --policy RUN_DIR [--scenario random_tissue] [--backend reduced]
[--seeds 3] [--tau-b none 1 ...]`` checks the steady state on a trained ``gains_ff`` agent:
for each ``--tau-b`` (``none``: without the integrator; ``run``: as the run folder says; a
number: with that ``tau_b``, s, whatever the run was trained with) it plays the scenario's
evaluation seeds (a procedural scenario's held-out test seeds, as ``softcontact-eval``) and
prints one JSON line: the episodes' mean ``rmse_n`` and ``mean_error_n`` (N), the mean sent
feed-forward action ``ff_action`` over the scored decisions (from first contact + 1 s),
``predicted_mean_error_n``, ``-mean(v_ff) / mean(C K_I)`` over the same decisions (N), and
the episodes' mean ``return`` with each of its terms (``reward_tracking``,
``reward_overshoot``, ``reward_action_rate``, ``reward_unsafe``): what the agent was trained
to maximise, beside what the leaderboard scores.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

__all__ = ["BiasIntegrator", "VecBiasIntegrator", "steady_state", "main"]


class BiasIntegrator:
    """The second integrator of ``n`` rows (see the module docstring).

    Parameters
    ----------
    scenario : ScenarioConfig
        The env's scenario: its ``stiffness_scale`` ``c``, the action ranges and
        ``ff_velocity_limit`` (the env must act in ``action_mode="gains_ff"``).
    obs_layout : dict of slice
        The env's observation layout (``force_filtered``, ``force_error_integral``).
    tau_s : float
        ``tau_b``, the time constant of the mean force error's decay, s (> 0).
    n : int
        Rows.
    """

    def __init__(self, scenario, obs_layout: dict, tau_s: float, n: int = 1):
        from softcontact_env.task import ActionMapper

        if not (isinstance(tau_s, (int, float)) and math.isfinite(tau_s) and tau_s > 0):
            raise ValueError(f"bias_integrator_s={tau_s!r}: must be a finite number > 0 (s)")
        t = scenario.task
        self.tau_s = float(tau_s)
        self._force = obs_layout["force_filtered"].start
        self._integral = obs_layout["force_error_integral"].start
        self._mapper = ActionMapper(scenario, "gains_ff")
        self._c = scenario.stiffness_scale
        self._v_max = t.ff_velocity_limit_m_s
        #: each row's integral at its first contact (N s; nan before it)
        self.start = np.full(n, np.nan)

    def reset(self, i: int) -> None:
        """Row ``i`` starts a new episode: no contact yet."""
        self.start[i] = np.nan

    def correct(self, i: int, obs: np.ndarray, action: np.ndarray) -> np.ndarray:
        """Row ``i``'s action to send (float64, shape (4,)) for the ``action`` (4,) its agent
        chose on the observation ``obs``, clipped to [-1, 1]; starts the row's integral at its
        first contact."""
        a = [min(max(float(x), -1.0), 1.0) for x in np.asarray(action).reshape(-1)]
        if len(a) != 4:
            raise ValueError(f"action.shape={np.shape(action)}: the integrator needs (4,)")
        # the observation as the batched env gives it (float32), whatever env it came from
        integral = float(np.float32(obs[self._integral]))
        if math.isnan(self.start[i]) and float(np.float32(obs[self._force])) > 0.0:
            self.start[i] = integral
        if not math.isnan(self.start[i]):
            # the gains the env applies for a (plain floats, the same in every caller)
            k_hat, _, ki, _ = self._mapper.to_params_one(a)
            # C K_I = K_I / (c K_hat), m / (N s)
            cki = ki / (self._c * k_hat)
            # v_c = -(C K_I / tau_b) int_{t_c} e dt, m/s
            v_c = -cki / self.tau_s * (integral - float(self.start[i]))
            a[3] = min(max(a[3] + v_c / self._v_max, -1.0), 1.0)
        return np.array(a)


class VecBiasIntegrator(VecEnvWrapper):
    """:class:`BiasIntegrator` on every sub-env of a softcontact vector env
    (``action_mode="gains_ff"``): the actions the agent chose, on the observations it saw,
    become the sums sent. Put it above the feature wrappers (their filters follow the sums)
    and below ``VecNormalize`` (it reads the raw observation).

    Parameters
    ----------
    venv : VecEnv
        The env, with ``obs_layout`` and ``scenario`` attributes (a ``BatchedVecEnv`` under
        its feature wrappers, a ``DummyVecEnv`` of ``SoftContactEnv``).
    tau_s : float
        ``bias_integrator_s``, s.
    """

    def __init__(self, venv, tau_s: float):
        shape = venv.action_space.shape
        if shape != (4,):
            raise ValueError(
                f"bias_integrator_s={tau_s!r}: needs action_mode='gains_ff' "
                f"(the action has shape {shape})"
            )
        layout = venv.get_attr("obs_layout", [0])[0]
        scenario = venv.get_attr("scenario", [0])[0]
        self.integrator = BiasIntegrator(scenario, layout, tau_s, venv.num_envs)
        self._obs: np.ndarray | None = None
        super().__init__(venv)

    def reset(self) -> np.ndarray:
        obs = np.asarray(self.venv.reset())  # a softcontact env's observation is one array
        for i in range(self.num_envs):
            self.integrator.reset(i)
        self._obs = obs
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            from gymnasium.error import ResetNeeded

            raise ResetNeeded("VecBiasIntegrator: step before reset")
        sent = np.stack(
            [self.integrator.correct(i, self._obs[i], a) for i, a in enumerate(actions)]
        )
        self.venv.step_async(sent.astype(np.float32))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            self.integrator.reset(int(i))  # obs[i] is the next episode's first
        self._obs = np.asarray(obs)
        return obs, rewards, dones, infos


def steady_state(
    run_dir: str,
    scenario: str = "random_tissue",
    backend: str = "reduced",
    seeds: int = 3,
    tau_b: float | str | None = "run",
) -> dict:
    """One row of the module's command line (its docstring): ``tau_b`` None (without the
    integrator), ``"run"`` (as trained) or a time constant (s)."""
    from agents.action_stats import first_evaluation_seed
    from agents.policy import LearnedPolicy
    from softcontact_env.config import load_scenario
    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.rollout import rollout
    from softcontact_env.task import REWARD_SETTLE_S, ActionMapper

    if seeds < 1:
        raise ValueError(f"seeds={seeds}: must be >= 1")
    if LearnedPolicy.action_mode_of(run_dir) != "gains_ff":
        raise ValueError(f"policy={run_dir!r}: not a gains_ff agent (no feed-forward)")
    cfg = load_scenario(scenario)
    mapper = ActionMapper(cfg, "gains_ff")
    first = first_evaluation_seed(cfg)
    rmse, bias, ff, predicted = [], [], [], []
    names = ("reward_tracking", "reward_overshoot", "reward_action_rate", "reward_unsafe")
    terms = dict.fromkeys(names, 0.0)

    def add_terms(action, obs, reward, info) -> None:
        for k in names:
            terms[k] += float(info[k]) / seeds

    for seed in range(first, first + seeds):
        env = SoftContactEnv(cfg, backend=backend, action_mode="gains_ff")
        policy = LearnedPolicy(env, run_dir)
        if tau_b is None:
            policy._integrator = None
        elif tau_b != "run":
            layout = env.obs_layout
            policy._integrator = BiasIntegrator(cfg, layout, float(tau_b))
        result = rollout(env, policy, seed=seed, trace=True, after_step=add_terms)
        env.close()
        rmse.append(result.metrics["rmse_n"])
        bias.append(result.metrics["mean_error_n"])
        trace = result.trace
        if trace is None:  # rollout(..., trace=True) always keeps one
            raise RuntimeError("agents.integrator: the rollout kept no trace")
        a = np.clip(np.asarray(trace["action"], dtype=float), -1.0, 1.0)
        k_hat, _, ki, vff = mapper.to_params(a)
        force = result.force_n
        ticks = result.force_start_s + result.dt_s * np.arange(1, len(force) + 1)
        t_c = ticks[np.argmax(force > 0)] if np.any(force > 0) else np.inf
        # the decisions whose ticks are scored: from first contact + the settle window
        w = trace["time_s"] - cfg.task.dt_s * cfg.task.decision_ticks >= t_c + REWARD_SETTLE_S
        if not np.any(w):
            continue
        # sum of the law over the window, constant z: mean(v_ff) = mean(C K_I e)
        cki = ki[w] / (cfg.stiffness_scale * k_hat[w])
        ff.append(float(a[w, 3].mean()))
        predicted.append(float(-vff[w].mean() / cki.mean()))
    label = "none" if tau_b is None else tau_b
    return {
        "tau_b": label,
        "rmse_n": float(np.mean(rmse)),
        "mean_error_n": float(np.mean(bias)),
        "ff_action": float(np.mean(ff)) if ff else float("nan"),
        "predicted_mean_error_n": float(np.mean(predicted)) if predicted else float("nan"),
        "return": sum(terms.values()),
        **terms,
    }


def _tau(text: str) -> float | str | None:
    if text in ("none", "run"):
        return None if text == "none" else "run"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: must be none, run or a number") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be > 0 (s)")
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.integrator", description=__doc__)
    parser.add_argument("--policy", required=True, help="a softcontact-train run folder")
    parser.add_argument("--scenario", default="random_tissue")
    parser.add_argument("--backend", default="reduced", choices=["reduced", "pybullet"])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--tau-b", type=_tau, nargs="+", default=["run"], metavar="TAU")
    args = parser.parse_args(argv)
    try:
        for tau_b in args.tau_b:
            row = steady_state(args.policy, args.scenario, args.backend, args.seeds, tau_b)
            print(json.dumps(row), flush=True)
    except (ValueError, FileNotFoundError) as exc:
        print(f"python -m agents.integrator: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
