"""Episode metrics: the one implementation used by the paper reproduction, the leaderboard
and the tests.

Feed :class:`EpisodeMetrics` every step's ``info`` (single env); :meth:`EpisodeMetrics.summary`
returns plain floats. Errors are of the *true* contact force against ``F_d``, per 1 kHz tick.
A two-pass episode (``task.passes: 2``; its ``info`` has ``pass``) is scored on pass 2 alone,
as a single-pass episode whose trace starts at pass 2's start; pass 1's force is kept apart
(:attr:`EpisodeMetrics.first_pass_force_trace`).
"""

from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = ["EpisodeMetrics", "force_metrics"]


def force_metrics(
    force_n: np.ndarray,
    desired_n: float,
    dt_s: float,
    settle_s: float = 1.0,
    ripple_hz: float = 5.0,
) -> dict[str, float]:
    """Tracking metrics of a per-tick force trace (N), from the first contact on.

    * ``rmse_n``: RMS error after first contact + ``settle_s`` (the approach transient left
      out); ``rmse_all_n``: RMS error from first contact;
    * ``mae_n``: mean absolute error over the same window as ``rmse_n``;
    * ``mean_error_n``: mean signed error ``F - F_d`` over that window: a steady bias
      (negative: the force sits below the set point);
    * ``max_overshoot_n``: ``max(F) - F_d`` after first contact (0 if never above);
    * ``time_in_band``: fraction of the ``rmse_n`` window within +/-10 % of ``F_d``;
    * ``ripple_n``: RMS of the force above ``ripple_hz`` (zero-phase 4th-order Butterworth
      high-pass) over the ``rmse_n`` window: chatter of the gain schedule, on top of the
      probe's own 20 Hz ripple (NaN if the window is shorter than 0.1 s);
    * ``first_contact_s``: time of the first tick with force (NaN if never).

    An episode that never touches has no contact window: its ``rmse_n``, ``rmse_all_n`` and
    ``mae_n`` are ``F_d`` (the error of its zero force at every tick), its ``mean_error_n``
    ``-F_d``, its overshoot 0.
    """
    f = np.asarray(force_n, dtype=float)
    contact = np.flatnonzero(f > 0)
    if contact.size == 0:
        # never touched: no contact window, so the errors are over the whole episode, where
        # the force stayed 0 -- |0 - F_d| = F_d at every tick (the worst a causal controller
        # that never presses can do; a ranking never rewards staying away)
        nan = float("nan")
        fd = float(abs(desired_n))
        return {
            "rmse_n": fd,
            "rmse_all_n": fd,
            "mae_n": fd,
            "mean_error_n": -float(desired_n),
            "max_overshoot_n": 0.0,
            "time_in_band": 0.0,
            "ripple_n": nan,
            "first_contact_s": nan,
        }
    k0 = contact[0]
    k1 = min(k0 + int(round(settle_s / dt_s)), f.size - 1)
    err_all = f[k0:] - desired_n
    err = f[k1:] - desired_n
    return {
        "rmse_n": float(np.sqrt(np.mean(err**2))),
        "rmse_all_n": float(np.sqrt(np.mean(err_all**2))),
        "mae_n": float(np.mean(np.abs(err))),
        "mean_error_n": float(np.mean(err)),
        "max_overshoot_n": float(max(0.0, err_all.max())),
        "time_in_band": float(np.mean(np.abs(err) <= 0.1 * desired_n)),
        "ripple_n": _ripple(f[k1:], dt_s, ripple_hz),
        "first_contact_s": float((k0 + 1) * dt_s),
    }


def _ripple(force_n: np.ndarray, dt_s: float, cutoff_hz: float) -> float:
    """RMS of the force above ``cutoff_hz`` (N)."""
    if force_n.size * dt_s < 0.1:
        return float("nan")
    sos = signal.butter(4, cutoff_hz, btype="highpass", fs=1.0 / dt_s, output="sos")
    return float(np.sqrt(np.mean(signal.sosfiltfilt(sos, force_n) ** 2)))


class EpisodeMetrics:
    """Accumulates one episode of a single environment's ``info`` dicts."""

    def __init__(self, dt_s: float, settle_s: float = 1.0):
        self.dt_s = dt_s
        self.settle_s = settle_s
        self.force: list[np.ndarray] = []
        self.stiffness_probe: list[np.ndarray] = []
        #: two passes: pass 1's per-tick true force, unscored
        self.first_pass_force: list[np.ndarray] = []
        self.rewards: list[float] = []
        self.desired = None
        self.unsafe = False
        self.cause = ""

    def add(self, reward: float, info: dict) -> None:
        self.rewards.append(float(reward))
        if int(np.asarray(info.get("pass", 2)).reshape(-1)[0]) == 1:
            # pass 1 of two: unscored (its safety still counts below)
            self.first_pass_force.append(np.atleast_1d(info["force_true_ticks"]))
        else:
            self.force.append(np.atleast_1d(info["force_true_ticks"]))
            self.stiffness_probe.append(np.atleast_1d(info["stiffness_probe_true_ticks"]))
        self.desired = float(info["force_desired"])
        if info.get("unsafe"):
            self.unsafe = True
            for cause in ("overforce", "contact_loss", "nonfinite"):
                if info.get(f"unsafe_{cause}"):
                    self.cause = cause

    @property
    def force_trace(self) -> np.ndarray:
        """The scored per-tick true force (N): the episode's, or pass 2's of two."""
        return np.concatenate(self.force) if self.force else np.zeros(0)

    @property
    def first_pass_force_trace(self) -> np.ndarray:
        """Pass 1's per-tick true force of a two-pass episode (N; empty for one pass)."""
        return np.concatenate(self.first_pass_force) if self.first_pass_force else np.zeros(0)

    def summary(self) -> dict[str, float]:
        out = force_metrics(self.force_trace, self.desired or 0.0, self.dt_s, self.settle_s)
        out.update(
            {
                "return": float(np.sum(self.rewards)),
                "steps": len(self.rewards),
                "unsafe": bool(self.unsafe),
                "unsafe_cause": self.cause,
            }
        )
        return out
