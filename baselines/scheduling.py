"""The scheduling variable of gain scheduling as an observation: a reference estimator's
probe-stiffness estimate and its uncertainty, computed from the observation's probe channel
for N environments at once.

Gain scheduling schedules the controller on a measured or estimated variable. The learned
agents of ``agents`` select ``K_hat`` themselves (action index 0); with
``observe_estimator`` set (``configs/training/agents.yaml``) they also see what the
reference policies schedule on, the output of one of :mod:`baselines.estimators` (the paper's
RLS, the lock-in, ...) run on the same probe samples the observation carries:

======== ================================================ ===========================
feature  meaning                                          range
======== ================================================ ===========================
0        the estimate as the action that selects it:      ``[-1, 1]``
         ``a_k = 2 (ln K - ln K_lo) / (ln K_hi - ln K_lo) - 1`` over the action's
         ``stiffness_range`` (``K`` below the range, a non-finite or non-positive
         estimate, and no estimate yet: -1; above it: +1)
1        its relative uncertainty, ``ln(sigma_K / K)``    ``[-12, 3]``
         (``sigma_K^2``: the estimator's ``stiffness_variance``, (N/m)^2; no usable
         estimate, or no variance: 3, the most uncertain)
======== ================================================ ===========================

``K`` is the estimator's stiffness plus the probe's inertia at its excitation frequency,
``m (2 pi f)^2``: the regression ``F = K d + D d'`` has no mass term, so the probe's own
inertia reads as a stiffness lower by that much (:class:`baselines.policies.AdaptiveStiffness`
adds it back the same way). Feature 0 is what ``adaptive_rls`` would select before its
safeguards (warm-up, residual gate, rate limit); an agent that copies it into its action 0
schedules on the estimate.

:class:`SchedulingFeatures` is the batched computation (one
:class:`baselines.estimators.RowBatch`, each row bit for bit its own estimator);
:class:`baselines.wrappers.StiffnessEstimate` appends it to a gymnasium env's observation,
``agents.features.VecSchedulingFeatures`` to an SB3 vector env's. :class:`MotionFeatures`
is the motion filter's prediction of the target trajectory (``observe_motion``).
"""

from __future__ import annotations

import numpy as np

from baselines.estimators import ESTIMATORS, make_estimator

__all__ = [
    "ESTIMATORS_OBSERVED",
    "FEATURE_NAMES",
    "FEATURE_LOW",
    "FEATURE_HIGH",
    "SchedulingFeatures",
]

#: the estimators whose output can be observed (those a RowBatch steps as one batch)
ESTIMATORS_OBSERVED = ("rls", "rls_exp", "kf", "lockin")

#: the appended features, in order
FEATURE_NAMES = ("k_hat_action", "k_hat_log_rel_std")
#: their bounds (the observation space's)
FEATURE_LOW = np.array([-1.0, -12.0], dtype=np.float32)
FEATURE_HIGH = np.array([1.0, 3.0], dtype=np.float32)


