"""The estimators by short name (:data:`ESTIMATORS`, :func:`make_estimator`) and what an
estimator is told about an env's instrument (:func:`force_delay_s`)."""

from __future__ import annotations

from baselines.estimators.batch_ls import BatchLeastSquares
from baselines.estimators.kalman import KalmanRandomWalk
from baselines.estimators.lockin import LockInEstimator
from baselines.estimators.rls import RLSAdaptiveForgetting, RLSExponentialForgetting

__all__ = ["ESTIMATORS", "make_estimator", "force_delay_s"]


ESTIMATORS = {
    "rls": RLSAdaptiveForgetting,
    "rls_exp": RLSExponentialForgetting,
    "kf": KalmanRandomWalk,
    "batch": BatchLeastSquares,
    "lockin": LockInEstimator,
}


def force_delay_s(env) -> float:
    """The force channel's delay behind the probe displacement on ``env``'s backend, s
    (``sensor_delay_ticks`` of the backend times the tick; 0 on the reduced backend, one
    tick on the PyBullet arm, whose wrist sensor reads the previous tick's contact)."""
    base = env.unwrapped
    return float(getattr(base.sim, "sensor_delay_ticks", 0)) * base.scenario.task.dt_s


def make_estimator(name: str, dt: float, **kwargs):
    """Construct an estimator by short name (``rls``, ``rls_exp``, ``kf``, ``batch``)."""
    if name not in ESTIMATORS:
        raise ValueError(f"estimator={name!r}: must be one of {sorted(ESTIMATORS)}")
    return ESTIMATORS[name](dt, **kwargs)
