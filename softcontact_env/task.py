"""The force-tracking task shared by both backends: action mapping, the admittance law, the
observation, the reward and the episode's end. Everything is batched over N environments.

The inner loop (1 kHz) is the paper's position-based admittance controller along the surface
normal, written in its incremental ("velocity") form, which is the paper's joint-control law
``dq = J^+ C dF`` integrated over time (and is bumpless when the gains are rescheduled)::

    e_k      = F_d - F_k                                  (F_k: low-passed sensor force, N)
    du_k     = K_P (e_k - e_{k-1}) + K_I e_k dt            (PI increment, N)
    dz_ref_k = -C du_k + v_ff dt,   C = 1 / (c K_hat)      (m; c = R / r, K_hat in N/m)

The reference is rate limited to ``max_speed_m_s`` and reaches the robot after the explicit
latency; the backend's robot then follows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from softcontact_env.config import ScenarioConfig

__all__ = [
    "ACTION_MODES",
    "REWARD_SETTLE_S",
    "ActionMapper",
    "AdmittanceController",
    "StepTrace",
    "ForceTrackingTask",
    "OBS_SCALARS",
    "obs_layout",
]

ACTION_MODES = ("gains", "gains_ff")
#: s after first contact the tracking reward leaves out: the leaderboard's default
#: ``settle_s`` (its RMSE window starts there, ``softcontact_env.metrics.force_metrics``)
REWARD_SETTLE_S = 1.0
OBS_SCALARS = (
    "force_filtered",
    "force_error",
    "force_error_integral",
    "force_raw",
    "tool_velocity",
)


class ActionMapper:
    """Maps the agent's action in ``[-1, 1]^3`` (or ``^4``) to controller parameters.

    ====== ============================== ========== ========================================
    index  meaning                        unit       mapping of ``a`` in [-1, 1]
    ====== ============================== ========== ========================================
    0      probe stiffness estimate K_hat N/m        log-uniform over ``stiffness_range``
    1      K_P multiplier                 --         log-uniform over ``gain_multiplier_range``
    2      K_I multiplier                 --         log-uniform over ``gain_multiplier_range``
    3      feed-forward normal velocity   m/s        linear over +/- ``ff_velocity_limit``
    ====== ============================== ========== ========================================

    Index 3 exists only with ``action_mode="gains_ff"``. Out-of-range actions are clipped; a
    non-finite action raises ``ValueError``.
    """

    def __init__(self, scenario: ScenarioConfig, action_mode: str = "gains"):
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode={action_mode!r}: must be one of {ACTION_MODES}")
        t = scenario.task
        self.mode = action_mode
        self.dim = 4 if action_mode == "gains_ff" else 3
        self._log_k = np.log(np.asarray(t.stiffness_range_n_per_m, dtype=float))
        self._log_g = np.log(np.asarray(t.gain_multiplier_range, dtype=float))
        self.kp_nominal = t.kp_nominal
        self.ki_nominal = t.ki_nominal
        self.ff_limit = t.ff_velocity_limit_m_s
        self.space = spaces.Box(-1.0, 1.0, shape=(self.dim,), dtype=np.float32)

    def check(self, action: np.ndarray, n_envs: int) -> np.ndarray:
        """Validate and clip a batch of actions, shape (N, dim) (or (dim,) for N = 1)."""
        a = np.asarray(action, dtype=float)
        if a.shape == (self.dim,) and n_envs == 1:
            a = a[None]
        if a.shape != (n_envs, self.dim):
            raise ValueError(
                f"action.shape={np.shape(action)}: expected ({n_envs}, {self.dim})"
                + (f" or ({self.dim},)" if n_envs == 1 else "")
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action={np.asarray(action).tolist()!r}: must be finite")
        return np.clip(a, -1.0, 1.0)

    def check_one(self, action: np.ndarray) -> tuple[np.ndarray, list[float]]:
        """:meth:`check` for one environment: the clipped action (1, dim) and the same as a
        list of floats."""
        a = np.asarray(action, dtype=float)
        if a.shape not in ((self.dim,), (1, self.dim)):
            return self.check(action, 1), []  # raises, naming the shape
        values = a.reshape(-1).tolist()
        if not all(map(math.isfinite, values)):
            self.check(action, 1)  # raises, naming the action
        # clip to [-1, 1]
        values = [min(max(v, -1.0), 1.0) for v in values]
        return np.array([values]), values

    @staticmethod
    def _lerp(log_range: np.ndarray, a: np.ndarray) -> np.ndarray:
        return np.exp(log_range[0] + (a + 1.0) * 0.5 * (log_range[1] - log_range[0]))

    def to_params_one(self, a: list[float]) -> tuple[float, float, float, float]:
        """:meth:`to_params` for one clipped action given as a list of floats, in floats,
        equal bit for bit (the same operations; one ``np.exp`` call for the three)."""
        (k0, k1), (g0, g1) = self._log_k.tolist(), self._log_g.tolist()
        args = [
            k0 + (a[0] + 1.0) * 0.5 * (k1 - k0),
            g0 + (a[1] + 1.0) * 0.5 * (g1 - g0),
            g0 + (a[2] + 1.0) * 0.5 * (g1 - g0),
        ]
        k_hat, gp, gi = np.exp(args).tolist()
        vff = self.ff_limit * a[3] if self.dim == 4 else 0.0
        return k_hat, self.kp_nominal * gp, self.ki_nominal * gi, vff

    def stiffness(self, a: np.ndarray) -> np.ndarray:
        return self._lerp(self._log_k, a)

    def to_params(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(K_hat N/m, K_P, K_I 1/s, v_ff m/s)`` for clipped actions of shape (N, dim)."""
        k_hat = self._lerp(self._log_k, a[:, 0])
        kp = self.kp_nominal * self._lerp(self._log_g, a[:, 1])
        ki = self.ki_nominal * self._lerp(self._log_g, a[:, 2])
        vff = self.ff_limit * a[:, 3] if self.dim == 4 else np.zeros(a.shape[0])
        return k_hat, kp, ki, vff

    def from_params(
        self, k_hat: float, kp_mult: float = 1.0, ki_mult: float = 1.0, vff_m_s: float = 0.0
    ) -> np.ndarray:
        """The action that selects the given parameters (inverse of :meth:`to_params`), clipped."""

        def inv(log_range: np.ndarray, v: float) -> float:
            return 2.0 * (np.log(v) - log_range[0]) / (log_range[1] - log_range[0]) - 1.0

        a = [inv(self._log_k, k_hat), inv(self._log_g, kp_mult), inv(self._log_g, ki_mult)]
        if self.dim == 4:
            a.append(vff_m_s / self.ff_limit if self.ff_limit else 0.0)
        return np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0)


