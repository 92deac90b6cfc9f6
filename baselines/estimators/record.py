"""An estimator on a user's recorded probe experiment (:func:`estimate_record`): the raw
channels through the environments' band-pass, then the estimator sample by sample."""

from __future__ import annotations

import numpy as np

from baselines.estimators.base import _check_positive
from baselines.estimators.registry import make_estimator

__all__ = ["estimate_record"]


def estimate_record(
    displacement_m: np.ndarray,
    force_n: np.ndarray,
    dt: float,
    estimator: str = "rls",
    band_hz: tuple[float, float] = (8.0, 18.0),
    numtaps: int = 201,
    **kwargs,
) -> dict[str, np.ndarray]:
    """Run an estimator on a recorded probe experiment (your own sensor data).

    Both raw channels -- probe shaft displacement (m) and wrist force (N), sampled every
    ``dt`` s -- go through the same band-pass the environments use
    (:func:`softcontact_env.physics.filters.bandpass_taps`, ``scipy.signal.lfilter``), which removes
    the static contact force and slow motion and keeps the probe's response; then the
    estimator runs sample by sample.

    Returns arrays of the record's length: ``stiffness`` (N/m), ``damping`` (N s/m),
    ``forgetting`` and ``error`` (N); and the filtered channels ``displacement_bp``,
    ``force_bp``; ``skipped``, True where the estimator skipped the sample (beyond its
    bounds, e.g. an RLS's ``max_abs_force_n``; the estimate holds its last value there). The
    filter delays the estimate by ``(numtaps - 1) / 2`` samples.

    ``ValueError`` naming the argument for a ``dt`` too coarse for ``band_hz`` (the band must
    lie below the Nyquist frequency ``1 / (2 dt)``), a bad ``band_hz`` or bad records.
    """
    from scipy import signal

    from softcontact_env.physics.filters import bandpass_taps

    _check_positive("dt", dt)
    try:
        lo, hi = (float(b) for b in band_hz)
    except (TypeError, ValueError):
        raise ValueError(f"band_hz={band_hz!r}: must be two frequencies (Hz)") from None
    if not (0.0 < lo < hi):
        raise ValueError(f"band_hz={band_hz!r}: must satisfy 0 < low < high (Hz)")
    if hi >= 0.5 / dt:
        raise ValueError(
            f"dt={dt!r}: samples at {1.0 / dt:.6g} Hz, too slow for band_hz={band_hz!r} (the "
            f"band's upper edge must lie below the Nyquist frequency 1/(2 dt) = "
            f"{0.5 / dt:.6g} Hz)"
        )
    try:
        d = np.asarray(displacement_m, dtype=float)
        f = np.asarray(force_n, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("displacement_m/force_n: must be 1-D arrays of numbers") from None
    if d.shape != f.shape or d.ndim != 1:
        raise ValueError(
            f"displacement_m.shape={d.shape}, force_n.shape={f.shape}: must be equal 1-D shapes"
        )
    if d.size < 2:
        raise ValueError(f"displacement_m.size={d.size}: a record needs at least 2 samples")
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(f))):
        raise ValueError("displacement_m/force_n: must be finite")
    taps = bandpass_taps(numtaps, band_hz, 1.0 / dt)
    # start both filters in the steady state of the first sample (no start-up transient)
    zi = signal.lfilter_zi(taps, [1.0])
    d_bp = signal.lfilter(taps, [1.0], d, zi=zi * d[0])[0]
    f_bp = signal.lfilter(taps, [1.0], f, zi=zi * f[0])[0]
    est = make_estimator(estimator, dt, **kwargs)
    out = {k: np.empty(d.size) for k in ("stiffness", "damping", "forgetting", "error")}
    skipped = np.zeros(d.size, dtype=bool)
    counts = hasattr(est, "n_skipped")
    for i in range(d.size):
        before = int(np.sum(est.n_skipped)) if counts else 0
        est.update(d_bp[i], f_bp[i])
        skipped[i] = counts and int(np.sum(est.n_skipped)) > before
        out["stiffness"][i] = float(est.stiffness)
        out["damping"][i] = float(est.damping)
        out["forgetting"][i] = float(np.mean(est.forgetting))
        out["error"][i] = float(est.error)
    out["displacement_bp"] = d_bp
    out["force_bp"] = f_bp
    out["skipped"] = skipped
    return out
