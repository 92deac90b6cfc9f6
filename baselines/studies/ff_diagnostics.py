"""How good is a feed-forward policy's motion estimate? (``python -m baselines.studies.ff_diagnostics``)

Runs one episode per policy and prints one JSON line each: the feed-forward velocity it
commanded against the true velocity of what it should follow -- the target trajectory
``z*(t) = z_s(t) - d*(s(t))`` (surface motion and the depth change along the path,
:func:`softcontact_env.groundtruth.target_trajectory`) at the time the command reaches the
tool -- and against the surface velocity alone (RMS error, correlation, m/s), with the
episode's force RMSE and ripple (N). ``adaptive_rls`` (no feed-forward) is run first: its
"error" is the target velocity itself, the bar a feed-forward must clear.

.. code-block:: console

    python -m baselines.studies.ff_diagnostics --scenario pulsating_membrane --backend reduced
    python -m baselines.studies.ff_diagnostics --policy adaptive_rls_ff predictive_ff
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from baselines.policies import POLICIES, make_policy, robot_lag_s
from softcontact_env.envs import SoftContactEnv
from softcontact_env.groundtruth import target_trajectory
from softcontact_env.rollout import rollout

__all__ = ["diagnose", "main"]


def diagnose(scenario: str, backend: str, seed: int, policy: str = "adaptive_rls_ff") -> dict:
    """One episode of ``policy``; the feed-forward and tracking statistics after the first 2 s
    of contact (NaN correlations for a policy without feed-forward)."""
    mode = POLICIES[policy].action_mode
    env = SoftContactEnv(scenario, backend=backend, action_mode=mode)
    pol = make_policy(policy, env)
    sim = env.unwrapped.sim
    sc = env.unwrapped.scenario
    h = sc.task.step_dt_s
    # a command issued over the next step reaches the tool T_lat + tau later
    lead = max(sc.control_latency_ticks, 1) * sc.task.dt_s + robot_lag_s(env) + 0.5 * h
    rows = []

    def record(obs, info, action):
        # the command about to be applied, against the target at the time it reaches the tool
        t = float(sim.time_s[0])
        vff = float(action[3]) * env.unwrapped.mapper.ff_limit if mode == "gains_ff" else 0.0
        if bool(sim.had_contact[0]):
            tt = np.array([t + lead - 0.5 * h, t + lead + 0.5 * h])
            gt = target_trajectory(sim, 0, tt)
            target_v = float(np.diff(gt["target_m"])[0] / h)
            surface_v = float(np.diff(gt["surface_m"])[0] / h)
            rows.append((t, vff, target_v, surface_v))

    try:
        summary = rollout(env, pol, seed, before_step=record).metrics
    finally:
        env.close()
    r = np.array(rows)
    r = r[r[:, 0] >= r[0, 0] + 2.0]
    vff, target, surface = r[:, 1], r[:, 2], r[:, 3]

    def corr(a, b):
        return float(np.corrcoef(a, b)[0, 1]) if np.std(a) > 0 and np.std(b) > 0 else float("nan")

    return {
        "policy": policy,
        "scenario": scenario,
        "backend": backend,
        "seed": seed,
        "vff_error_vs_target_rms_m_s": float(np.sqrt(np.mean((vff - target) ** 2))),
        "target_velocity_rms_m_s": float(np.sqrt(np.mean(target**2))),
        "vff_target_corr": corr(vff, target),
        "vff_error_vs_surface_rms_m_s": float(np.sqrt(np.mean((vff - surface) ** 2))),
        "surface_velocity_rms_m_s": float(np.sqrt(np.mean(surface**2))),
        "vff_surface_corr": corr(vff, surface),
        "rmse_n": summary["rmse_n"],
        "ripple_n": summary["ripple_n"],
        "unsafe": summary["unsafe"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.studies.ff_diagnostics", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--scenario", default="pulsating_membrane")
    parser.add_argument("--backend", default="reduced", choices=["reduced", "pybullet"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--policy", nargs="+", default=["adaptive_rls_ff"])
    args = parser.parse_args(argv)
    try:
        for p in args.policy:
            if p not in POLICIES or POLICIES[p].action_mode != "gains_ff":
                ff = sorted(k for k, v in POLICIES.items() if v.action_mode == "gains_ff")
                raise ValueError(f"--policy: {p!r} is not a feed-forward policy (one of {ff})")
        for p in ["adaptive_rls", *args.policy]:
            print(json.dumps(diagnose(args.scenario, args.backend, args.seed, p)), flush=True)
    except ValueError as exc:
        print(f"ff_diagnostics: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
