"""A trained agent as a plain policy object, like the reference policies of ``baselines``.

>>> from agents.policy import LearnedPolicy                      # doctest: +SKIP
>>> pol = LearnedPolicy(env, "results/agents/sac-seed0")          # doctest: +SKIP
>>> obs, info = env.reset(seed=0); pol.reset(info)                # doctest: +SKIP
>>> action = pol.act(obs, info)                                   # doctest: +SKIP

The observation is normalised with the statistics saved at training time
(``vecnormalize.npz``, loaded into an SB3 ``VecNormalize``), then the SB3 model acts
deterministically.

A run folder is treated as untrusted input: nothing in it is unpickled. The normalisation
statistics are plain arrays (``numpy.load`` with ``allow_pickle=False``); SB3 stores a few
objects in ``model.zip`` with cloudpickle (spaces, schedules, the policy class): they are
replaced by the ones rebuilt here from the environment and ``config.yaml`` (SB3's
``custom_objects``), so no pickled object is ever loaded; the network weights are read by
``torch.load(weights_only=True)``. Every malformed file raises ``ValueError`` naming it.
"""

from __future__ import annotations

import copy
import json
import zipfile
from pathlib import Path
from typing import Any, cast

import numpy as np
import yaml

__all__ = [
    "LearnedPolicy",
    "PREDICT_ROWS",
    "load_vecnormalize",
    "predict_rows",
    "read_run_config",
    "read_normalization",
]

#: the files a finished run folder holds (train.json is written last)
RUN_FILES = ("model.zip", "vecnormalize.npz", "config.yaml", "train.json")
#: rows of every model call (:func:`predict_rows`). torch's result for a row
#: depends on the batch's size (a 1-row and a 10-row call of the same input differ by up to
#: 3.6e-7 in the action) but, at one size, not on the other rows nor on the row's place
#: (tests/leaderboard/test_batched_eval.py::test_predict_rows_gives_a_row_the_same_action_alone_and_in_any_batch:
#: SAC, TD3, PPO and TQC, 1 and 4 stacked frames): one block size makes an agent act the
#: same alone and in a batched leaderboard cell
PREDICT_ROWS = 16
#: the arrays of vecnormalize.npz
NORM_KEYS = ("obs_mean", "obs_var", "obs_count", "clip_obs", "epsilon", "norm_obs")


#: the run configs read lately, by file (:func:`read_run_config`)
_RUN_CONFIGS: dict[tuple, dict] = {}


def read_run_config(run_dir: str | Path) -> dict:
    """The resolved hyperparameters in ``run_dir/config.yaml``; ``ValueError`` naming the file
    and what is wrong when it is not a ``softcontact-train`` config. (The same file -- path,
    modification time, size -- is parsed once: a leaderboard cell reads it once per seed.)"""
    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise ValueError(f"{path}: no such file (not a softcontact-train run)")
    stat = path.stat()
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if key not in _RUN_CONFIGS:
        hp = _parse_run_config(path)
        while len(_RUN_CONFIGS) >= 16:
            _RUN_CONFIGS.pop(next(iter(_RUN_CONFIGS)))
        _RUN_CONFIGS[key] = hp
    return copy.deepcopy(_RUN_CONFIGS[key])


