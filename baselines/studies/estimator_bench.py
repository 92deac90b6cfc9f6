"""Estimator bench: how fast and how well each stiffness estimator follows the probe's true
stiffness, against the least-squares (Cramer-Rao) bound.

``python -m baselines.studies.estimator_bench`` records the probe channel of ``static_cubes`` (sharp
edges) and ``pulsating_membrane`` (smooth patches, moving surface) under the paper's
fixed-gain controller -- the same trajectory for every estimator -- on each backend, trial and
condition (nominal; sensor noise x3; probe amplitude halved), then runs every estimator on
the recorded band-passed channels, exactly as the policies feed them, and reports:

* ``t_5pct_s``: after each sharp edge, the time until the estimate enters and then stays
  within 5 % of the true probe stiffness for 0.2 s (median over edges and trials);
* ``edge_err``: the median of ``K_hat`` over the 0.2 s starting 0.3 s after each edge,
  against the true stiffness there (the worst edge's relative error, median over trials);
* ``flat_err`` / ``flat_spread``: on the flat of each cube, the median absolute relative error
  and the relative standard deviation of ``K_hat`` (worst cube);
* ``bound``: the least-squares bound on the relative spread of an estimate made from the
  estimator's own memory (``N`` samples, :data:`MEMORY_S`), ``sigma / (K A sqrt(N / 2))``
  with ``sigma`` the sensor noise and ``A`` the probe amplitude, on the softest cube;
  ``efficiency = bound / spread`` (1: as good as least squares on the same data);
  ``bound_time_s``: the data the bound needs for 5 % at one sigma there;
* ``edge_err_max``: the worst edge of the worst trial (the median of ``K_hat`` over
  0.3-0.5 s after the edge against the truth);
* ``moving_err``: on pulsating_membrane, the median ``|K_hat / K - 1|`` in contact.

``K_hat`` is the estimator's output plus the probe's known inertia ``m (2 pi f)^2`` (as the
policies use it). The same estimators run on your own records through
:func:`baselines.estimators.estimate_record`; the bench checks that path too (``record``
rows: the raw shaft displacement and wrist force through ``estimate_record``).

``--diagnose`` measures, on static_cubes, what separates the wrist's probe response from the
true probe stiffness (:func:`diagnose`: the sensor's lag behind the contact force, the tool
face's own 20 Hz motion, the realised probe amplitude, the sensor error against its noise);
``--loop`` runs ``predictive_ff`` with each estimator on pulsating_membrane and cardiac, seeds
0-3, through the leaderboard's episode runner (:func:`loop_bench`, with
:func:`loop_probe_diagnostic`: how often the policy's gate holds, the estimator's own error,
the tool's 20 Hz motion the loop makes).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

__all__ = [
    "record_episode",
    "evaluate",
    "least_squares_bound",
    "bench",
    "diagnose",
    "loop_bench",
    "main",
]

ESTIMATOR_SET = ("rls", "rls_exp", "kf", "lockin")
#: each estimator's memory, s: the data its estimate rests on, where the bound is evaluated
#: (rls: the default preset's g J sets ~0.1 s; rls_exp: 1 / (1 - lambda) = 200 ticks; kf: its
#: q / r balance, ~0.2 s; lockin: its window, 8 periods of 20 Hz)
MEMORY_S = {"rls": 0.1, "rls_exp": 0.2, "kf": 0.2, "lockin": 0.4, "batch": 0.5}
CONDITIONS = {
    "nominal": {},
    "noise x3": {"sensor.noise_std_n": 0.03},
    "amplitude / 2": {"probe.amplitude_m": 0.025e-3},
}


def least_squares_bound(sigma_n: float, k_n_per_m: float, amplitude_m: float, n: int) -> float:
    """Relative spread bound of a stiffness fitted to ``n`` samples of a sinusoidal
    displacement of amplitude ``amplitude_m`` under white force noise ``sigma_n``:
    ``sigma / (K A sqrt(n / 2))`` (least squares is efficient here: the Cramer-Rao bound)."""
    return float(sigma_n / (k_n_per_m * amplitude_m * np.sqrt(n / 2.0)))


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


def evaluate(k_hat: np.ndarray, rec: dict, memory_s: float = 0.2) -> dict[str, float]:
    """The bench's metrics of one estimate on one record (see the module docstring);
    ``memory_s``: the data the estimate rests on, for the bound."""
    dt, k, contact = rec["dt"], rec["k_true"], rec["in_contact"]
    rel = k_hat / np.where(k > 0, k, np.nan) - 1.0
    edges = _edges(k, contact)
    hold = int(round(0.2 / dt))
    t5, edge_err = [], []
    for e in edges:
        stop = min(e + int(round(1.5 / dt)), k.size)
        inside = np.abs(rel[e:stop]) <= 0.05
        t = np.nan
        for j in range(0, stop - e - hold):
            if inside[j : j + hold].all():
                t = j * dt
                break
        t5.append(t)
        a, b = e + int(round(0.3 / dt)), e + int(round(0.5 / dt))
        if b <= k.size:
            edge_err.append(abs(np.median(k_hat[a:b]) / np.median(k[a:b]) - 1.0))
    # the flats: between edges (or contact start/end), from 0.6 s after the edge to 0.1 s before the next
    first = int(np.argmax(contact)) + int(round(0.6 / dt))
    bounds = [first] + [e + int(round(0.6 / dt)) for e in edges]
    ends = [e - int(round(0.1 / dt)) for e in edges] + [k.size]
    flat_err, flat_spread, flat_k = [], [], []
    for a, b in zip(bounds, ends, strict=True):
        if b - a > int(round(0.2 / dt)):
            r = rel[a:b]
            flat_err.append(float(np.median(np.abs(r))))
            flat_spread.append(float(np.std(k_hat[a:b]) / np.mean(k[a:b])))
            flat_k.append(float(np.mean(k[a:b])))
    med_t5 = float(np.nanmedian(t5)) if np.any(np.isfinite(t5)) else float("nan")
    out = {
        "t_5pct_s": med_t5,
        "edges_converged": int(np.sum(np.isfinite(t5))),
        "edges": int(len(edges)),
        "edge_err": float(max(edge_err)) if edge_err else float("nan"),
        "flat_err": float(max(flat_err)) if flat_err else float("nan"),
        "flat_spread": float(max(flat_spread)) if flat_spread else float("nan"),
        "moving_err": float(np.nanmedian(np.abs(rel[contact]))) if contact.any() else float("nan"),
    }
    if flat_k and rec["amplitude"] > 0 and rec["sigma"] > 0:
        # on the softest cube, over the estimator's memory: sigma / (K A sqrt(N / 2))
        soft = int(np.argmin(flat_k))
        n = int(round(memory_s / dt))
        out["bound"] = least_squares_bound(rec["sigma"], flat_k[soft], rec["amplitude"], n)
        out["efficiency"] = (
            out["bound"] / flat_spread[soft] if flat_spread[soft] > 0 else float("nan")
        )
        # the data the bound needs for 5 % at one sigma on the softest cube: N = 2 (sigma / (0.05 K A))^2
        out["bound_time_s"] = (
            2.0 * (rec["sigma"] / (0.05 * flat_k[soft] * rec["amplitude"])) ** 2 * dt
        )
    else:
        out["bound"] = out["efficiency"] = out["bound_time_s"] = float("nan")
    return out


def bench(
    backends: tuple[str, ...] = ("reduced", "pybullet"),
    trials: int = 5,
    estimators: tuple[str, ...] = ESTIMATOR_SET,
    conditions: dict[str, dict] | None = None,
    duration_s: float | None = None,
) -> list[dict]:
    """Rows of (backend, condition, scenario, estimator, source) with the metrics, medians
    over ``trials`` seeds (``edges_converged`` summed)."""
    conditions = CONDITIONS if conditions is None else conditions
    rows = []
    for backend in backends:
        for cname, cov in conditions.items():
            for scenario in ("static_cubes", "pulsating_membrane"):
                ov = dict(cov)
                if duration_s is not None:
                    ov["task.duration_s"] = duration_s
                recs = [record_episode(scenario, backend, s, ov) for s in range(trials)]
                sources = ("obs", "record") if cname == "nominal" else ("obs",)
                for name in estimators:
                    for source in sources:
                        mem = MEMORY_S.get(name, 0.2)
                        ms = [evaluate(run_estimator(name, r, source), r, mem) for r in recs]
                        row = {
                            "backend": backend,
                            "condition": cname,
                            "scenario": scenario,
                            "estimator": name,
                            "source": source,
                            "trials": trials,
                        }
                        for key in ms[0]:
                            vals = np.array([m[key] for m in ms], dtype=float)
                            if key in ("edges_converged", "edges"):
                                row[key] = int(np.nansum(vals))
                            elif key in ("edge_err", "flat_err"):
                                row[f"{key}_max"] = (
                                    float(np.nanmax(vals))
                                    if np.isfinite(vals).any()
                                    else float("nan")
                                )
                                row[key] = (
                                    float(np.nanmedian(vals))
                                    if np.isfinite(vals).any()
                                    else float("nan")
                                )
                            else:
                                row[key] = (
                                    float(np.nanmedian(vals))
                                    if np.isfinite(vals).any()
                                    else float("nan")
                                )
                        rows.append(row)
    return rows


def _phasor(x: np.ndarray, dt: float, f0: float, degree: int = 3) -> complex:
    """Complex amplitude ``a - j b`` of ``x``'s ``f0`` component, fitted by least squares
    with a polynomial trend of ``degree`` (the lock-in's model over one window)."""
    k = np.arange(x.size)
    wt = 2.0 * np.pi * f0 * dt * k
    tau = 2.0 * k / max(x.size - 1, 1) - 1.0
    cols = np.column_stack([np.cos(wt), np.sin(wt)] + [tau**i for i in range(degree + 1)])
    b = np.linalg.lstsq(cols, x, rcond=None)[0]
    return complex(b[0] - 1j * b[1])


def diagnose(rec: dict) -> dict[str, float]:
    """What separates the wrist sensor's probe response from the probe's true stiffness on
    one static_cubes record, over the flat of each cube (from 0.6 s after an edge to 0.1 s
    before the next, whole periods; medians over the cubes). Per flat, with ``X`` the
    ``f0`` phasor of a raw channel (:func:`_phasor`) and ``d`` the probe shaft:

    * ``bias_wrist``: ``(Re X_wrist / X_d + m w^2) / K - 1``, the ideal lock-in's bias over
      the whole flat (the estimators' input);
    * ``bias_wrist_undelayed``: the same after the force channel's delay is undone,
      ``X_wrist e^{j w tau}`` (``tau`` = ``rec["force_delay_s"]``);
    * ``sensor_lag_deg``: the phase of ``(X_wrist + m w^2 X_d) / X_contact`` (the sensor's
      lag behind the contact force, degrees; -7.2 per ms at 20 Hz);
    * ``bias_contact``: ``Re X_contact / X_d / K - 1`` with the true contact force: what a
      perfect sensor gives (the tool face's own ``f0`` motion and the probe's realised
      displacement);
    * ``tool_motion``: ``|X_z / X_d|``, the tool face's ``f0`` motion per probe motion, and
      ``bias_tool``: the bias it makes, ``-(1 + K_tool / K) Re X_z / X_d``
      (``F = K (d - z) - K_tool z`` at ``f0``);
    * ``amplitude_ratio``: ``|X_d| / A`` (realised probe amplitude over the command);
    * ``noise_ratio``: the RMS of the sensor's error (wrist minus contact force) after its
      ``f0`` fit and trend, over ``sigma``: 1 if only the sensor's white noise (no arm
      vibration in the probe band).
    """
    dt, f0 = rec["dt"], rec["excitation_hz"]
    w = 2.0 * np.pi * f0
    period = int(round(1.0 / (f0 * dt)))
    k, contact = rec["k_true"], rec["in_contact"]
    edges = _edges(k, contact)
    first = int(np.argmax(contact)) + int(round(0.6 / dt))
    starts = [first] + [e + int(round(0.6 / dt)) for e in edges]
    ends = [e - int(round(0.1 / dt)) for e in edges] + [k.size]
    undelay = np.exp(1j * w * rec.get("force_delay_s", 0.0))
    keys = (
        "bias_wrist",
        "bias_wrist_undelayed",
        "sensor_lag_deg",
        "bias_contact",
        "tool_motion",
        "bias_tool",
        "amplitude_ratio",
        "noise_ratio",
    )
    out = {key: [] for key in keys}
    for a, b in zip(starts, ends, strict=True):
        n = ((b - a) // period) * period
        if n < 4 * period:
            continue
        sl = slice(b - n, b)
        kk, kt = float(np.mean(k[sl])), float(np.mean(rec["k_tool"][sl]))
        xd = _phasor(rec["disp_raw"][sl], dt, f0)
        xw = _phasor(rec["force_raw"][sl], dt, f0)
        xc = _phasor(rec["force_true"][sl], dt, f0)
        xz = _phasor(rec["tool_z"][sl], dt, f0)
        out["bias_wrist"].append(((xw / xd).real + rec["inertia"]) / kk - 1.0)
        out["bias_wrist_undelayed"].append(((xw * undelay / xd).real + rec["inertia"]) / kk - 1.0)
        out["sensor_lag_deg"].append(float(np.degrees(np.angle((xw + rec["inertia"] * xd) / xc))))
        out["bias_contact"].append((xc / xd).real / kk - 1.0)
        out["tool_motion"].append(abs(xz / xd))
        out["bias_tool"].append(-(1.0 + kt / kk) * (xz / xd).real)
        out["amplitude_ratio"].append(abs(xd) / rec["amplitude"])
        err = rec["force_raw"][sl] - rec["force_true"][sl]
        kk_ = np.arange(n)
        wt = w * dt * kk_
        tau = 2.0 * kk_ / (n - 1) - 1.0
        cols = np.column_stack([np.cos(wt), np.sin(wt)] + [tau**i for i in range(4)])
        resid = err - cols @ np.linalg.lstsq(cols, err, rcond=None)[0]
        out["noise_ratio"].append(float(np.std(resid)) / rec["sigma"])
    return {key: float(np.median(v)) if v else float("nan") for key, v in out.items()}


def diagnose_markdown(backends: tuple[str, ...], trials: int) -> str:
    """:func:`diagnose` on ``trials`` static_cubes records per backend (medians over trials)."""
    lines = [
        "| backend | bias of wrist / shaft | same, sensor delay undone | sensor lag (deg) | bias with the true contact force | tool f0 motion / probe | bias it makes | realised / commanded amplitude | sensor error / sigma |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for backend in backends:
        ds = [diagnose(record_episode("static_cubes", backend, s)) for s in range(trials)]
        m = {key: float(np.median([d[key] for d in ds])) for key in ds[0]}
        lines.append(
            f"| {backend} | {100 * m['bias_wrist']:+.1f} % | {100 * m['bias_wrist_undelayed']:+.1f} % | "
            f"{m['sensor_lag_deg']:+.2f} | {100 * m['bias_contact']:+.1f} % | "
            f"{100 * m['tool_motion']:.2f} % | {100 * m['bias_tool']:+.1f} % | "
            f"{m['amplitude_ratio']:.3f} | {m['noise_ratio']:.2f} |"
        )
    return "\n".join(lines)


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


def markdown(rows: list[dict]) -> str:
    """The sharp-edge table (static_cubes) and the moving-surface column, per backend."""

    def pct(v):
        return "–" if not np.isfinite(v) else f"{100 * v:.1f} %"

    def sec(v):
        return "–" if not np.isfinite(v) else f"{v:.2f} s"

    lines = [
        "| backend | condition | estimator | input | re-converged (5 %) | edges | K_hat 0.3-0.5 s after edge (median / worst trial) | flat error (worst cube) | flat spread | bound | efficiency | pulsating_membrane median error |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    moving = {
        (r["backend"], r["condition"], r["estimator"], r["source"]): r["moving_err"]
        for r in rows
        if r["scenario"] == "pulsating_membrane"
    }
    for r in rows:
        if r["scenario"] != "static_cubes":
            continue
        key = (r["backend"], r["condition"], r["estimator"], r["source"])
        eff = "–" if not np.isfinite(r["efficiency"]) else f"{r['efficiency']:.2f}"
        lines.append(
            f"| {r['backend']} | {r['condition']} | `{r['estimator']}` | {r['source']} | "
            f"{sec(r['t_5pct_s'])} | {r['edges_converged']}/{r['edges']} | "
            f"{pct(r['edge_err'])} / {pct(r['edge_err_max'])} | "
            f"{pct(r['flat_err'])} | {pct(r['flat_spread'])} | {pct(r['bound'])} | {eff} | "
            f"{pct(moving.get(key, float('nan')))} |"
        )
    return "\n".join(lines)


def figure(rec: dict, estimators: tuple[str, ...], path: str) -> None:
    """True probe stiffness and every estimator's ``K_hat`` along one static_cubes record."""
    from matplotlib.figure import Figure

    from softcontact_env.tools.io import atomic_output

    fig = Figure(figsize=(9, 3.6))
    ax = fig.add_subplot()
    t = np.arange(rec["k_true"].size) * rec["dt"]
    for name in estimators:
        ax.plot(t, run_estimator(name, rec), lw=0.8, label=name)
    ax.plot(t, rec["k_true"], "k", lw=1.2, label="true (probe)")
    top = 2.0 * float(np.max(rec["k_true"]))
    ax.set_ylim(0, top)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("probe stiffness (N/m)")
    ax.set_title("static_cubes: the estimators on the same record (fixed gains)", fontsize=9)
    ax.legend(fontsize=7, ncol=3, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.studies.estimator_bench", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--backend", default="reduced,pybullet", help="comma-separated")
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--estimators", default=",".join(ESTIMATOR_SET))
    parser.add_argument(
        "--conditions",
        default=",".join(CONDITIONS),
        help=f"comma-separated, of {', '.join(CONDITIONS)}",
    )
    parser.add_argument(
        "--out",
        default=None,
        help="write the rows as JSON here (with edge_err_max, flat_err_max: the worst trial)",
    )
    parser.add_argument("--figure", default=None, help="write the estimators figure here")
    parser.add_argument(
        "--diagnose",
        action="store_true",
        help="only the sensor diagnostic: what biases the wrist's probe response (static_cubes)",
    )
    parser.add_argument(
        "--loop",
        action="store_true",
        help="only predictive_ff with each estimator on pulsating_membrane and cardiac, seeds 0-3",
    )
    args = parser.parse_args(argv)
    try:
        from baselines.estimators import ESTIMATORS

        names = tuple(args.estimators.split(","))
        for n in names:
            if n not in ESTIMATORS:
                raise ValueError(f"--estimators: {n!r} is not one of {sorted(ESTIMATORS)}")
        if args.trials < 1:
            raise ValueError(f"--trials={args.trials}: must be >= 1")
        conditions = {}
        for c in args.conditions.split(","):
            if c not in CONDITIONS:
                raise ValueError(f"--conditions: {c!r} is not one of {sorted(CONDITIONS)}")
            conditions[c] = CONDITIONS[c]
        backends = tuple(args.backend.split(","))
        for b in backends:
            if b not in ("reduced", "pybullet"):
                raise ValueError(f"--backend: {b!r} is not 'reduced' or 'pybullet'")
    except ValueError as exc:
        print(f"estimator_bench: {exc}", file=sys.stderr)
        return 2
    if args.diagnose:
        print(diagnose_markdown(backends, args.trials))
        return 0
    if args.loop:
        rows = loop_bench(backends, estimators=names)
        print(loop_markdown(rows))
        if args.out:
            from softcontact_env.tools.io import write_text_atomic

            write_text_atomic(args.out, json.dumps(rows, indent=2))
        return 0
    rows = bench(backends, args.trials, names, conditions)
    print(markdown(rows))
    if args.out:
        from softcontact_env.tools.io import write_text_atomic

        write_text_atomic(args.out, json.dumps(rows, indent=2))
    if args.figure:
        figure(record_episode("static_cubes", backends[-1], 0), names, args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
