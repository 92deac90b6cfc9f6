"""How good is ``adaptive_rls_ff``'s surface-velocity feed-forward? (``python -m
baselines.ff_diagnostics``)

Runs one episode per setting and prints one JSON line each: the feed-forward velocity it
commanded against the true surface velocity (RMS error, correlation, both m/s), the spread
of the tool-velocity observation it filters, and the episode's force RMSE and ripple (N).
``--velocity-std`` sweeps the filter's assumed tool-velocity noise; ``adaptive_rls`` (no
feed-forward) is run first as the reference.

.. code-block:: console

    python -m baselines.ff_diagnostics --scenario pulsating_membrane --backend reduced
    python -m baselines.ff_diagnostics --velocity-std 2e-4 1e-3 3e-3
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from baselines.policies import make_policy
from softcontact_env.envs import SoftContactEnv
from softcontact_env.metrics import EpisodeMetrics

__all__ = ["diagnose", "main"]


def diagnose(scenario: str, backend: str, seed: int, velocity_std_m_s: float | None = None) -> dict:
    """One episode of ``adaptive_rls_ff`` (``velocity_std_m_s`` given) or of
    ``adaptive_rls`` (None); the feed-forward and tracking statistics after the first 2 s."""
    ff = velocity_std_m_s is not None
    env = SoftContactEnv(scenario, backend=backend, action_mode="gains_ff" if ff else "gains")
    kwargs = {"velocity_std_m_s": velocity_std_m_s} if ff else {}
    policy = make_policy("adaptive_rls_ff" if ff else "adaptive_rls", env, **kwargs)
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    metrics = EpisodeMetrics(env.scenario.task.dt_s)
    vff, surface, tool = [], [], []
    try:
        while True:
            action = policy.act(obs, info)
            obs, reward, term, trunc, info = env.step(action)
            metrics.add(reward, info)
            vff.append(float(action[3]) * env.mapper.ff_limit if ff else 0.0)
            surface.append(float(info["surface_velocity_ticks"][-1]))
            tool.append(float(obs[env.obs_layout["tool_velocity"]][0]))
            if term or trunc:
                break
    finally:
        env.close()
    skip = int(round(2.0 / env.scenario.task.step_dt_s))
    vff, surface, tool = (np.array(x[skip:]) for x in (vff, surface, tool))
    summary = metrics.summary()
    return {
        "policy": policy.name,
        "scenario": scenario,
        "backend": backend,
        "seed": seed,
        "velocity_std_m_s": velocity_std_m_s,
        "vff_error_rms_m_s": float(np.sqrt(np.mean((vff - surface) ** 2))),
        "surface_velocity_rms_m_s": float(np.sqrt(np.mean(surface**2))),
        "vff_surface_corr": float(np.corrcoef(vff, surface)[0, 1]) if ff else float("nan"),
        "tool_velocity_obs_std_m_s": float(np.std(tool)),
        "rmse_n": summary["rmse_n"],
        "ripple_n": summary["ripple_n"],
        "unsafe": summary["unsafe"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.ff_diagnostics", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--scenario", default="pulsating_membrane")
    parser.add_argument("--backend", default="reduced", choices=["reduced", "pybullet"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--velocity-std", type=float, nargs="+", default=[2e-4])
    args = parser.parse_args(argv)
    try:
        if any(v <= 0 for v in args.velocity_std):
            raise ValueError(f"--velocity-std={args.velocity_std}: must be > 0")
        for v in [None, *args.velocity_std]:
            print(json.dumps(diagnose(args.scenario, args.backend, args.seed, v)), flush=True)
    except ValueError as exc:
        print(f"ff_diagnostics: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
