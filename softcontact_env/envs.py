"""Gymnasium environments: :class:`SoftContactEnv` (one environment, either backend) and
:class:`SoftContactVectorEnv` (the batched reduced backend as a native ``VectorEnv``)."""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from softcontact_env.backends.reduced import Backend, ReducedBackend
from softcontact_env.config import ScenarioConfig, load_scenario
from softcontact_env.task import ACTION_MODES

__all__ = [
    "SoftContactEnv",
    "SoftContactVectorEnv",
    "make_backend",
    "make_vector_env",
    "resolve_scenario",
    "BACKENDS",
    "DEFAULT_BACKEND",
    "resolve_autoreset_mode",
]

BACKENDS = ("reduced", "pybullet")
#: the backend of ``gym.make(ID)`` and of ``gym.make_vec(ID)`` in every vectorization mode
#: (the IDs ``SoftContact/<Name>-Reduced-v0`` and ``-Arm-v0`` fix their own)
DEFAULT_BACKEND = "pybullet"


def resolve_autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    """Gymnasium's :class:`~gymnasium.vector.AutoresetMode` from itself, its value
    (``"NextStep"``, ``"SameStep"``, ``"Disabled"``) or its name in any case (``"same_step"``).

    Raises
    ------
    ValueError
        ``autoreset_mode`` names no mode.
    """
    if isinstance(mode, AutoresetMode):
        return mode
    if isinstance(mode, str):
        for member in AutoresetMode:
            if mode in (member.value, member.name) or mode.upper() == member.name:
                return member
    names = [m.name for m in AutoresetMode]
    raise ValueError(f"autoreset_mode={mode!r}: must be an AutoresetMode or one of {names}")


def resolve_scenario(
    scenario: str | ScenarioConfig,
    overrides: Mapping[str, Any] | None,
    force_desired_n: float | None,
    duration_s: float | None,
    decision_ticks: int | None,
) -> ScenarioConfig:
    """The scenario with the env's typed keyword arguments and dotted ``overrides`` applied."""
    typed = {
        "task.force_desired_n": force_desired_n,
        "task.duration_s": duration_s,
        "task.decision_ticks": decision_ticks,
    }
    changes = {k: v for k, v in typed.items() if v is not None}
    if overrides:
        if not isinstance(overrides, Mapping):
            raise ValueError(f"overrides={overrides!r}: must be a mapping of dotted keys")
        for key in overrides:
            if not isinstance(key, str):
                raise ValueError(f"overrides: key {key!r} must be a dotted string like 'task.dt_s'")
        changes.update(overrides)
    return load_scenario(scenario, **changes)


