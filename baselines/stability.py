"""Stability of the admittance force loop (paper Sec. IV-A, Figs. 3-4), with python-control.

The open loop of the paper's block diagram, 1-DOF along the surface normal::

    L(s) = (K_P + K_I / s) * (K / K_hat) * w^2 / (s^2 + 2 zeta w s + w^2) * Pade_2(T_d)

PI force controller, compliance ``C = 1 / K_hat`` times the true stiffness ``K`` (so only the
ratio ``r = K_hat / K`` matters), the robot's 2nd-order position response (paper: ``w = 300
rad/s``, ``zeta = 0.9``) and the lumped delay ``T_d = 0.1 s`` as a 2nd-order Pade
approximation. Since ``L`` scales as ``1 / r``, the gain margin at ratio ``r`` is ``r GM(1)``
and the loop goes unstable below ``r* = 1 / GM(1)``: under-estimating the stiffness
destabilises, over-estimating only slows the response (the paper's Fig. 4).

``python -m baselines.stability [--out results/paper]`` prints the margins and writes the Bode
plot (under, ideal and over-estimated stiffness) as ``bode.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import control as ct
import numpy as np

__all__ = [
    "LoopModel",
    "open_loop",
    "margins",
    "critical_ratio",
    "critically_damped_gains",
    "bode_figure",
    "margin_table",
]


@dataclass(frozen=True)
class LoopModel:
    """Parameters of the loop (SI): robot ``omega`` (rad/s), ``zeta``, delay ``T_d`` (s)."""

    omega_rad_s: float = 300.0
    zeta: float = 0.9
    delay_s: float = 0.1
    pade_order: int = 2

    @classmethod
    def from_scenario(cls, scenario) -> LoopModel:
        r = scenario.robot
        return cls(r.natural_frequency_rad_s, r.damping_ratio, r.total_delay_s)

    def plant(self) -> ct.TransferFunction:
        """Robot response times the Pade delay (no controller, ``C K = 1``)."""
        w, z = self.omega_rad_s, self.zeta
        robot = ct.tf([w * w], [1.0, 2.0 * z * w, w * w])
        if self.delay_s > 0:
            num, den = ct.pade(self.delay_s, self.pade_order)
            return robot * ct.tf(num, den)
        return robot


def open_loop(kp: float, ki: float, ratio: float = 1.0, model: LoopModel = LoopModel()):
    """``L(s)`` for PI gains ``K_P`` (-), ``K_I`` (1/s) and estimate ratio ``r = K_hat / K``."""
    if ratio <= 0:
        raise ValueError(f"ratio={ratio!r}: must be > 0")
    # (K_P + K_I / s) (1 / r) G(s) Pade(s)
    return ct.tf([kp, ki], [1.0, 0.0]) * model.plant() * (1.0 / ratio)


def margins(kp: float, ki: float, ratio: float = 1.0, model: LoopModel = LoopModel()) -> dict:
    """Gain margin (x), phase margin (deg) and their crossover frequencies (rad/s)."""
    gm, pm, wcg, wcp = ct.margin(open_loop(kp, ki, ratio, model))
    return {
        "gain_margin": float(gm),
        "phase_margin_deg": float(pm),
        "phase_crossover_rad_s": float(wcg),
        "gain_crossover_rad_s": float(wcp),
    }


def closed_loop_stable(kp: float, ki: float, ratio: float, model: LoopModel = LoopModel()) -> bool:
    """Every closed-loop pole of ``L / (1 + L)`` in the open left half-plane."""
    cl = ct.feedback(open_loop(kp, ki, ratio, model), 1)
    return bool(np.all(np.real(cl.poles()) < 0))


def critical_ratio(kp: float, ki: float, model: LoopModel = LoopModel()) -> float:
    """The ratio ``K_hat / K`` below which the loop is unstable, ``1 / GM(r = 1)``."""
    return 1.0 / margins(kp, ki, 1.0, model)["gain_margin"]


def _overshoot(kp: float, ki: float, model: LoopModel) -> tuple[float, float]:
    cl = ct.feedback(open_loop(kp, ki, 1.0, model), 1)
    t = np.linspace(0.0, 8.0, 4001)
    t, y = ct.step_response(cl, t)
    rise = t[np.argmax(y >= 0.9)] if np.any(y >= 0.9) else np.inf
    return float(y.max() - 1.0), float(rise)


@lru_cache(maxsize=32)
def critically_damped_gains(
    model: LoopModel = LoopModel(), kp: float = 0.1, tolerance: float = 1e-3
) -> tuple[float, float]:
    """The fastest non-oscillatory PI tuning for ``K_hat = K``: for the given ``K_P``, the
    largest ``K_I`` whose closed-loop step response overshoots by at most ``tolerance``
    (bisection). For ``K_P = 0`` and a pure delay this is ``K_I = 1 / (e T_d)``, the classic
    double real root of ``s + K_I exp(-s T_d)``."""
    lo, hi = 0.05, 50.0
    if _overshoot(kp, lo, model)[0] > tolerance:
        raise ValueError(f"kp={kp!r}: overshoots even at K_I={lo}; lower K_P")
    for _ in range(40):
        mid = np.sqrt(lo * hi)
        if _overshoot(kp, mid, model)[0] <= tolerance:
            lo = mid
        else:
            hi = mid
    return float(kp), float(lo)


def margin_table(kp: float, ki: float, ratios, model: LoopModel = LoopModel()) -> list[dict]:
    """Margins and closed-loop stability for each ratio ``K_hat / K``."""
    rows = []
    for r in ratios:
        m = margins(kp, ki, r, model)
        rows.append({"ratio": float(r), **m, "stable": closed_loop_stable(kp, ki, r, model)})
    return rows


def bode_figure(
    kp: float,
    ki: float,
    ratios=(0.15, 1.0, 4.0),
    model: LoopModel = LoopModel(),
    path: str | Path | None = None,
):
    """The paper's Fig. 4: open-loop Bode plots for under, ideal and over-estimated stiffness,
    with their margins in the legend; saved as PNG if ``path`` is given."""
    # a Figure without pyplot: no backend switch, nothing left in the caller's process
    from matplotlib.figure import Figure

    omega = np.logspace(-1, 3, 800)
    fig = Figure(figsize=(7, 6))
    ax_mag, ax_ph = fig.subplots(2, 1, sharex=True)
    for r in ratios:
        L = open_loop(kp, ki, r, model)
        mag, phase, w = ct.frequency_response(L, omega)
        m = margins(kp, ki, r, model)
        label = (
            f"K_hat/K = {r:.3g}: GM {20 * np.log10(m['gain_margin']):.1f} dB, "
            f"PM {m['phase_margin_deg']:.0f} deg"
        )
        ax_mag.semilogx(w, 20 * np.log10(np.abs(mag)), label=label)
        ax_ph.semilogx(w, np.degrees(np.unwrap(phase)), label=label)
    ax_mag.axhline(0.0, color="k", lw=0.6)
    ax_ph.axhline(-180.0, color="k", lw=0.6)
    ax_mag.set_ylabel("|L| (dB)")
    ax_ph.set_ylabel("phase (deg)")
    ax_ph.set_xlabel("frequency (rad/s)")
    ax_mag.set_ylim(-80, 40)
    ax_ph.set_ylim(-540, 0)
    ax_mag.legend(fontsize=8)
    ax_mag.set_title(
        f"Open loop: PI (K_P={kp:.3g}, K_I={ki:.3g} 1/s), robot w={model.omega_rad_s:g}"
        f" rad/s zeta={model.zeta:g}, Pade-{model.pade_order} delay {model.delay_s:g} s",
        fontsize=8,
    )
    for ax in (ax_mag, ax_ph):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def analysis(model: LoopModel = LoopModel(), kp: float = 0.1) -> dict:
    """Everything the paper's stability section reports, as plain numbers."""
    kp, ki = critically_damped_gains(model, kp)
    ratios = [0.1, 0.15, 0.2, 0.25, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0]
    overshoot, rise = _overshoot(kp, ki, model)
    return {
        "model": {
            "omega_rad_s": model.omega_rad_s,
            "zeta": model.zeta,
            "delay_s": model.delay_s,
            "pade_order": model.pade_order,
        },
        "gains": {"kp": kp, "ki_per_s": ki},
        "step_overshoot": overshoot,
        "step_rise_time_s": rise,
        "critical_ratio": critical_ratio(kp, ki, model),
        "margins": margin_table(kp, ki, ratios, model),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.stability", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--out", default="results/paper", help="folder for bode.png and stability.json"
    )
    parser.add_argument("--delay", type=float, default=0.1, help="lumped delay T_d, s")
    parser.add_argument("--kp", type=float, default=0.1, help="proportional gain K_P")
    args = parser.parse_args(argv)
    if args.delay < 0 or args.kp < 0:
        print(f"stability: --delay={args.delay}, --kp={args.kp}: must be >= 0", file=sys.stderr)
        return 2
    model = LoopModel(delay_s=args.delay)
    result = analysis(model, args.kp)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    g = result["gains"]
    bode_figure(
        g["kp"], g["ki_per_s"], (0.5 * result["critical_ratio"], 1.0, 4.0), model, out / "bode.png"
    )
    (out / "stability.json").write_text(json.dumps(result, indent=2))
    print(json.dumps({k: result[k] for k in ("gains", "critical_ratio", "step_rise_time_s")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
