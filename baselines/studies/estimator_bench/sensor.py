"""``--diagnose``: what separates the wrist sensor's probe response from the probe's true
stiffness on static_cubes (:func:`diagnose`, :func:`diagnose_markdown`)."""

from __future__ import annotations

import numpy as np

from baselines.studies.estimator_bench.records import _edges, _phasor, record_episode

__all__ = ["diagnose", "diagnose_markdown"]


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
