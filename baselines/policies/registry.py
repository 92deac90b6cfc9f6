"""The reference policies by name (:data:`POLICIES`, the leaderboard's order) and
:func:`make_policy`."""

from __future__ import annotations

from baselines.policies.adaptive import (
    AdaptiveKF,
    AdaptiveLockIn,
    AdaptiveRLSExp,
    AdaptiveStiffness,
    FixedGains,
)
from baselines.policies.base import Policy
from baselines.policies.feedforward import (
    AdaptiveFeedForward,
    PredictiveFeedForward,
    PredictiveLockIn,
)
from baselines.policies.mapped import MappedFeedForward
from baselines.policies.privileged import Clairvoyant, Oracle
from baselines.policies.sensing import EcgGatedFeedForward, ImagingFeedForward

__all__ = ["POLICIES", "make_policy"]


POLICIES = {
    cls.name: cls
    for cls in (
        FixedGains,
        AdaptiveStiffness,
        AdaptiveRLSExp,
        AdaptiveKF,
        AdaptiveLockIn,
        Oracle,
        AdaptiveFeedForward,
        Clairvoyant,
        PredictiveFeedForward,
        PredictiveLockIn,
        ImagingFeedForward,
        EcgGatedFeedForward,
        MappedFeedForward,
    )
}


def make_policy(name: str, env, **kwargs) -> Policy:
    """Build a reference policy by name (see the module docstring) for ``env``."""
    if name not in POLICIES:
        raise ValueError(f"policy={name!r}: must be one of {sorted(POLICIES)}")
    return POLICIES[name](env, **kwargs)