def make_backend(
    scenario: ScenarioConfig,
    backend: str,
    n_envs: int,
    action_mode: str,
    render_mode: str | None = None,
    backend_options: Mapping[str, Any] | None = None,
    step_path: str = "auto",
) -> Backend:
    """Construct the named backend for ``n_envs`` environments; ``backend_options`` are the
    PyBullet backend's keyword arguments (``solver_iterations``, ``jacobian_every``, ...;
    see :class:`softcontact_env.backends.pybullet.PyBulletBackend`); ``step_path`` the
    step's path (:data:`softcontact_env.backends.paths.STEP_PATHS`)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: must be one of {BACKENDS}")
    if action_mode not in ACTION_MODES:
        raise ValueError(f"action_mode={action_mode!r}: must be one of {ACTION_MODES}")
    options = dict(backend_options or {})
    if backend == "reduced":
        if render_mode is not None:
            raise ValueError(
                f"render_mode={render_mode!r}: the reduced backend has nothing to show "
                "(it advertises no render modes); render with backend='pybullet'"
            )
        if options:
            raise ValueError(
                f"backend_options={options!r}: the reduced backend takes none "
                "(its robot is set in the scenario's robot section)"
            )
        return ReducedBackend(scenario, n_envs, action_mode, step_path=step_path)
    if n_envs != 1:
        raise ValueError(
            f"num_envs={n_envs}: the pybullet backend runs one environment per "
            "physics client; use gymnasium's AsyncVectorEnv or SB3's SubprocVecEnv"
        )
    from softcontact_env.backends.pybullet import PyBulletBackend

    allowed = set(inspect.signature(PyBulletBackend).parameters) - {
        "scenario",
        "n_envs",
        "action_mode",
        "render_mode",
        "step_path",
    }
    for key in options:
        if key not in allowed:
            raise ValueError(f"backend_options.{key}: not an option (one of {sorted(allowed)})")
    return PyBulletBackend(
        scenario, action_mode=action_mode, render_mode=render_mode, step_path=step_path, **options
    )


_DOC_TABLE = """
    ## Description
    A tool carrying a stiffness probe presses on a soft surface with stiffness patches and
    tracks a desired normal force ``F_d`` while sliding along a path; the surface may pulsate.
    A 1 kHz inner loop runs the paper's PI admittance law (``softcontact_env.task``); the agent
    schedules its gains every ``decision_ticks`` ticks (default 20 = 50 Hz).

    ## Action space
    ``Box(-1, 1, (3,))`` (``action_mode="gains"``) or ``(4,)`` (``"gains_ff"``):

    | index | meaning | unit | mapping |
    |---|---|---|---|
    | 0 | probe stiffness estimate ``K_hat`` (compliance ``C = 1/(c K_hat)``, ``c = R/r``) | N/m | log-uniform over ``task.stiffness_range_n_per_m`` |
    | 1 | multiplier of the nominal ``K_P`` | - | log-uniform over ``task.gain_multiplier_range`` |
    | 2 | multiplier of the nominal ``K_I`` | - | same |
    | 3 | feed-forward normal velocity (``gains_ff`` only) | m/s | linear over ``+/- task.ff_velocity_limit_m_s`` |

    A constant action is the paper's fixed-gain controller. Out-of-range actions are clipped;
    a non-finite action raises ``ValueError`` and changes nothing.

    ## Observation space
    ``Box`` of ``float32``, shape ``(5 + A + 2 T,)`` (A = action size, T = ticks per step):

    | index | observation | unit |
    |---|---|---|
    | 0 | low-passed (8 Hz FIR) sensor normal force ``F`` | N |
    | 1 | force error ``F_d - F`` | N |
    | 2 | integral of the force error since reset | N s |
    | 3 | raw sensor normal force | N |
    | 4 | tool normal velocity (+ away from the tissue) | m/s |
    | 5 .. 5+A-1 | the last action | - |
    | next T | band-passed probe shaft displacement, every tick of the step | m |
    | next T | band-passed sensor force, every tick of the step | N |

    Everything a real robot measures, nothing else: the ground truth is in ``info``.

    Optional sensing channels (``sensor.imaging``, ``sensor.ecg``; off by default) append
    components after these, in this order, and never reorder them (an agent of the plain
    layout reads its part; ``env.unwrapped.obs_layout`` names every slice):

    | name | observation | unit |
    |---|---|---|
    | ``imaging_height`` | the last imaging frame that arrived: the surface height under the tool at the frame's time, with the frame's noise | m |
    | ``imaging_age`` | how long ago that frame was taken (latency + time since it arrived) | s |
    | ``ecg_since_r`` | time since the last R peak the ECG detector has reported | s |
    | ``ecg_rr`` | the last reported RR interval (0 before two peaks) | s |

    ## Rewards
    Per step, ``reward = reward_tracking + reward_overshoot + reward_action_rate +
    reward_unsafe`` (each in ``info``), aligned with what the leaderboard ranks (the force
    RMSE from first contact + 1 s, ``softcontact_env.metrics``):

    * tracking: ``-mean_k s_k min(((F_d - F_true,k) / F_d)^2, 1)`` over the step's ticks, with
      ``s_k = 0`` in the settle window (1 s from the first tick with force, the part the RMSE
      leaves out) and 1 elsewhere. Over an episode: the RMSE window's squared error, plus 1
      per tick of approach (no force yet), so that never touching is never better than
      tracking;
    * overshoot: ``-w_o mean max(0, F_true - F_d - tol) / F_d``;
    * action rate (the chatter term: the gain changes that make the > 5 Hz ripple):
      ``-w_a mean (a - a_prev)^2``;
    * unsafe: ``-(w_u + steps not played)`` on the step that ends the episode unsafely (each
      step left is worth at most -1 of tracking: ending an episode early never pays).

    ## Episode end
    Terminated (``info["unsafe"] = True``) when the true force exceeds ``task.force_max_n``
    (15 N), when contact is lost for longer than ``task.contact_loss_timeout_s`` (0.25 s) after
    first contact, or when the state is not finite. Truncated after ``task.duration_s``.

    ## Info
    ``force`` (sensor, N), ``force_filtered``, ``force_true``, ``force_desired``,
    ``stiffness_tool_true`` / ``stiffness_probe_true`` (local dF/dd, N/m),
    ``surface_position`` (m), ``indentation`` (m, tool), ``tool_position``,
    ``lateral_position`` (m along the path), ``time`` (s), ``in_contact``, ``unsafe`` (+ its
    cause), ``reward_<term>``, and per-tick traces ``*_ticks`` of shape (T,), among them
    ``probe_shaft_ticks``: the measured (unfiltered) probe shaft displacement, m, and
    ``tool_position_ticks``: the tool face's height along the normal, m. ``reset``
    returns the same keys (the state at time 0, nothing touched yet); the episode's tissue and
    motion are ``env.unwrapped.tissue_config`` and ``motion_config``.

    ## Rendering
    The pybullet backend advertises ``"rgb_array"``, and ``"human"`` (PyBullet's GUI) where a
    display is available (on Linux: ``DISPLAY`` is set); ``render_mode="human"`` without one
    raises ``ValueError`` before PyBullet connects. The reduced backend has nothing to show: it
    advertises no render mode and refuses ``render_mode``.

    ## Arguments
    | argument | default | meaning |
    |---|---|---|
    | ``scenario`` | per ID | shipped name (``"static_cubes"``) or path to a YAML file |
    | ``backend`` | ``"pybullet"`` | ``"pybullet"`` (KUKA iiwa) or ``"reduced"`` (1-DOF, fast) |
    | ``action_mode`` | ``"gains"`` | ``"gains"`` or ``"gains_ff"`` |
    | ``force_desired_n`` | scenario (5 N) | desired force, N |
    | ``duration_s`` | scenario | episode length, s (the env truncates itself; no ``TimeLimit`` needed) |
    | ``decision_ticks`` | scenario (20) | 1 kHz ticks per agent step |
    | ``overrides`` | ``None`` | any config field by dotted key, e.g. ``{"sensor.noise_std_n": 0.0}`` |
    | ``render_mode`` | ``None`` | ``"rgb_array"`` or ``"human"`` (pybullet backend; ``"human"`` needs a display) |
    | ``backend_options`` | ``None`` | the PyBullet backend's settings, e.g. ``{"solver_iterations": 50}`` |
    | ``step_path`` | ``"auto"`` | how a step is computed, the same numbers bit for bit on every path: ``"auto"`` (the fastest that runs here), ``"reference"`` (the batched numpy loop every fast path is checked against; ``"auto"`` beyond the reduced backend's 256 environments, or where the command latency is shorter than the step), ``"float"`` (N = 1 in plain floats), ``"compiled"`` (numba kernels; ``ValueError`` where they cannot run). The choice and its reason: ``env.unwrapped.sim.step_path``, ``env.unwrapped.sim.step_path_reason`` |

    ## Version history
    * v0: initial release.
"""


def _first(info: dict[str, np.ndarray]) -> dict[str, Any]:
    """Environment 0's entries of a batched info: Python scalars, ``(T,)`` arrays for traces."""
    return {k: (v[0].item() if v.ndim == 1 else v[0]) for k, v in info.items()}


class _SimAccess:
    """What policies read off an env: its action mapping and observation layout."""

    sim: Backend

    @property
    def mapper(self):
        """The action mapping (``mapper.from_params(K_hat, kp_mult, ki_mult)`` builds actions)."""
        return self.sim.mapper

    @property
    def obs_layout(self) -> dict[str, slice]:
        """Slices of the observation vector by name (``"probe_force"``, ...)."""
        return self.sim.task.layout


class SoftContactEnv(_SimAccess, gym.Env):
    __doc__ = "Force tracking on soft, moving tissue with a stiffness probe." + _DOC_TABLE

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 50}

    def __init__(
        self,
        scenario: str | ScenarioConfig = "static_cubes",
        backend: str = DEFAULT_BACKEND,
        action_mode: str = "gains",
        force_desired_n: float | None = None,
        duration_s: float | None = None,
        decision_ticks: int | None = None,
        overrides: Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        backend_options: Mapping[str, Any] | None = None,
        step_path: str = "auto",
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r}: must be one of "
                f"{self.metadata['render_modes']} or None"
            )
        self.scenario = resolve_scenario(
            scenario, overrides, force_desired_n, duration_s, decision_ticks
        )
        self.render_mode = render_mode
        self.backend_name = backend
        self.sim = make_backend(
            self.scenario, backend, 1, action_mode, render_mode, backend_options, step_path
        )
        self.action_space = self.sim.mapper.space
        self.observation_space = self.sim.task.observation_space
        self.metadata = {
            **self.metadata,
            # what this backend can show here (check_env makes an env for each of them)
            "render_modes": list(getattr(self.sim, "render_modes", ())),
            "render_fps": int(round(1.0 / self.scenario.task.step_dt_s)),
        }

    @property
    def tissue_config(self):
        """The tissue of the current episode (:class:`~softcontact_env.config.TissueConfig`;
        drawn at reset for procedural scenarios)."""
        return self.sim.tissue_configs[0]

    @property
    def motion_config(self):
        """The surface motion of the current episode (:class:`~softcontact_env.config.MotionConfig`)."""
        return self.sim.motion_configs[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = self.sim.reset(0, self.np_random)
        self._has_reset = True
        return obs, _first(self.sim.reset_info())

    def step(self, action):
        if not getattr(self, "_has_reset", False):
            # the error gym.make's OrderEnforcing raises, for envs built directly too
            raise ResetNeeded("Cannot call env.step() before calling env.reset()")
        obs, reward, terminated, truncated, info = self.sim.step(action)
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), _first(info)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        render = getattr(self.sim, "render", None)
        if render is None:
            raise ValueError(f"backend={self.backend_name!r}: rendering needs the pybullet backend")
        return render()

    def close(self):
        close = getattr(self.sim, "close", None)
        if close is not None:
            close()
        super().close()