class AdmittanceController:
    """The paper's PI admittance law in incremental form (see the module docstring), batched."""

    def __init__(self, n_envs: int, scenario: ScenarioConfig):
        self.n_envs = n_envs
        self.dt = scenario.task.dt_s
        self.c = scenario.stiffness_scale
        self.force_desired = scenario.task.force_desired_n
        self.max_step = scenario.robot.max_speed_m_s * self.dt
        self.error_prev = np.full(n_envs, self.force_desired)
        self.reference_m = np.zeros(n_envs)

    def reset(self, i: int, reference_m: float) -> None:
        self.error_prev[i] = self.force_desired
        self.reference_m[i] = reference_m

    def set_gains(self, k_hat: np.ndarray, kp: np.ndarray, ki: np.ndarray, vff: np.ndarray) -> None:
        """Schedule new gains (held for the coming ticks)."""
        # C = 1 / (c K_hat): compliance used to turn the force increment into a position one
        compliance = 1.0 / (self.c * k_hat)
        self._ckp = compliance * kp
        self._ckidt = compliance * ki * self.dt
        self._ffdt = vff * self.dt

    def _increment(self, e, e_prev, ckp, ckidt, ffdt) -> np.ndarray:
        # dz = -C (K_P (e_k - e_{k-1}) + K_I e_k dt) + v_ff dt, limited to max_speed * dt
        dz = ffdt - ckp * (e - e_prev) - ckidt * e
        return np.minimum(np.maximum(dz, -self.max_step), self.max_step)

    def tick(self, force_n: np.ndarray) -> np.ndarray:
        """One 1 kHz update from the low-passed force (N); returns the new reference (m)."""
        # e_k = F_d - F_k
        e = self.force_desired - force_n
        dz = self._increment(e, self.error_prev, self._ckp, self._ckidt, self._ffdt)
        self.error_prev = e
        self.reference_m = self.reference_m + dz
        return self.reference_m

    def run_one(self, force_n: list[float]) -> list[float]:
        """:meth:`run` for one environment in plain floats, after :meth:`set_gains` with
        floats: the low-passed forces ``force_n`` (N) of a step in, its references (m) out,
        equal bit for bit."""
        fd, top, ckp, ckidt, ffdt = (
            self.force_desired,
            self.max_step,
            self._ckp,
            self._ckidt,
            self._ffdt,
        )
        e_prev, z = float(self.error_prev[0]), float(self.reference_m[0])
        out = []
        for f in force_n:
            # e_k = F_d - F_k; the increment as in _increment; z_k = z_{k-1} + dz_k
            e = fd - f
            z = z + min(max(ffdt - ckp * (e - e_prev) - ckidt * e, -top), top)
            out.append(z)
            e_prev = e
        self.error_prev[0], self.reference_m[0] = e_prev, z
        return out

    def run(self, force_n: np.ndarray) -> np.ndarray:
        """T updates at once from the low-passed forces ``force_n`` (N, T), N; returns the T
        references (N, T), m -- equal to T calls of :meth:`tick` bit for bit. Possible because
        the law's increment depends only on the measured forces, not on the reference."""
        e = self.force_desired - force_n
        e_prev = np.concatenate((self.error_prev[:, None], e[:, :-1]), axis=1)
        dz = self._increment(
            e, e_prev, self._ckp[:, None], self._ckidt[:, None], self._ffdt[:, None]
        )
        # z_k = z_{k-1} + dz_k, summed in the same order as tick by tick
        z = np.cumsum(np.concatenate((self.reference_m[:, None], dz), axis=1), axis=1)[:, 1:]
        self.error_prev = e[:, -1].copy()
        self.reference_m = z[:, -1].copy()
        return z


