"""Online stiffness estimators for the probe channel (the paper's Sec. IV-B/C and standard
alternatives).

All share the paper's discrete model: the bilinear (Tustin) transform of ``F = K d + D d'``,

    F_k + F_{k-1} = A d_k + B d_{k-1},   A = (2D + T K) / T,   B = (-2D + T K) / T
    =>  K = (A + B) / 2,   D = T (A - B) / 4

in regressor form ``y_k = phi_k theta`` with ``phi_k = [d_k, d_{k-1}]``, ``y_k = F_k + F_{k-1}``,
``theta = [A, B]``. ``d`` is the band-passed probe shaft displacement (m) and ``F`` the
band-passed wrist force (N), one sample per tick of period ``T = dt`` (s). The RLS variants
and the Kalman filter work in normalised units (:mod:`baselines.estimators.rls` explains why).

Every estimator is constructed with ``dt`` first, takes ``update(delta, force)`` one tick at a
time, and exposes ``stiffness`` (N/m), ``damping`` (N s/m), ``theta`` (SI), ``covariance``
(normalised units), ``stiffness_variance`` ((N/m)^2), ``forgetting`` (the current factor) and
``error`` (the last a-priori residual, N). Updates accept arrays with a leading batch shape
for the RLS variants (one estimator per environment, no Python loop).

The modules, one job each (every public name is imported here):

================ ==============================================================================
``base``         the model's relations (:func:`theta_to_kd`), :func:`scale_to_tool`, the checks
``rls``          :class:`RLSAdaptiveForgetting` (the paper's), :class:`RLSExponentialForgetting`,
                 :data:`PRESETS`, :func:`balanced_j`, a batch's compiled ticks :func:`rls_ticks`
``kalman``       :class:`KalmanRandomWalk` (filterpy) and its stacked rows for a batch
``batch_ls``     :class:`BatchLeastSquares` (a sliding window, or a whole record)
``lockin``       :class:`LockInEstimator` and its compiled ticks :func:`lockin_ticks`
``rows``         the leaderboard's row batching: :class:`RowBatch`, :func:`share_estimators`
``registry``     :data:`ESTIMATORS`, :func:`make_estimator`, :func:`force_delay_s`
``record``       :func:`estimate_record`: an estimator on your own recorded data
``kernels``      the numba kernels of ``rls_ticks`` and ``lockin_ticks`` (imported when used)
================ ==============================================================================
"""

from __future__ import annotations

from baselines.estimators.base import scale_to_tool, theta_to_kd
from baselines.estimators.batch_ls import BatchLeastSquares
from baselines.estimators.kalman import KalmanRandomWalk
from baselines.estimators.lockin import LockInEstimator, lockin_ticks
from baselines.estimators.record import estimate_record
from baselines.estimators.registry import ESTIMATORS, force_delay_s, make_estimator
from baselines.estimators.rls import (
    PRESETS,
    RLSAdaptiveForgetting,
    RLSExponentialForgetting,
    balanced_j,
    rls_ticks,
)
from baselines.estimators.rows import RowBatch, share_estimators

#: RLS and lock-in estimators run ``update_ticks`` (and a RowBatch its step) in the compiled
#: kernels (False: numpy's ``update`` tick by tick, the reference they are tested against).
#: The package's attribute is the switch: every module reads it here when a step runs.
COMPILED_TICKS = True

__all__ = [
    "RLSAdaptiveForgetting",
    "RLSExponentialForgetting",
    "RowBatch",
    "share_estimators",
    "KalmanRandomWalk",
    "BatchLeastSquares",
    "LockInEstimator",
    "PRESETS",
    "make_estimator",
    "ESTIMATORS",
    "theta_to_kd",
    "balanced_j",
    "estimate_record",
    "scale_to_tool",
    "force_delay_s",
    "rls_ticks",
    "lockin_ticks",
    "COMPILED_TICKS",
]