class SchedulingFeatures:
    """An estimator's ``K_hat`` and its uncertainty for ``n`` environments (see the module
    docstring).

    Parameters
    ----------
    scenario : softcontact_env.config.ScenarioConfig
        The scenario the envs run (the action's stiffness range, the probe, the tick).
    layout : dict of slices
        Where the probe channel sits in the observation (``env.unwrapped.obs_layout``).
    estimator : str
        One of :data:`ESTIMATORS_OBSERVED` (``rls``: the paper's).
    n : int
        Environments (rows).
    force_delay_s : float
        The force channel's delay behind the probe displacement, s
        (:func:`baselines.estimators.force_delay_s`: 0 on the reduced backend, one tick on the
        PyBullet arm); passed to the estimators that take it (the lock-in).
    """

    def __init__(self, scenario, layout: dict, estimator: str, n: int, force_delay_s: float = 0.0):
        import inspect

        from baselines.estimators import RowBatch

        if estimator not in ESTIMATORS_OBSERVED:
            raise ValueError(
                f"observe_estimator={estimator!r}: must be one of {ESTIMATORS_OBSERVED}"
            )
        if not (isinstance(n, int) and n >= 1):
            raise ValueError(f"n={n!r}: must be an int >= 1")
        kwargs = {}
        if "force_delay_s" in inspect.signature(ESTIMATORS[estimator]).parameters:
            kwargs["force_delay_s"] = float(force_delay_s)
        dt = scenario.task.dt_s
        self.estimator = estimator
        self.batch = RowBatch([make_estimator(estimator, dt, **kwargs) for _ in range(n)])
        self.n = n
        probe = scenario.probe
        # m (2 pi f)^2: the probe's inertia read as a stiffness deficit (N/m)
        self.inertia_n_per_m = probe.mass_kg * (2.0 * np.pi * probe.frequency_hz) ** 2
        self._log_k = np.log(np.asarray(scenario.task.stiffness_range_n_per_m, dtype=float))
        self._disp = layout["probe_displacement"]
        self._force = layout["probe_force"]

    def reset(self, rows=None) -> None:
        """Rows ``rows`` (indices; None: all) start over (a new episode)."""
        for i in range(self.n) if rows is None else rows:
            self.batch.rows[int(i)].reset()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Run the estimators on the probe samples of ``obs`` (n, obs_dim), one step's ticks
        in order, and return the features, shape (n, 2), float32."""
        obs = np.asarray(obs)
        if obs.ndim != 2 or obs.shape[0] != self.n:
            raise ValueError(f"obs.shape={obs.shape}: must be ({self.n}, obs_dim)")
        disp = obs[:, self._disp].astype(float)
        force = obs[:, self._force].astype(float)
        self.batch.step(disp, force)
        return self.features()

    def features(self) -> np.ndarray:
        """The features of the estimators' current state, shape (n, 2), float32."""
        with np.errstate(invalid="ignore", divide="ignore"):
            k = np.asarray(self.batch.stiffness, dtype=float) + self.inertia_n_per_m
            var = np.asarray(self.batch.stiffness_variance, dtype=float)
            ok = np.isfinite(k) & (k > 0)
            lo, hi = self._log_k
            # a_k = 2 (ln K - ln K_lo) / (ln K_hi - ln K_lo) - 1, clipped to [-1, 1]
            a_k = np.where(ok, 2.0 * (np.log(np.where(ok, k, 1.0)) - lo) / (hi - lo) - 1.0, -1.0)
            # ln(sigma_K / K) = 0.5 ln(sigma_K^2 / K^2)
            rel = np.where(ok & np.isfinite(var) & (var > 0), var / np.where(ok, k, 1.0) ** 2, 0.0)
            log_rel_std = np.where(rel > 0, 0.5 * np.log(np.where(rel > 0, rel, 1.0)), 3.0)
        out = np.stack([a_k, log_rel_std], axis=1)
        return np.clip(out, FEATURE_LOW, FEATURE_HIGH).astype(np.float32)


#: the motion features (:class:`MotionFeatures`), in order
MOTION_FEATURE_NAMES = ("target_offset", "motion_ahead", "motion_step", "trend", "predicting")
#: their bounds
MOTION_LOW = np.array([-5.0, -5.0, -5.0, -5.0, 0.0], dtype=np.float32)
MOTION_HIGH = np.array([5.0, 5.0, 5.0, 5.0, 1.0], dtype=np.float32)


