"""Classical reference methods: the paper's stiffness estimators and adaptive admittance
policies, their standard alternatives, and the loop's stability analysis.

Names are imported lazily, so ``python -m baselines.stability`` and friends run cleanly."""

from importlib import import_module

_EXPORTS = {
    "RLSAdaptiveForgetting": "baselines.estimators",
    "RLSExponentialForgetting": "baselines.estimators",
    "KalmanRandomWalk": "baselines.estimators",
    "BatchLeastSquares": "baselines.estimators",
    "make_estimator": "baselines.estimators",
    "make_policy": "baselines.policies",
    "Policy": "baselines.policies",
    "POLICIES": "baselines.policies",
    "StiffnessEstimate": "baselines.wrappers",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'baselines' has no attribute {name!r}")
