"""The reduced step kernels' two argument bundles, built in one place per backend
(:meth:`softcontact_env.backends.compiled.CompiledStep._bundles`).

numba takes NamedTuples of arrays and scalars as arguments: :class:`StepConsts` holds what a
run keeps (the robot's discretisation, the contact law's constants, the sensor, filter and
task settings), :class:`StepRows` each environment's plan, state and outputs, every array
with a leading N (one row per environment; the probe band-pass history alone is ``(2, N,
W)``, as :class:`~softcontact_env.physics.filters.StreamingFIR` keeps it). Row ``i``'s step
(:func:`softcontact_env.kernels.step.reduced_step`) reads and writes row ``i`` only, so a
row's numbers are those of a single environment, bit for bit. Every array is float64 and
C-contiguous (``flags`` bool, ``obs`` float32), so each kernel compiles once.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["StepConsts", "StepRows"]


class StepConsts(NamedTuple):
    """A run's constants of the reduced step kernels."""

    #: the reduced robot's ``[z, z']_{k+1} = Phi [z, z']_k + Gamma z_ref``: Phi (2, 2),
    #: Gamma (2,) (the PyBullet arm, whose ticks are its own: zeros)
    phi: np.ndarray
    gamma: np.ndarray
    #: contact law code (:data:`~softcontact_env.kernels.law.LAW_CODES`), ``1 / (1 - nu^2)``,
    #: damping time constant tau (s), Hunt-Crossley alpha (s/m), tool and probe radii (m)
    law: int
    plane: float
    tau: float
    alpha: float
    tool_radius: float
    probe_radius: float
    #: the depth terms' layer count and the layer fit ``(c1, c2)``
    n_layers: int
    c1: float
    c2: float
    #: sensor: bias, noise std, resolution, saturation (4,), N
    sensor: np.ndarray
    #: control low-pass reversed taps (L_c,); probe band-pass Toeplitz matrix (L_p - 1 + T, T)
    lp_h: np.ndarray
    bp_H: np.ndarray
    #: the admittance law's largest reference step, m
    max_step: float
    #: task: [F_d, dt, contact-loss timeout, step dt, slide delay, F_max, max steps,
    #: overshoot tol, w_overshoot, w_action_rate, w_unsafe, settle] (12,)
    task: np.ndarray
    #: the ticks' times after the step's start (T,), s; the observation's Box bounds (D,)
    tick_offsets: np.ndarray
    obs_low: np.ndarray
    obs_high: np.ndarray


class StepRows(NamedTuple):
    """The N environments' plan, state and outputs of a step, one row each."""

    #: robot: tool-face height z (N,), m, and velocity z' (N,), m/s (in and out)
    z: np.ndarray
    v: np.ndarray
    #: the step's plan (N, T): surface (m) and its rate (m/s), probe offset (m) and rate
    #: (m/s), probe inertia force (N), surface modulus (Pa), depth gains (N, T, Q) Pa, the
    #: slide encoder's probe reading (m), the sensor's unit noise
    surface: np.ndarray
    surface_rate: np.ndarray
    probe: np.ndarray
    probe_rate: np.ndarray
    inertia: np.ndarray
    modulus: np.ndarray
    gains: np.ndarray
    probe_measured: np.ndarray
    noise: np.ndarray
    #: each environment's depth terms (N, Q): depth (m), size factor, ``kappa / rho^2``
    depths: np.ndarray
    scales: np.ndarray
    cuts: np.ndarray
    #: latency lines (N, L); low-pass rings (N, 2 L_c); band-pass history (2, N, W)
    line: np.ndarray
    lp_ring: np.ndarray
    bp_x: np.ndarray
    #: admittance: [error_prev, reference] (N, 2); gains [C K_P, C K_I dt, v_ff dt] (N, 3)
    adm: np.ndarray
    adm_gains: np.ndarray
    #: episode state (N, 7): [time, steps, had_contact, last_contact, slide_start,
    #: first_contact, error_integral]
    ep: np.ndarray
    #: the action (N, M) and the previous one (N, M; becomes the action); the distance
    #: along the path at the step's end (N,), m
    action: np.ndarray
    last_action: np.ndarray
    lateral_end: np.ndarray
    #: outputs: rows (N, 9, T) F_true, F_wrist, K_tool, K_probe, d_tool, z, z', raw,
    #: low-passed; band-passed (N, 2, T); values (N, 16) as Backend._step_one's; flags
    #: (N, 6); observations (N, D) float32
    rows: np.ndarray
    band: np.ndarray
    values: np.ndarray
    flags: np.ndarray
    obs: np.ndarray
