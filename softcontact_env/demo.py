"""A short demonstration: one episode per shipped scenario with the fixed-gain controller.

Run with ``python -m softcontact_env.demo [--backend reduced|pybullet] [--seed N]``.
"""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np

import softcontact_env


def run_episode(env_id: str, backend: str, seed: int) -> dict[str, float]:
    """One episode with constant gains tuned for the scenario's stiffest patch."""
    env = gym.make(env_id, backend=backend)
    obs, _ = env.reset(seed=seed)
    base = env.unwrapped
    scen = base.scenario
    moduli = [scen.tissue.background_youngs_modulus_pa] + [
        p.youngs_modulus_pa for p in scen.tissue.patches
    ]
    # probe stiffness of the stiffest patch, linear law: K = 2 r E / (1 - nu^2)
    k_probe = 2 * scen.probe.radius_m * max(moduli) / (1 - scen.tissue.poisson_ratio**2)
    action = base.mapper.from_params(k_probe)
    errors, total, steps = [], 0.0, 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        steps += 1
        if info["time"] > 2.0:
            errors.append(info["force_true_ticks"] - info["force_desired"])
    env.close()
    err = np.concatenate(errors) if errors else np.array([np.nan])
    return {
        "steps": steps,
        "return": total,
        "rmse_n": float(np.sqrt(np.mean(err**2))),
        "max_force_n": float(np.max(err) + scen.task.force_desired_n),
        "unsafe": bool(info["unsafe"]),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="reduced", choices=["reduced", "pybullet"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(
        f"softcontact {softcontact_env.__version__}: fixed-gain controller, backend={args.backend}"
    )
    print(
        f"{'environment':36s} {'steps':>5s} {'return':>8s} {'RMSE>2s N':>9s} {'max F N':>8s} unsafe"
    )
    for env_id in softcontact_env.ENV_IDS:
        r = run_episode(env_id, args.backend, args.seed)
        print(
            f"{env_id:36s} {r['steps']:5d} {r['return']:8.2f} {r['rmse_n']:9.3f} "
            f"{r['max_force_n']:8.2f} {r['unsafe']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