class SoftContactVectorEnv(_SimAccess, VectorEnv):
    __doc__ = (
        "The batched reduced backend as a native vector env (no subprocess per environment).\n\n"
        "    ``num_envs`` environments step in one call: up to ``ReducedBackend.ROWS_MAX`` (256)\n"
        "    as compiled single-environment rows, more in one set of numpy operations (the same\n"
        "    numbers bit for bit; ``python -m softcontact_env.perf reduced`` times both); sub-environment ``i``\n"
        "    equals ``SoftContactEnv(backend='reduced')`` reset with seed ``seed + i``.\n\n"
        "    ``autoreset_mode`` (gymnasium's ``AutoresetMode`` or its name; also\n"
        "    ``env.autoreset_mode`` and ``metadata['autoreset_mode']``) as gymnasium 1.x defines it:\n"
        "    ``NEXT_STEP`` (default): the step after an episode ends resets that sub-environment\n"
        "    (reward 0, not done, its reset info); ``SAME_STEP``: the step that ends an episode\n"
        "    returns the reset observation and reset info, the last observation in\n"
        "    ``info['final_obs']`` (object array, ``None`` where ``info['_final_obs']`` is False)\n"
        "    and the last step's info in ``info['final_info']`` (masked by ``_final_info`` and its\n"
        "    own ``_key`` masks); ``DISABLED``: no reset, ``reset(options={'reset_mask': done})``\n"
        "    resets the ended ones and stepping an ended one raises ``ResetNeeded``. Episode\n"
        "    statistics: ``gymnasium.wrappers.vector.RecordEpisodeStatistics`` (every mode).\n"
        + _DOC_TABLE
    )

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | ScenarioConfig = "static_cubes",
        backend: str = "reduced",
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        action_mode: str = "gains",
        force_desired_n: float | None = None,
        duration_s: float | None = None,
        decision_ticks: int | None = None,
        overrides: Mapping[str, Any] | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        step_path: str = "auto",
    ):
        if backend != "reduced":
            raise ValueError(
                f"backend={backend!r}: the native vector env runs the 'reduced' "
                "backend; for pybullet use vectorization_mode='async'"
            )
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r}: the reduced vector env does not render")
        self.autoreset_mode = resolve_autoreset_mode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.scenario = resolve_scenario(
            scenario, overrides, force_desired_n, duration_s, decision_ticks
        )
        self.sim = make_backend(self.scenario, backend, num_envs, action_mode, step_path=step_path)
        self.num_envs = self.sim.n_envs
        self.max_episode_steps = max_episode_steps
        self.single_action_space = self.sim.mapper.space
        self.single_observation_space = self.sim.task.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.render_mode = None
        self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._obs = np.zeros((self.num_envs, self.single_observation_space.shape[0]), np.float32)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"seed has {len(seeds)} entries: expected num_envs={self.num_envs}"
                )
        mask = None if options is None else options.get("reset_mask")
        for i in range(self.num_envs):
            if mask is not None and not mask[i]:
                continue
            if seeds[i] is not None:
                self._rngs[i], _ = seeding.np_random(seeds[i])
            self._obs[i] = self.sim.reset(i, self._rngs[i])
        if mask is None:
            self._needs_reset[:] = False
        else:  # the others keep their state (an ended one still resets, as in SyncVectorEnv)
            self._needs_reset[np.asarray(mask, bool)] = False
        # with a reset_mask the others keep running: only the reset ones report
        reported = np.ones(self.num_envs, bool) if mask is None else np.asarray(mask, bool)
        return self._obs.copy(), _masked(self.sim.reset_info(), reported)

    def step(self, actions):
        if self.autoreset_mode is AutoresetMode.DISABLED and self._needs_reset.any():
            ended = np.flatnonzero(self._needs_reset).tolist()
            raise ResetNeeded(
                f"sub-environments {ended}: their episodes ended and autoreset_mode=DISABLED; "
                "reset them with reset(options={'reset_mask': mask})"
            )
        # sub-environments about to be reset do not draw noise, so each one's generator sees
        # exactly what a single environment's would
        obs, reward, terminated, truncated, info = self.sim.step(actions, active=~self._needs_reset)
        if self.max_episode_steps is not None:
            truncated = truncated | (~terminated & (self.sim.step_count >= self.max_episode_steps))
        if self.autoreset_mode is AutoresetMode.SAME_STEP:
            return self._step_same(obs, reward, terminated, truncated, info)
        # NEXT_STEP autoreset: sub-environments that ended last step are reset now, and
        # report their reset info (as SyncVectorEnv does)
        resets = np.flatnonzero(self._needs_reset)
        for i in resets:
            obs[i] = self.sim.reset(i, self._rngs[i])
            reward[i] = 0.0
            terminated[i] = False
            truncated[i] = False
        if resets.size:
            fresh = self.sim.reset_info(resets)
            for key, value in info.items():
                value[resets] = fresh[key]
        self._needs_reset = terminated | truncated
        self._obs[:] = obs  # a partial reset returns the others' latest observations
        return obs, reward, terminated, truncated, _masked(info, np.ones(self.num_envs, bool))

    def _step_same(self, obs, reward, terminated, truncated, info):
        """SAME_STEP: the ended sub-environments reset now; their last observation and info
        go to ``final_obs`` / ``final_info`` (SyncVectorEnv's layout: an object array of
        observations, ``None`` elsewhere, and the batched info with its ``_key`` masks)."""
        done = terminated | truncated
        everyone = np.ones(self.num_envs, bool)
        ends = np.flatnonzero(done)
        extra: dict[str, Any] = {}
        if ends.size:
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in ends:
                final_obs[i] = obs[i].copy()
            final_info = _masked({k: v.copy() for k, v in info.items()}, done)
            for i in ends:
                obs[i] = self.sim.reset(i, self._rngs[i])
            fresh = self.sim.reset_info(ends)
            for key, value in info.items():
                value[ends] = fresh[key]
            extra = {
                "final_obs": final_obs,
                "_final_obs": done.copy(),
                "final_info": final_info,
                "_final_info": done.copy(),
            }
        self._needs_reset[:] = False
        self._obs[:] = obs
        return obs, reward, terminated, truncated, {**_masked(info, everyone), **extra}


