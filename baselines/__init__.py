"""Classical reference methods: the paper's stiffness estimators and adaptive admittance
policies, their standard alternatives, and the loop's stability analysis."""

from baselines.estimators import (
    BatchLeastSquares,
    KalmanRandomWalk,
    RLSAdaptiveForgetting,
    RLSExponentialForgetting,
    make_estimator,
)
from baselines.policies import POLICIES, Policy, make_policy
from baselines.wrappers import StiffnessEstimate

__all__ = [
    "RLSAdaptiveForgetting",
    "RLSExponentialForgetting",
    "KalmanRandomWalk",
    "BatchLeastSquares",
    "make_estimator",
    "make_policy",
    "Policy",
    "POLICIES",
    "StiffnessEstimate",
]
