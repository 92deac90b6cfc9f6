"""The classical reference policies: plain objects with ``reset(info=None)`` and
``act(obs, info) -> action``, built with :func:`make_policy`.

=================== ===========================================================================
name                what it does
=================== ===========================================================================
``fixed``           the paper's non-adaptive controller: constant gains, ``K_hat`` = the
                    stiffest operating stiffness along the path (stable everywhere)
``adaptive_rls``    the paper's method: ``K_hat`` from :class:`~baselines.estimators.RLSAdaptiveForgetting` on the
                    probe channel, PI gains critically damped for ``K_hat = K``
``adaptive_rls_exp`` the same with exponential-forgetting RLS
``adaptive_kf``     the same with a random-walk Kalman filter (filterpy)
``oracle``          PRIVILEGED: ``adaptive_rls`` with a perfect estimator (``K_hat`` = the
                    true probe stiffness from ``info``)
``adaptive_lockin`` the same with the gated lock-in estimator
``adaptive_rls_ff`` beyond the paper (its future work): the paper's PI loop plus the predicted
                    velocity of the target trajectory fed forward (``gains_ff``)
``predictive_ff``   motion compensation after Yuen et al. 2010: the target height from the
                    force and the stiffness estimate, a Fourier-series EKF of its motion,
                    predicted across the loop delay and commanded (``gains_ff``)
``predictive_ff_lockin`` the same with the lock-in estimator
``clairvoyant``     PRIVILEGED: the task's limit (the exact future target trajectory)
``imaging_ff``      ``predictive_ff`` whose motion model comes from the imaging channel
                    (``sensor.imaging``), after Yuen et al. 2010's 3-D ultrasound servoing
``predictive_ff_ecg`` ``predictive_ff`` with its motion model's phase restarted at each R peak
                    of the ECG channel (``sensor.ecg``), after Bebek & Cavusoglu 2007
=================== ===========================================================================

The modules, one job each (every public name is imported here):

=============== ==================================================================================
``base``        :class:`Policy`, the base class; :func:`robot_lag_s`; the shared helpers
``adaptive``    the paper's controllers: ``fixed`` and the adaptive ones (``adaptive_*``), with
                the safeguards around the estimate (:class:`AdaptiveStiffness`)
``feedforward`` the motion-compensating ones (``predictive_ff*``, ``adaptive_rls_ff``) and the
                reference they rebuild (:class:`ReferenceTracker`)
``privileged``  ``oracle`` and ``clairvoyant`` (never ranked), :func:`centred_rate_limit`
``sensing``     the ones that read the imaging and ECG channels
``registry``    :data:`POLICIES` and :func:`make_policy`
=============== ==================================================================================
"""

from __future__ import annotations

from baselines.policies.adaptive import (
    AdaptiveKF,
    AdaptiveLockIn,
    AdaptiveRLSExp,
    AdaptiveStiffness,
    FixedGains,
    instrument_kwargs,
)
from baselines.policies.base import Policy, robot_lag_s
from baselines.policies.feedforward import (
    AdaptiveFeedForward,
    PredictiveFeedForward,
    PredictiveLockIn,
    ReferenceTracker,
)
from baselines.policies.privileged import Clairvoyant, Oracle, centred_rate_limit
from baselines.policies.registry import POLICIES, make_policy
from baselines.policies.sensing import EcgGatedFeedForward, ImagingFeedForward

__all__ = [
    "Policy",
    "make_policy",
    "POLICIES",
    "FixedGains",
    "AdaptiveStiffness",
    "AdaptiveRLSExp",
    "AdaptiveKF",
    "AdaptiveLockIn",
    "instrument_kwargs",
    "robot_lag_s",
    "ReferenceTracker",
    "PredictiveFeedForward",
    "AdaptiveFeedForward",
    "PredictiveLockIn",
    "ImagingFeedForward",
    "EcgGatedFeedForward",
    "Oracle",
    "Clairvoyant",
    "centred_rate_limit",
]