def make_vector_env(
    num_envs: int = 1,
    backend: str = DEFAULT_BACKEND,
    autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    **kwargs: Any,
) -> VectorEnv:
    """The registered IDs' ``vector_entry_point`` (``gym.make_vec(ID, num_envs)``).

    Parameters
    ----------
    num_envs : int
        Number of sub-environments.
    backend : {"pybullet", "reduced"}
        :data:`DEFAULT_BACKEND` (the arm) unless the ID or the call says otherwise, the same
        default as ``gym.make``. ``"reduced"`` builds the native batched
        :class:`SoftContactVectorEnv`; ``"pybullet"`` builds gymnasium's ``SyncVectorEnv``
        of :class:`SoftContactEnv` arms (one physics client each, what
        ``vectorization_mode="sync"`` gives; ``"async"`` runs them in subprocesses).
    autoreset_mode : AutoresetMode or str
        Gymnasium's autoreset mode, for both backends.
    **kwargs
        :class:`SoftContactVectorEnv`'s (reduced) or :class:`SoftContactEnv`'s (pybullet)
        keyword arguments.

    Returns
    -------
    gymnasium.vector.VectorEnv
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}: must be one of {BACKENDS}")
    mode = resolve_autoreset_mode(autoreset_mode)
    if backend == "reduced":
        return SoftContactVectorEnv(
            num_envs=num_envs, backend=backend, autoreset_mode=mode, **kwargs
        )
    if int(num_envs) < 1:
        raise ValueError(f"num_envs={num_envs}: must be at least 1")
    if kwargs.pop("max_episode_steps", None) is not None:
        raise ValueError(
            "max_episode_steps: the arm ends its episodes after duration_s (pass duration_s)"
        )
    from gymnasium.vector import SyncVectorEnv

    def make() -> SoftContactEnv:
        return SoftContactEnv(backend=backend, **kwargs)

    return SyncVectorEnv([make] * int(num_envs), autoreset_mode=mode)


def _masked(info: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    """``info`` with gymnasium's vector-env masks: ``info["_key"]`` (num_envs,) bool marks the
    sub-environments whose ``info["key"]`` holds a value (like Sync/AsyncVectorEnv)."""
    out = {}
    names = _MASK_NAMES
    for key, value in info.items():
        out[key] = value
        name = names.get(key)
        if name is None:
            name = names[key] = f"_{key}"
        out[name] = mask.copy()
    return out


_MASK_NAMES: dict[str, str] = {}  # info key -> its mask's key