@dataclass
class StepTrace:
    """Per-tick signals of one step for N environments, each shape (N, T). SI units."""

    force_true: np.ndarray  # N, tool + probe
    force_raw: np.ndarray  # N, sensor reading
    force_filtered: np.ndarray  # N, control-channel low-pass
    stiffness_tool: np.ndarray  # N/m, dF/dd of the tool
    stiffness_probe: np.ndarray  # N/m, dF/dd of the probe tip
    surface_position: np.ndarray  # m
    indentation: np.ndarray  # m, of the tool face
    tool_position: np.ndarray  # m, normal height of the tool face
    tool_velocity: np.ndarray  # m/s
    probe_displacement: np.ndarray  # m, band-passed measured protrusion
    probe_force: np.ndarray  # N, band-passed sensor force
    lateral_position: np.ndarray  # m, distance travelled along the path

    @classmethod
    def empty(cls, n: int, t: int) -> StepTrace:
        # stored tick-major (T, N) so the 1 kHz loop writes contiguous rows; the fields are
        # (N, T) views of that storage
        buf = np.zeros((12, t, n))
        return cls(*(b.T for b in buf))


def obs_layout(action_dim: int, ticks: int) -> dict[str, slice]:
    """Where each observation component sits in the observation vector (see the env docs)."""
    a0 = len(OBS_SCALARS)
    names = {name: slice(i, i + 1) for i, name in enumerate(OBS_SCALARS)}
    names["last_action"] = slice(a0, a0 + action_dim)
    names["probe_displacement"] = slice(a0 + action_dim, a0 + action_dim + ticks)
    names["probe_force"] = slice(a0 + action_dim + ticks, a0 + action_dim + 2 * ticks)
    return names