def _parse_run_config(path: Path) -> dict:
    from agents.algos import ALGOS
    from softcontact_env.config.yaml_io import safe_load_bounded
    from softcontact_env.tools.io import read_bounded

    try:
        meta = safe_load_bounded(read_bounded(path, "config.yaml").decode("utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        why = getattr(exc, "problem", None) if isinstance(exc, yaml.YAMLError) else None
        detail = f": {why}" if why and "nested deeper" in why else ""
        raise ValueError(
            f"{path}: not a readable YAML file ({type(exc).__name__}{detail})"
        ) from None
    hp = meta.get("hyperparams") if isinstance(meta, dict) else None
    if not isinstance(hp, dict):
        raise ValueError(f"{path}: has no 'hyperparams' mapping")
    for key, tp in (("algo", str), ("seed", int), ("action_mode", str), ("policy", str)):
        if not isinstance(hp.get(key), tp) or isinstance(hp.get(key), bool):
            raise ValueError(f"{path}: hyperparams.{key}={hp.get(key)!r} is not a {tp.__name__}")
    if hp["algo"] not in ALGOS:
        raise ValueError(f"{path}: hyperparams.algo={hp['algo']!r} is not one of {ALGOS}")
    return hp


def read_normalization(path: str | Path, obs_dim: int) -> dict[str, np.ndarray]:
    """The observation statistics of ``vecnormalize.npz`` (no pickle), checked against the
    observation size ``obs_dim``; ``ValueError`` naming the file and what is wrong."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            stats = {k: np.asarray(data[k]) for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{path}: not a readable .npz of arrays ({exc})") from None
    missing = [k for k in NORM_KEYS if k not in stats]
    if missing:
        raise ValueError(f"{path}: no {missing[0]!r} array")
    for k in NORM_KEYS:
        if stats[k].dtype.kind not in "biuf" or not np.all(np.isfinite(stats[k])):
            raise ValueError(f"{path}: {k} must hold finite numbers")
    for k in ("obs_mean", "obs_var"):
        if stats[k].shape != (obs_dim,):
            raise ValueError(f"{path}: {k} has shape {stats[k].shape}, the env's is ({obs_dim},)")
    if np.any(stats["obs_var"] < 0) or not stats["clip_obs"] > 0 or not stats["epsilon"] > 0:
        raise ValueError(f"{path}: obs_var must be >= 0, clip_obs and epsilon > 0")
    return stats


def _vecnormalize(venv, stats: dict, training: bool):
    """An SB3 ``VecNormalize`` of the observations over ``venv`` holding a run's statistics
    (:func:`read_normalization`'s ``stats``); rewards are not normalised."""
    from stable_baselines3.common.vec_env import VecNormalize

    norm = VecNormalize(
        venv,
        training=training,
        norm_obs=bool(stats["norm_obs"]),
        norm_reward=False,
        clip_obs=float(stats["clip_obs"]),
        epsilon=float(stats["epsilon"]),
    )
    rms: Any = norm.obs_rms  # a RunningMeanStd (a dict only for dict observations)
    rms.mean = stats["obs_mean"].astype(np.float64)
    rms.var = stats["obs_var"].astype(np.float64)
    rms.count = float(stats["obs_count"])
    return norm


def load_vecnormalize(run_dir: str | Path, venv, training: bool = False):
    """An SB3 ``VecNormalize`` around ``venv`` with a run folder's observation statistics.

    ``softcontact-train`` saves the statistics as plain arrays (``vecnormalize.npz``: no
    pickle, so loading a run folder runs no code from it); SB3's ``VecNormalize.load`` reads
    only its own pickle. This builds the same normaliser from the arrays::

        from stable_baselines3 import PPO
        from stable_baselines3.common.evaluation import evaluate_policy
        from stable_baselines3.common.vec_env import DummyVecEnv
        from agents.policy import load_vecnormalize

        env = DummyVecEnv([lambda: gym.make("SoftContact/Cardiac-Reduced-v0")])
        venv = load_vecnormalize(run, env)
        model = PPO.load(f"{run}/model.zip")  # no env=: the bounds are the training scenario's
        mean_return, _ = evaluate_policy(model, venv, n_eval_episodes=5)

    Parameters
    ----------
    run_dir : str or Path
        A ``softcontact-train`` run folder (its ``vecnormalize.npz``).
    venv : stable_baselines3.common.vec_env.VecEnv
        The env to normalise; its observation size must be the statistics' (an agent trained
        with extra features or stacked frames needs the same wrappers, see
        :class:`LearnedPolicy`).
    training : bool
        Whether the statistics keep updating (``False``: evaluation, as the leaderboard).

    Returns
    -------
    stable_baselines3.common.vec_env.VecNormalize
        Observations normalised as in training (``norm_obs``, ``clip_obs``, ``epsilon`` and
        the running mean, variance and count of the file); rewards are not normalised (the
        file holds no return statistics: training them again starts from scratch).

    Raises
    ------
    ValueError
        ``run_dir`` is not a folder, or its ``vecnormalize.npz`` is missing, unreadable or
        does not fit ``venv``'s observation size (the message names the file and the field).
    """

    run = Path(run_dir)
    if not run.is_dir():
        raise ValueError(f"run_dir={str(run)!r}: no such run folder")
    path = run / "vecnormalize.npz"
    if not path.is_file():
        raise ValueError(f"{path}: no such file (not a softcontact-train run)")
    stats = read_normalization(path, int(np.prod(venv.observation_space.shape)))
    norm = _vecnormalize(venv, stats, training)
    return norm


def _constant(value: float):
    def schedule(_progress: float) -> float:
        return value

    return schedule


def _custom_objects(model_zip: Path, algo_cls, policy: str, env) -> dict:
    """Every object ``model.zip`` would unpickle, replaced by one rebuilt here (the policy
    class from its SB3 alias, the spaces from ``env``); ``ValueError`` on anything else."""
    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit

    try:
        with zipfile.ZipFile(model_zip) as z:
            data = json.loads(z.read("data").decode("utf-8"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise ValueError(f"{model_zip}: not a readable SB3 model ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{model_zip}: its 'data' entry is not a JSON object")
    if policy not in algo_cls.policy_aliases:
        raise ValueError(
            f"policy={policy!r}: must be one of {sorted(algo_cls.policy_aliases)} (SB3 aliases)"
        )
    known = {
        "policy_class": algo_cls.policy_aliases[policy],
        "observation_space": env.observation_space,
        "action_space": env.action_space,
        "lr_schedule": _constant(0.0),
        "clip_range": _constant(0.2),
        "train_freq": TrainFreq(1, TrainFrequencyUnit.STEP),
        # TQC stores it pickled; needed to train only (SB3's default: -action size)
        "target_entropy": -float(np.prod(env.action_space.shape)),
    }
    out = {}
    for key, value in data.items():
        if isinstance(value, dict) and ":serialized:" in value:
            # unknown pickled entries (buffers, noise, ...) are not needed to act
            out[key] = known.get(key)
    return out


#: the SB3 models loaded lately, by file and spaces (:func:`_load_model`)
_MODELS: dict[tuple, tuple] = {}
_MODELS_KEPT = 4


def _space_key(space) -> tuple:
    return (
        type(space).__name__,
        space.shape,
        str(space.dtype),
        np.asarray(space.low).tobytes(),
        np.asarray(space.high).tobytes(),
    )


def _load_model(model_zip: Path, algo_cls, algo: str, policy: str, view):
    """``algo_cls.load(model_zip)`` for the spaces of ``view``, and the file's ``stat``
    (``ValueError`` naming the file if it cannot be loaded): the same file (path,
    modification time, size) on the same spaces loads once, and the :class:`LearnedPolicy`
    instances made from it share the model (they only predict; a leaderboard cell builds
    one per seed). The last :data:`_MODELS_KEPT` are kept."""
    stat = model_zip.stat()
    key = (
        str(model_zip.resolve()),
        stat.st_mtime_ns,
        stat.st_size,
        algo_cls.__name__,
        policy,
        _space_key(view.observation_space),
        _space_key(view.action_space),
    )
    hit = _MODELS.get(key)
    if hit is None:
        custom = _custom_objects(model_zip, algo_cls, policy, view)
        try:
            model = algo_cls.load(model_zip, device="cpu", custom_objects=custom)
        except Exception as exc:  # torch / SB3 raise many types on a corrupt or foreign file
            msg = " ".join(str(exc).split())[:300]
            raise ValueError(
                f"{model_zip}: cannot be loaded as a {algo} model ({type(exc).__name__}: {msg})"
            ) from None
        _eval_mode_once(model.policy)
        while len(_MODELS) >= _MODELS_KEPT:
            _MODELS.pop(next(iter(_MODELS)))
        hit = _MODELS[key] = (model, stat)
    return hit


def _eval_mode_once(policy) -> None:
    """Put an SB3 policy in eval mode once: SB3's ``predict`` sets it again on every call
    (``set_training_mode(False)``, a walk over every torch module, about a third of a
    cell's model call); here that call is skipped while the policy is already in eval mode
    (a loaded model only predicts). ``set_training_mode(True)`` still works."""
    policy.set_training_mode(False)
    policy.set_training_mode = _EvalModeOnce(policy, policy.set_training_mode)


class _SpaceView:
    """A vector env's stand-in with another observation space (the model's, with the
    features appended): only its spaces and ``num_envs`` are read."""

    def __init__(self, venv, observation_space):
        self.venv = venv
        self.observation_space = observation_space
        self.action_space = venv.action_space
        self.num_envs = venv.num_envs
        self.render_mode = None

    def __getattr__(self, name):
        return getattr(self.venv, name)


class _EvalModeOnce:
    """A policy's ``set_training_mode`` that skips ``False`` while the policy is in eval mode
    (a module-level class, so that the policy still pickles and deep-copies)."""

    def __init__(self, policy, original):
        self.policy, self.original = policy, original

    def __call__(self, mode: bool) -> None:
        if mode or self.policy.training:
            self.original(mode)


def predict_rows(model, x: np.ndarray) -> np.ndarray:
    """An SB3 model's deterministic actions for the inputs ``x`` (n, D), in blocks of
    :data:`PREDICT_ROWS` rows (the last one zero-padded): a row's action is then the same
    whatever the other rows hold and however many there are."""
    x = np.asarray(x, dtype=np.float32)
    out = []
    for start in range(0, x.shape[0], PREDICT_ROWS):
        rows = x[start : start + PREDICT_ROWS]
        block = np.zeros((PREDICT_ROWS, *x.shape[1:]), dtype=np.float32)
        block[: len(rows)] = rows
        action, _ = model.predict(block, deterministic=True)
        out.append(np.asarray(action[: len(rows)], dtype=np.float32))
    return np.concatenate(out, axis=0)


class LearnedPolicy:
    """A run folder of ``softcontact-train`` as a policy with ``reset(info)`` and
    ``act(obs, info) -> action``.

    Parameters
    ----------
    env : gymnasium.Env
        The environment it will act in (its action mode must match the agent's).
    run_dir : path
        The training run's folder (``model.zip``, ``vecnormalize.npz``, ``config.yaml``,
        ``train.json``).

    Raises
    ------
    ValueError
        If a file is missing or malformed (the message names it), or the agent does not fit
        ``env``.
    """

    privileged = False

    def __init__(self, env, run_dir: str | Path):
        from stable_baselines3.common.vec_env import (
            DummyVecEnv,
            VecEnv,
            VecFrameStack,
        )
        from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

        from agents.algos import _algo_class

        run = Path(run_dir)
        # train.json is written last: without it the run did not finish
        for name in RUN_FILES:
            if not (run / name).is_file():
                raise ValueError(f"run_dir={str(run)!r}: no {name} (not a softcontact-train run)")
        hp = read_run_config(run)
        self.algo = hp["algo"]
        self.name = f"{hp.get('agent', self.algo)}-seed{hp['seed']}"
        self.frame_stack = int(hp.get("frame_stack", 1))
        self.recurrent = self.algo == "recurrent_ppo"
        mode = env.unwrapped.mapper.mode
        if hp["action_mode"] != mode:
            raise ValueError(
                f"action_mode={mode!r}: the agent in {str(run)!r} was trained with "
                f"{hp['action_mode']!r}"
            )
        self.action_mode = mode
        from agents.hyperparams import MAX_FRAME_STACK

        if not (isinstance(self.frame_stack, int) and 1 <= self.frame_stack <= MAX_FRAME_STACK):
            raise ValueError(
                f"{run / 'config.yaml'}: frame_stack={self.frame_stack!r}: must be an integer "
                f"in [1, {MAX_FRAME_STACK}]"
            )
        residual = hp.get("residual", "none")
        motion = hp.get("observe_motion", "none")
        self.base = None
        # a residual on the motion reference it observes: that one policy is its base
        self._motion_base = residual != "none" and motion == residual
        self._base_sent: np.ndarray | None = None
        if self._motion_base:
            self.residual_scale = float(hp.get("residual_scale", 1.0))
        elif residual != "none":
            from baselines.policies import make_policy

            self.base = make_policy(residual, env)  # raises ValueError naming it
            # on a privileged reference (oracle, clairvoyant) the agent is privileged too
            self.privileged = bool(self.base.privileged)
            self.residual_scale = float(hp.get("residual_scale", 1.0))
        # the agent's view: the env's observation (with the scheduling features of
        # observe_estimator, agents.features), stacked like SB3's VecFrameStack
        view: VecEnv = DummyVecEnv([lambda: env])
        obs_space = env.observation_space
        self._features = None
        self._motion = None
        self._sent: np.ndarray | None = None
        if motion != "none":
            from agents.features import augmented_space
            from baselines.scheduling import MOTION_HIGH, MOTION_LOW, MotionFeatures

            # raises ValueError naming an unknown reference or the wrong action mode
            self._motion = MotionFeatures(env, str(motion))
            obs_space = augmented_space(obs_space, MOTION_LOW, MOTION_HIGH)
            if self._motion_base:
                self.privileged = bool(self._motion.policy.privileged)
        estimator = hp.get("observe_estimator", "none")
        if estimator != "none":
            from agents.features import augmented_space
            from baselines.estimators import force_delay_s
            from baselines.scheduling import SchedulingFeatures

            base_env = env.unwrapped
            # raises ValueError naming an unknown estimator
            self._features = SchedulingFeatures(
                base_env.scenario, base_env.obs_layout, str(estimator), 1, force_delay_s(env)
            )
            obs_space = augmented_space(obs_space)
        self._integrator = None
        tau_b = hp.get("bias_integrator_s")
        if tau_b is not None:
            from agents.integrator import BiasIntegrator

            base_env = env.unwrapped
            self._integrator = BiasIntegrator(base_env.scenario, base_env.obs_layout, tau_b)
        if self._motion is not None or self._features is not None:
            # the model's spaces: the observation with the features (the view is never stepped)
            view = cast(VecEnv, _SpaceView(view, obs_space))
        if self.frame_stack > 1:
            view = VecFrameStack(view, self.frame_stack)
        self._stack = (
            StackedObservations(1, self.frame_stack, obs_space) if self.frame_stack > 1 else None
        )
        obs_dim = int(np.prod(view.observation_space.shape))
        stats = read_normalization(run / "vecnormalize.npz", obs_dim)
        algo_cls = _algo_class(self.algo)
        self.model, stat = _load_model(run / "model.zip", algo_cls, self.algo, hp["policy"], view)
        # the statistics go into an SB3 VecNormalize (a view on env's spaces, never stepped)
        self._normalizer = _vecnormalize(view, stats, training=False)
        # policies of one run folder (same file) share model calls in act_rows
        self.run_dir = run.resolve()
        self.model_id = (stat.st_mtime_ns, stat.st_size)
        self._fresh, self._state = True, None

    @staticmethod
    def action_mode_of(run_dir: str | Path) -> str:
        """The ``action_mode`` the agent in ``run_dir`` was trained with."""
        return read_run_config(run_dir)["action_mode"]

    def reset(self, info: dict | None = None) -> None:
        """A new episode: the frame stack and the LSTM state start empty, the reference
        policy (residual agents) is reset with ``info``."""
        self._fresh = True
        self._state = None
        self._sent = None
        self._base_sent = None
        if self._features is not None:
            self._features.reset()
        if self._integrator is not None:
            self._integrator.reset(0)
        if self._motion is not None:
            self._motion.reset(info)
        if self.base is not None:
            self.base.reset(info)

    def _model_input(self, obs: np.ndarray) -> np.ndarray:
        """The model's input for ``obs``, shape (1, D): stacked like SB3's ``VecFrameStack``
        (zeros at reset, the newest observation last), normalised with the training
        statistics, float32. Advances the frame stack and the scheduling features'
        estimator."""
        o = np.asarray(obs, dtype=np.float32)[None]
        if self._motion is not None:
            # the reference follows the actions this policy sent (None at the reset)
            m = self._motion(np.asarray(obs), None, None if self._fresh else self._sent)
            o = np.concatenate([o, m[None]], axis=1)
        if self._features is not None:
            # at reset the fresh estimator's features, then each observation's samples fed
            # (agents.features.VecSchedulingFeatures)
            feats = self._features.features() if self._fresh else self._features(o)
            o = np.concatenate([o, feats], axis=1)
        if self._stack is not None:
            if self._fresh:
                o = self._stack.reset(o)
            else:
                o, _ = self._stack.update(o, np.array([False]), [{}])
        return self._normalizer.normalize_obs(o)

    def _finish(self, a: np.ndarray, obs: np.ndarray, info: dict | None) -> np.ndarray:
        """The action sent to the env: the agent's, on top of its reference's (residual; the
        reference follows the sum that ran, :func:`agents.residual.follow`)."""
        fresh, self._fresh = self._fresh, False
        if self._motion is not None and self._motion_base:
            from agents.residual import residual_sum

            # the motion reference proposed in _model_input; it follows the sum
            # (VecMotionFeatures with residual_scale)
            proposed = self._motion.proposed
            if proposed is None:
                raise RuntimeError("LearnedPolicy: act before the motion features")
            total = residual_sum(proposed, a, self.residual_scale)
            self._sent = total
            return total.astype(np.float32)
        if self.base is not None:
            from agents.residual import follow, residual_sum

            ref = follow(self.base, obs, info, None if fresh else self._base_sent)
            self._base_sent = residual_sum(ref, a, self.residual_scale)
            a = self._base_sent.astype(np.float32)
        if self._integrator is not None:
            # the second integrator's sum, as VecBiasIntegrator sends it (agents.integrator)
            a = self._integrator.correct(0, obs, a).astype(np.float32)
        if self._motion is not None:
            # as the env applies it (VecMotionFeatures.step_async)
            clipped = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0).astype(np.float32)
            self._sent = clipped.astype(np.float64)
        return a

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        if self.recurrent:  # one row: the LSTM state is this policy's
            x = self._model_input(obs)
            start = np.array([self._fresh])
            action, self._state = self.model.predict(
                x, state=self._state, episode_start=start, deterministic=True
            )
            return self._finish(np.asarray(action[0], dtype=np.float32), obs, info)
        a = predict_rows(self.model, self._model_input(obs))[0]
        return self._finish(a, obs, info)

    @staticmethod
    def act_rows(policies: list, obs: np.ndarray, infos: list) -> list:
        """``policies[i].act(obs[i], infos[i])`` for every row, with one model call for the
        rows of each agent (a leaderboard cell's episodes, one policy each). Row ``i``'s action
        equals what ``act`` gives alone, bit for bit (:func:`predict_rows`). Returns, per
        row, the action or the exception its ``act`` raised (a failing row fails alone)."""
        out: list = [None] * len(policies)
        groups: dict[tuple, list[int]] = {}
        for i, p in enumerate(policies):
            if isinstance(p, LearnedPolicy) and not p.recurrent:
                groups.setdefault((p.run_dir, p.model_id), []).append(i)
            else:
                try:
                    out[i] = p.act(obs[i], infos[i])
                except Exception as exc:  # noqa: BLE001 (handed back to the caller)
                    out[i] = exc
        for rows in groups.values():
            try:
                x = np.concatenate([policies[i]._model_input(obs[i]) for i in rows], axis=0)
                actions = predict_rows(policies[rows[0]].model, x)
            except Exception as exc:  # noqa: BLE001
                for i in rows:
                    out[i] = exc
                continue
            for i, a in zip(rows, actions, strict=True):
                try:
                    out[i] = policies[i]._finish(a, obs[i], infos[i])
                except Exception as exc:  # noqa: BLE001
                    out[i] = exc
        return out
