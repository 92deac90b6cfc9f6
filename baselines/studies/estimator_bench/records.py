"""The bench's data: an episode of the fixed-gain controller recorded tick by tick
(:func:`record_episode`), an estimator run on a record as the policies feed it
(:func:`run_estimator`), and the two analyses the studies share (the sharp edges of a record,
:func:`_edges`; a channel's phasor at the probe's frequency, :func:`_phasor`)."""

from __future__ import annotations

import numpy as np

__all__ = ["ESTIMATOR_SET", "record_episode", "estimator_kwargs", "run_estimator"]

#: the estimators the bench runs by default (``--estimators``)
ESTIMATOR_SET = ("rls", "rls_exp", "kf", "lockin")


def record_episode(
    scenario: str, backend: str, seed: int, overrides: dict | None = None
) -> dict[str, np.ndarray]:
    """One episode of the fixed-gain controller; per tick: the band-passed probe channels the
    policies see (``disp_bp``, ``force_bp``), the raw shaft displacement and wrist force
    (``disp_raw``, ``force_raw``), the true probe stiffness (``k_true``, N/m), ``in_contact``;
    and ``dt``, the probe's ``inertia`` (m w^2, N/m), the band-passed force noise ``sigma``
    (N) and displacement amplitude ``amplitude`` (m)."""
    from baselines.estimators import force_delay_s
    from baselines.policies import make_policy
    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.rollout import rollout

    env = SoftContactEnv(scenario, backend=backend, overrides=overrides)
    try:
        lay = env.obs_layout
        keys = (
            "disp_bp",
            "force_bp",
            "disp_raw",
            "force_raw",
            "k_true",
            "in_contact",
            "force_true",
            "k_tool",
            "tool_z",
        )
        out = {k: [] for k in keys}

        def record(action, obs, reward, info):
            out["disp_bp"].append(obs[lay["probe_displacement"]].astype(float))
            out["force_bp"].append(obs[lay["probe_force"]].astype(float))
            out["disp_raw"].append(np.asarray(info["probe_shaft_ticks"], float))
            out["force_raw"].append(np.asarray(info["force_ticks"], float))
            out["k_true"].append(np.asarray(info["stiffness_probe_true_ticks"], float))
            out["in_contact"].append(np.asarray(info["force_true_ticks"]) > 0)
            out["force_true"].append(np.asarray(info["force_true_ticks"], float))
            out["k_tool"].append(np.asarray(info["stiffness_tool_true_ticks"], float))
            out["tool_z"].append(np.asarray(info["tool_position_ticks"], float))

        rollout(env, make_policy("fixed", env), seed, after_step=record)
        sc = env.scenario
        delay_s = force_delay_s(env)
    finally:
        env.close()
    rec = {k: np.concatenate(v) for k, v in out.items()}
    rec["dt"] = sc.task.dt_s
    rec["inertia"] = sc.probe.mass_kg * (2 * np.pi * sc.probe.frequency_hz) ** 2
    # the bound's noise and amplitude at the sensor (the band-pass scales both alike at f0)
    rec["sigma"] = sc.sensor.noise_std_n
    rec["amplitude"] = sc.probe.amplitude_m
    rec["excitation_hz"] = sc.probe.frequency_hz
    rec["force_delay_s"] = delay_s
    return rec


def estimator_kwargs(name: str, rec: dict) -> dict:
    """What an estimator is told about the instrument of ``rec``: the force channel's delay
    (``force_delay_s``) where the estimator takes it (the lock-in)."""
    import inspect

    from baselines.estimators import ESTIMATORS

    params = inspect.signature(ESTIMATORS[name]).parameters
    if "force_delay_s" in params and rec.get("force_delay_s", 0.0):
        return {"force_delay_s": float(rec["force_delay_s"])}
    return {}


def run_estimator(name: str, rec: dict, source: str = "obs") -> np.ndarray:
    """``K_hat`` per tick (N/m, inertia added) of estimator ``name`` on a record: on the
    channels the policies see (``source="obs"``) or on the raw channels through
    :func:`baselines.estimators.estimate_record` (``"record"``)."""
    from baselines.estimators import estimate_record, make_estimator

    kwargs = estimator_kwargs(name, rec)
    if source == "record":
        out = estimate_record(
            rec["disp_raw"], rec["force_raw"], rec["dt"], estimator=name, **kwargs
        )
        return out["stiffness"] + rec["inertia"]
    est = make_estimator(name, rec["dt"], **kwargs)
    k = np.empty(rec["disp_bp"].size)
    for i, (d, f) in enumerate(zip(rec["disp_bp"], rec["force_bp"], strict=True)):
        est.update(d, f)
        k[i] = float(est.stiffness)
    return k + rec["inertia"]


def _edges(k_true: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """Ticks where the true stiffness jumps by more than 5 % (sharp edges), in contact."""
    jump = np.abs(np.diff(k_true)) > 0.05 * np.maximum(k_true[:-1], 1e-9)
    return np.flatnonzero(jump & contact[1:] & contact[:-1]) + 1


def _phasor(x: np.ndarray, dt: float, f0: float, degree: int = 3) -> complex:
    """Complex amplitude ``a - j b`` of ``x``'s ``f0`` component, fitted by least squares
    with a polynomial trend of ``degree`` (the lock-in's model over one window)."""
    k = np.arange(x.size)
    wt = 2.0 * np.pi * f0 * dt * k
    tau = 2.0 * k / max(x.size - 1, 1) - 1.0
    cols = np.column_stack([np.cos(wt), np.sin(wt)] + [tau**i for i in range(degree + 1)])
    b = np.linalg.lstsq(cols, x, rcond=None)[0]
    return complex(b[0] - 1j * b[1])
