"""``--loop``: ``predictive_ff`` with each estimator in the loop (:func:`loop_bench`, the table
:func:`loop_markdown`), with what the probe channel and the policy's gate do there
(:func:`loop_probe_diagnostic`). ``PredictiveFF_<estimator>`` (this module's, or the
package's attribute) is ``predictive_ff`` with that estimator as a class the leaderboard can
name (``module:Class``)."""

from __future__ import annotations

import numpy as np

from baselines.studies.estimator_bench.records import _phasor

__all__ = ["loop_probe_diagnostic", "loop_bench", "loop_markdown"]


def _loop_policy(estimator: str):
    """``predictive_ff`` with ``estimator`` as a class the leaderboard can name
    (``module:Class``; it takes the env as its one argument)."""
    from baselines.policies import PredictiveFeedForward

    class _Loop(PredictiveFeedForward):
        def __init__(self, env, **kwargs):
            super().__init__(env, estimator=estimator, **kwargs)

    _Loop.__name__ = _Loop.__qualname__ = f"PredictiveFF_{estimator}"
    _Loop.name = f"predictive_ff[{estimator}]"
    return _Loop


def __getattr__(attr: str):
    # PredictiveFF_<estimator>: predictive_ff with that estimator, for leaderboard.cli
    if attr.startswith("PredictiveFF_"):
        from baselines.estimators import ESTIMATORS

        name = attr[len("PredictiveFF_") :]
        if name in ESTIMATORS:
            return _loop_policy(name)
    raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")


def loop_probe_diagnostic(scenario: str, backend: str, seed: int, estimator: str) -> dict:
    """Inside ``predictive_ff`` with ``estimator``: what the probe channel and the policy's
    gate do over one episode. ``gated``: fraction of the steps in contact on which the
    policy held its estimate (residual above ``gate_n``); ``raw_err``: median
    ``|K_est / K - 1|`` of the estimator's own output (inertia added) in contact;
    ``tool_motion``: median ``|X_z / X_d|`` (the tool face's 20 Hz motion per probe motion)
    and ``bias_contact``: median ``|Re X_contact / X_d / K - 1|``, over 0.4 s windows in
    contact (:func:`_phasor`): how far the loop's own motion moves the probe's true 20 Hz
    response away from ``K`` (0.2 % and under 1 % under fixed gains, ``--diagnose``)."""
    from baselines.policies import PredictiveFeedForward
    from softcontact_env.envs import SoftContactEnv

    env = SoftContactEnv(scenario, backend=backend, action_mode="gains_ff")
    try:
        policy = PredictiveFeedForward(env, estimator=estimator)
        obs, info = env.reset(seed=seed)
        policy.reset(info)
        keys = ("d", "z", "f", "k", "kt")
        tr = {key: [] for key in keys}
        gated, raw = [], []
        while True:
            a = policy.act(obs, info)
            est = float(policy.estimator.stiffness) + policy.inertia_n_per_m
            obs, _, term, trunc, info = env.step(a)
            if info["stiffness_probe_true"] > 0:
                gated.append(bool(policy.gated))
                raw.append(abs(est / float(info["stiffness_probe_true"]) - 1.0))
            for key, name in zip(
                keys,
                (
                    "probe_shaft_ticks",
                    "tool_position_ticks",
                    "force_true_ticks",
                    "stiffness_probe_true_ticks",
                    "stiffness_tool_true_ticks",
                ),
                strict=True,
            ):
                tr[key].append(np.asarray(info[name], float).ravel())
            if term or trunc:
                break
        dt, f0 = env.scenario.task.dt_s, env.scenario.probe.frequency_hz
    finally:
        env.close()
    tr = {key: np.concatenate(v) for key, v in tr.items()}
    n = int(round(0.4 / dt))
    motion, bias = [], []
    for a in range(0, tr["d"].size - n, n):
        sl = slice(a, a + n)
        if not (tr["k"][sl] > 0).all():
            continue
        xd = _phasor(tr["d"][sl], dt, f0)
        motion.append(abs(_phasor(tr["z"][sl], dt, f0) / xd))
        bias.append(abs((_phasor(tr["f"][sl], dt, f0) / xd).real / np.mean(tr["k"][sl]) - 1.0))
    nan = float("nan")
    return {
        "gated": float(np.mean(gated)) if gated else nan,
        "raw_err": float(np.median(raw)) if raw else nan,
        "tool_motion": float(np.median(motion)) if motion else nan,
        "bias_contact": float(np.median(bias)) if bias else nan,
    }


def loop_bench(
    backends: tuple[str, ...] = ("reduced", "pybullet"),
    scenarios: tuple[str, ...] = ("pulsating_membrane", "cardiac"),
    seeds: tuple[int, ...] = (0, 1, 2, 3),
    estimators: tuple[str, ...] = ("rls", "lockin"),
) -> list[dict]:
    """``predictive_ff`` with each estimator in the loop, episode by episode through the
    leaderboard's own loop (:func:`baselines.studies.episodes.reference_episode`) (its RMSE, ripple above 5 Hz and
    unsafe flag); ``rls`` is the registered ``predictive_ff`` itself."""
    from baselines.studies.episodes import reference_episode

    rows = []
    for backend in backends:
        for scenario in scenarios:
            for name in estimators:
                spec = "predictive_ff" if name == "rls" else _loop_policy(name)
                eps = [reference_episode(spec, scenario, backend, s) for s in seeds]
                diag = [loop_probe_diagnostic(scenario, backend, s, name) for s in seeds]
                rows.append(
                    {
                        "backend": backend,
                        "scenario": scenario,
                        "estimator": name,
                        "seeds": len(seeds),
                        "rmse_n": float(np.mean([e["rmse_n"] for e in eps])),
                        "ripple_n": float(np.mean([e["ripple_n"] for e in eps])),
                        "k_hat_error": float(np.mean([e["k_hat_error"] for e in eps])),
                        "unsafe": int(sum(bool(e["unsafe"]) for e in eps)),
                        **{
                            key: float(np.median([d[key] for d in diag]))
                            for key in ("gated", "raw_err", "tool_motion", "bias_contact")
                        },
                    }
                )
    return rows


def loop_markdown(rows: list[dict]) -> str:
    """The table of :func:`loop_bench` (means over the seeds)."""
    lines = [
        "| backend | scenario | estimator in predictive_ff | RMSE (N) | ripple > 5 Hz (N) | K_hat error | unsafe | policy gated | estimator's own error | tool 20 Hz motion / probe | contact-force bias |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['backend']} | {r['scenario']} | `{r['estimator']}` | {r['rmse_n']:.3f} | "
            f"{r['ripple_n']:.3f} | {100 * r['k_hat_error']:.1f} % | {r['unsafe']}/{r['seeds']} | "
            f"{100 * r['gated']:.0f} % | {100 * r['raw_err']:.0f} % | "
            f"{100 * r['tool_motion']:.1f} % | {100 * r['bias_contact']:.0f} % |"
        )
    return "\n".join(lines)
