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

import json
import zipfile
from pathlib import Path

import numpy as np
import yaml

__all__ = ["LearnedPolicy", "read_run_config", "read_normalization"]

#: the files a finished run folder holds (train.json is written last)
RUN_FILES = ("model.zip", "vecnormalize.npz", "config.yaml", "train.json")
#: the arrays of vecnormalize.npz
NORM_KEYS = ("obs_mean", "obs_var", "obs_count", "clip_obs", "epsilon", "norm_obs")


def read_run_config(run_dir: str | Path) -> dict:
    """The resolved hyperparameters in ``run_dir/config.yaml``; ``ValueError`` naming the file
    and what is wrong when it is not a ``softcontact-train`` config."""
    from agents.train import ALGOS

    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise ValueError(f"{path}: no such file (not a softcontact-train run)")
    try:
        meta = yaml.safe_load(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: not a readable YAML file ({type(exc).__name__})") from None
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
    }
    out = {}
    for key, value in data.items():
        if isinstance(value, dict) and ":serialized:" in value:
            # unknown pickled entries (buffers, noise, ...) are not needed to act
            out[key] = known.get(key)
    return out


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
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

        from agents.train import _algo_class

        run = Path(run_dir)
        # train.json is written last: without it the run did not finish
        for name in RUN_FILES:
            if not (run / name).is_file():
                raise ValueError(f"run_dir={str(run)!r}: no {name} (not a softcontact-train run)")
        hp = read_run_config(run)
        self.algo = hp["algo"]
        self.name = f"{self.algo}-seed{hp['seed']}"
        mode = env.unwrapped.mapper.mode
        if hp["action_mode"] != mode:
            raise ValueError(
                f"action_mode={mode!r}: the agent in {str(run)!r} was trained with "
                f"{hp['action_mode']!r}"
            )
        self.action_mode = mode
        obs_dim = int(np.prod(env.observation_space.shape))
        stats = read_normalization(run / "vecnormalize.npz", obs_dim)
        algo_cls = _algo_class(self.algo)
        custom = _custom_objects(run / "model.zip", algo_cls, hp["policy"], env)
        try:
            self.model = algo_cls.load(run / "model.zip", device="cpu", custom_objects=custom)
        except Exception as exc:  # torch / SB3 raise many types on a corrupt or foreign file
            msg = " ".join(str(exc).split())[:300]
            raise ValueError(
                f"{run / 'model.zip'}: cannot be loaded as a {self.algo} model "
                f"({type(exc).__name__}: {msg})"
            ) from None
        # the statistics go into an SB3 VecNormalize (a view on env's spaces, never stepped)
        self._normalizer = VecNormalize(
            DummyVecEnv([lambda: env]),
            training=False,
            norm_obs=bool(stats["norm_obs"]),
            norm_reward=False,
            clip_obs=float(stats["clip_obs"]),
            epsilon=float(stats["epsilon"]),
        )
        self._normalizer.obs_rms.mean = stats["obs_mean"].astype(np.float64)
        self._normalizer.obs_rms.var = stats["obs_var"].astype(np.float64)
        self._normalizer.obs_rms.count = float(stats["obs_count"])

    @staticmethod
    def action_mode_of(run_dir: str | Path) -> str:
        """The ``action_mode`` the agent in ``run_dir`` was trained with."""
        return read_run_config(run_dir)["action_mode"]

    def reset(self, info: dict | None = None) -> None:
        """Nothing to reset: the agent is a function of the observation."""

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        x = self._normalizer.normalize_obs(np.asarray(obs, dtype=np.float32)[None])
        action, _ = self.model.predict(x, deterministic=True)
        return np.asarray(action[0], dtype=np.float32)