class ForceTrackingTask:
    """Observation, reward and termination of the force-tracking task (batched)."""

    def __init__(
        self,
        scenario: ScenarioConfig,
        mapper: ActionMapper,
        sensor_bound_n: float,
        probe_gain_bound: float,
        control_gain_bound: float,
    ):
        self.scenario = scenario
        t = scenario.task
        self.t = t
        self.mapper = mapper
        T = t.decision_ticks
        fb = sensor_bound_n if np.isfinite(sensor_bound_n) else 1e3 * t.force_max_n
        flp = fb * control_gain_bound
        disp = probe_gain_bound * (scenario.probe.protrusion_m + scenario.probe.amplitude_m)
        vb = 10.0 * (scenario.robot.max_speed_m_s + t.ff_velocity_limit_m_s)
        high = np.concatenate(
            [
                [flp, flp + t.force_desired_n, (flp + t.force_desired_n) * t.episode_s, fb, vb],
                np.ones(mapper.dim),
                np.full(T, max(disp, 1e-9)),
                np.full(T, fb * probe_gain_bound),
            ]
        ).astype(np.float32)
        self.obs_high = high
        self._obs_high64 = high.astype(float)
        self._obs_low64 = -self._obs_high64
        self.layout = obs_layout(mapper.dim, T)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.obs_dim = high.size
        #: the size of the observation the step computes; :meth:`extend` appends channels
        #: read after it (the sensing channels), whose bounds are ``_extra_high``
        self.core_dim = high.size
        self._extra_high = np.zeros(0)

    def extend(self, names: tuple[str, ...], high: np.ndarray) -> None:
        """Append observation components ``names`` with bounds ``+-high`` after the core ones
        (the layout is extended, never reordered: an agent of the core layout reads its part)."""
        start = self.obs_dim
        for j, name in enumerate(names):
            self.layout[name] = slice(start + j, start + j + 1)
        self._extra_high = np.concatenate([self._extra_high, np.asarray(high, dtype=float)])
        full = np.concatenate([self.obs_high, np.asarray(high, dtype=np.float32)])
        self.obs_high = full.astype(np.float32)
        self.observation_space = spaces.Box(-self.obs_high, self.obs_high, dtype=np.float32)
        self.obs_dim = self.obs_high.size

    def clip_extra(self, values: np.ndarray) -> np.ndarray:
        """Extended components (N, obs_dim - core_dim) as the observation holds them: finite
        (else 0), inside their bounds, float32."""
        v = np.where(np.isfinite(values), values, 0.0)
        return np.minimum(np.maximum(v, -self._extra_high), self._extra_high).astype(np.float32)

    # -- observation -----------------------------------------------------------------------
    def observe(
        self, trace: StepTrace, error_integral: np.ndarray, last_action: np.ndarray
    ) -> np.ndarray:
        """Observation (N, obs_dim), float32, finite and inside the Box."""
        f = trace.force_filtered[:, -1]
        obs = np.concatenate(
            [
                f[:, None],
                (self.t.force_desired_n - f)[:, None],
                error_integral[:, None],
                trace.force_raw[:, -1:],
                trace.tool_velocity[:, -1:],
                last_action,
                trace.probe_displacement,
                trace.probe_force,
            ],
            axis=1,
        )
        # non-finite entries (a diverged state) read 0; the rest clipped into the Box
        obs = np.where(np.isfinite(obs), obs, 0.0)
        return np.minimum(np.maximum(obs, self._obs_low64), self._obs_high64).astype(np.float32)

    def initial_observation(self, n: int, last_action: np.ndarray) -> np.ndarray:
        T = self.t.decision_ticks
        trace = StepTrace.empty(n, T)
        return self.observe(trace, np.zeros(n), last_action)

    # -- reward ----------------------------------------------------------------------------
    def scored_ticks(
        self,
        times_s: np.ndarray,
        first_contact_s: np.ndarray,
        scored_from_s: np.ndarray | None = None,
    ) -> np.ndarray:
        """Which ticks the tracking term scores, shape (N, T): all but the settle window
        ``[t_c, t_c + REWARD_SETTLE_S)`` after the first contact ``t_c`` (s; inf before it),
        the window the leaderboard's RMSE leaves out too (half a tick of slack for rounding).
        ``scored_from_s`` (N,) (two passes: pass 2's start ``t_p``, inf before it is known)
        moves the window's end: ``[t_c, t_p + REWARD_SETTLE_S)`` is left out."""
        t_c = first_contact_s[:, None]
        t_p = t_c if scored_from_s is None else scored_from_s[:, None]
        return (times_s < t_c) | (times_s >= t_p + (REWARD_SETTLE_S - 0.5 * self.t.dt_s))

    def reward_terms(
        self,
        trace: StepTrace,
        action: np.ndarray,
        last_action: np.ndarray,
        unsafe: np.ndarray,
        scored: np.ndarray,
        steps_left: np.ndarray,
    ) -> dict[str, np.ndarray]:
        """Each term of the reward, shape (N,); the reward is their sum.

        * ``tracking``: ``-mean_k s_k min(((F_d - F_k) / F_d)^2, 1)`` over the step's ticks
          (true force); ``s_k`` (``scored``, :meth:`scored_ticks`) is 0 in the settle window
          after first contact, 1 elsewhere: summed over an episode, the squared error over the
          leaderboard's RMSE window, plus 1 per tick of approach (no force yet: the worst
          score, so never touching is never better than tracking);
        * ``overshoot``: ``-w_o mean_k max(0, F_k - F_d - tol) / F_d``;
        * ``action_rate``: ``-w_a mean_i (a_i - a_prev_i)^2``, the chatter term: gain changes
          from one 50 Hz step to the next are what the > 5 Hz ripple metric sees beyond the
          probe's own ripple;
        * ``unsafe``: ``-(w_u + steps_left)`` on the step that ends the episode as unsafe (the
          steps not played, each worth at most -1 of tracking: ending early never pays),
          else 0.
        """
        t = self.t
        # a non-finite force (diverged state) counts as 10 F_max (forces are never negative)
        f = trace.force_true
        f = np.where(np.isfinite(f), f, t.force_max_n * 10)
        fd = t.force_desired_n
        # d_k = (F_d - F_k) / F_d, scored as min(d_k^2, 1) outside the settle window
        d = (fd - f) / fd
        err2 = np.where(scored, np.minimum(d * d, 1.0), 0.0)
        return {
            "tracking": -err2.mean(axis=1),
            "overshoot": -t.weight_overshoot
            * np.maximum(f - fd - t.overshoot_tolerance_n, 0.0).mean(axis=1)
            / fd,
            "action_rate": -t.weight_action_rate * ((action - last_action) ** 2).mean(axis=1),
            # -(w_u + steps not played) if unsafe, else 0
            "unsafe": -(t.weight_unsafe + steps_left) * unsafe.astype(float),
        }