class MotionFeatures:
    """The motion filter's prediction of the target trajectory, for one env: what
    :class:`baselines.policies.PredictiveFeedForward` (``predictive_ff``) knows of the
    tissue motion, with its reference tracker fed the actions that really ran (another
    controller's, e.g. a learned agent's: :meth:`PredictiveFeedForward.act_after`).

    Each step the policy rebuilds the commanded reference ``r`` from the sent actions, forms the
    target sample ``z*_n`` (where the force would have been ``F_d``) and updates its
    Fourier-series EKF (:class:`baselines.motion.FourierMotionEKF`, periodic part ``p``, trend
    slope ``s``). With ``h`` the step (s), ``v`` the feed-forward action's limit (m/s),
    ``T`` the loop's lead (command latency + robot lag, s) and ``A = h + T``:

    ================= ============================================== ===========
    feature           value                                          unit
    ================= ============================================== ===========
    ``target_offset`` ``(z*_n - r_n) / (h v)``: the velocity that    action of v
                      closes the gap to the latest target in a step
    ``motion_ahead``  ``(p(A) - p(0)) / (h v)``: the predicted       action of v
                      periodic motion until the command's step ends
    ``motion_step``   ``(p(A) - p(T)) / (h v)``: over the step the   action of v
                      command acts in
    ``trend``         ``s / v``                                      action of v
    ``predicting``    1 once the filter runs (in contact, after the  --
                      policy's warm-up), else 0 (and the rest 0)
    ================= ============================================== ===========

    each clipped to ``[-5, 5]``. ``predictive_ff``'s deadbeat feed-forward is linear in them:
    ``v_ff / v = g (target_offset + motion_ahead + w trend A / h) + (1 - g) motion_step``
    (``g`` its ``correction``, ``w`` its ``slope_weight``), clipped to [-1, 1].

    Parameters
    ----------
    env : gymnasium.Env
        The env it follows (``action_mode="gains_ff"``); the policy reads its scenario and,
        at each reset, its episode's tissue (as ``predictive_ff`` does).
    reference : str
        A :class:`PredictiveFeedForward` policy of :mod:`baselines.policies`
        (``predictive_ff``, ``predictive_ff_lockin``, ``adaptive_rls_ff``).
    """

    def __init__(self, env, reference: str = "predictive_ff"):
        from baselines.policies import PredictiveFeedForward, make_policy

        policy = make_policy(reference, env)  # raises ValueError naming it
        if not isinstance(policy, PredictiveFeedForward):
            raise ValueError(
                f"observe_motion={reference!r}: must be a motion-compensating policy "
                "(predictive_ff, predictive_ff_lockin, adaptive_rls_ff)"
            )
        self.policy = policy
        self.reference = reference
        self._scale = policy.step_dt * policy.mapper.ff_limit  # h v (m)
        self._v = policy.mapper.ff_limit
        #: the policy's proposed action after the last call (None before one)
        self.proposed: np.ndarray | None = None

    @property
    def estimator(self):
        """The policy's stiffness estimator (a :class:`baselines.estimators.RowBatch` row can
        stand in for it)."""
        return self.policy.estimator

    def reset(self, info: dict | None = None) -> None:
        self.policy.reset(info)

    def __call__(self, obs: np.ndarray, info: dict | None, sent) -> np.ndarray:
        """The features after the step that returned ``obs``, whose action was ``sent``
        (None at a reset; the action as the env applied it: clipped to [-1, 1]), shape (5,),
        float32."""
        # the reference's own action for the coming step (a residual agent's base)
        self.proposed = np.asarray(self.policy.act_after(obs, info, sent), dtype=np.float64)
        return self.features()

    def features(self) -> np.ndarray:
        p = self.policy
        out = np.zeros(5)
        if p.predicting and p.last_sample_m is not None:
            lead = p.latency_s + p.lag_s
            ahead = p.step_dt + lead
            m = p.motion
            out[0] = (p.last_sample_m - p.reference_m) / self._scale
            out[1] = (m.periodic_part(ahead) - m.periodic_part(0.0)) / self._scale
            out[2] = (m.periodic_part(ahead) - m.periodic_part(lead)) / self._scale
            out[3] = float(m.ekf.x[1, 0]) / self._v
            out[4] = 1.0
        out = np.where(np.isfinite(out), out, 0.0)
        return np.clip(out, MOTION_LOW, MOTION_HIGH).astype(np.float32)
