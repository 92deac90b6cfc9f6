"""What a trained agent's Gaussian does on the test episodes, before the env clips it.

``python -m agents.action_stats --policy RUN_DIR [--scenario random_tissue] [--backend
reduced] [--seeds 3]`` plays a ``softcontact-train`` run folder on the scenario's evaluation
seeds (a procedural scenario's held-out test seeds, as ``softcontact-eval``) twice, and prints
one JSON line each:

* ``deterministic``: the policy as the leaderboard runs it (the Gaussian's mean, clipped to
  [-1, 1]); per action coordinate the mean and standard deviation over the steps of the raw
  mean, the fraction of steps whose raw mean lies outside [-1, 1], the mean of the policy's
  standard deviation, and ``clip_shift``: the mean over the steps of ``E[clip(a)] -
  clip(mu)``, ``a ~ N(mu, sigma^2)`` (closed form), what clipping the exploration samples
  moves the action the agent trains on away from the one it is evaluated with; with the
  episodes' mean ``rmse_n`` and ``mean_error_n`` (N);
* ``stochastic``: the same episodes with actions sampled from the Gaussian (torch seeded 0)
  and clipped, as in training; its ``rmse_n`` and ``mean_error_n``.

For agents with a Gaussian policy (PPO, A2C; not SAC's squashed one, not the recurrent
policies).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

__all__ = ["action_stats", "main"]


def _clipped_mean(mu: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """``E[clip(a, -1, 1)]`` for ``a ~ N(mu, sigma^2)``."""
    from scipy.stats import norm

    a, b = (-1.0 - mu) / sigma, (1.0 - mu) / sigma
    # -1 P(a < -1) + 1 P(a > 1) + E[a; -1 <= a <= 1]
    inside = mu * (norm.cdf(b) - norm.cdf(a)) + sigma * (norm.pdf(a) - norm.pdf(b))
    return -norm.cdf(a) + norm.sf(b) + inside


def first_evaluation_seed(cfg) -> int:
    """The first of the leaderboard's evaluation seeds on scenario ``cfg``: a procedural
    scenario's first held-out test seed, else 0 (``leaderboard.suite.episode_seeds``; that
    layer is above this one)."""
    rt = cfg.random_tissue
    return 0 if rt is None else rt.test_seeds[0]


def action_stats(
    run_dir: str, scenario: str = "random_tissue", backend: str = "reduced", seeds: int = 3
) -> dict:
    """The two passes of the module docstring, as ``{"deterministic": ..., "stochastic": ...}``."""
    import torch

    import agents.policy as policy_module
    from softcontact_env.config import load_scenario
    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.rollout import rollout

    if seeds < 1:
        raise ValueError(f"seeds={seeds}: must be >= 1")
    mode = policy_module.LearnedPolicy.action_mode_of(run_dir)
    first = first_evaluation_seed(load_scenario(scenario))
    seed_list = list(range(first, first + seeds))
    means: list[np.ndarray] = []
    stds: list[np.ndarray] = []
    plain = policy_module.predict_rows

    def recorded(model, x):
        dist = model.policy.get_distribution(torch.as_tensor(np.asarray(x, dtype=np.float32)))
        if not hasattr(dist, "distribution") or not hasattr(dist.distribution, "stddev"):
            raise ValueError(f"{run_dir}: not a Gaussian policy")
        means.append(dist.distribution.mean.detach().numpy().copy())
        stds.append(dist.distribution.stddev.detach().numpy().copy())
        return plain(model, x)

    def sampled(model, x):
        dist = model.policy.get_distribution(torch.as_tensor(np.asarray(x, dtype=np.float32)))
        return np.clip(dist.sample().detach().numpy(), -1.0, 1.0).astype(np.float32)

    out = {}
    for name, predict in (("deterministic", recorded), ("stochastic", sampled)):
        torch.manual_seed(0)
        rmse, bias = [], []
        policy_module.predict_rows = predict
        try:
            with torch.no_grad():
                for seed in seed_list:
                    env = SoftContactEnv(scenario, backend=backend, action_mode=mode)
                    result = rollout(env, policy_module.LearnedPolicy(env, run_dir), seed=seed)
                    env.close()
                    rmse.append(result.metrics["rmse_n"])
                    bias.append(result.metrics["mean_error_n"])
        finally:
            policy_module.predict_rows = plain
        row: dict = {"pass": name, "rmse_n": float(np.mean(rmse))}
        row["mean_error_n"] = float(np.mean(bias))
        if name == "deterministic":
            mu, sigma = np.concatenate(means), np.concatenate(stds)
            mu, sigma = mu.astype(np.float64), sigma.astype(np.float64)
            shift = _clipped_mean(mu, sigma) - np.clip(mu, -1.0, 1.0)
            for key, values in (
                ("raw_mean", mu.mean(axis=0)),
                ("raw_mean_std", mu.std(axis=0)),
                ("outside_bounds", (np.abs(mu) > 1.0).mean(axis=0)),
                ("policy_std", sigma.mean(axis=0)),
                ("clip_shift", shift.mean(axis=0)),
            ):
                row[key] = [float(f"{v:.4g}") for v in values]
        out[name] = row
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.action_stats", description=__doc__)
    parser.add_argument("--policy", required=True, help="a softcontact-train run folder")
    parser.add_argument("--scenario", default="random_tissue")
    parser.add_argument("--backend", default="reduced", choices=["reduced", "pybullet"])
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args(argv)
    try:
        rows = action_stats(args.policy, args.scenario, args.backend, args.seeds)
    except (ValueError, FileNotFoundError) as exc:
        print(f"python -m agents.action_stats: {exc}", file=sys.stderr)
        return 2
    for row in rows.values():
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
