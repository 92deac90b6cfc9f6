"""A trained agent as a plain policy object, like the reference policies of ``baselines``.

>>> from agents.policy import LearnedPolicy                      # doctest: +SKIP
>>> pol = LearnedPolicy(env, "results/agents/sac-seed0")          # doctest: +SKIP
>>> obs, info = env.reset(seed=0); pol.reset(info)                # doctest: +SKIP
>>> action = pol.act(obs, info)                                   # doctest: +SKIP

The observation is normalised with the statistics saved at training time
(``vecnormalize.pkl``), then the SB3 model acts deterministically.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import yaml

__all__ = ["LearnedPolicy"]


class LearnedPolicy:
    """A run folder of ``softcontact-train`` as a policy with ``reset(info)`` and
    ``act(obs, info) -> action``.

    Parameters
    ----------
    env : gymnasium.Env
        The environment it will act in (its action mode must match the agent's).
    run_dir : path
        The training run's folder (``model.zip``, ``vecnormalize.pkl``, ``config.yaml``).
    """

    privileged = False

    def __init__(self, env, run_dir: str | Path):
        from agents.train import _algo_class

        run = Path(run_dir)
        # train.json is written last: without it the run did not finish
        for name in ("model.zip", "vecnormalize.pkl", "config.yaml", "train.json"):
            if not (run / name).is_file():
                raise ValueError(f"run_dir={str(run)!r}: no {name} (not a softcontact-train run)")
        meta = yaml.safe_load((run / "config.yaml").read_text())
        hp = meta["hyperparams"]
        self.algo = hp["algo"]
        self.name = f"{self.algo}-seed{hp['seed']}"
        mode = env.unwrapped.mapper.mode
        if hp["action_mode"] != mode:
            raise ValueError(
                f"action_mode={mode!r}: the agent in {str(run)!r} was trained with "
                f"{hp['action_mode']!r}"
            )
        self.model = _algo_class(self.algo).load(run / "model.zip", device="cpu")
        with open(run / "vecnormalize.pkl", "rb") as f:
            # VecNormalize pickles without its venv; normalize_obs needs only the statistics
            self._normalizer = pickle.load(f)
        self._normalizer.training = False
        expected = self.model.observation_space.shape
        if env.observation_space.shape != expected:
            raise ValueError(
                f"observation shape {env.observation_space.shape}: the agent expects {expected}"
            )

    @staticmethod
    def action_mode_of(run_dir: str | Path) -> str:
        """The ``action_mode`` the agent in ``run_dir`` was trained with."""
        meta = yaml.safe_load((Path(run_dir) / "config.yaml").read_text())
        return meta["hyperparams"]["action_mode"]

    def reset(self, info: dict | None = None) -> None:
        """Nothing to reset: the agent is a function of the observation."""

    def act(self, obs: np.ndarray, info: dict | None = None) -> np.ndarray:
        x = self._normalizer.normalize_obs(np.asarray(obs, dtype=np.float32)[None])
        action, _ = self.model.predict(x, deterministic=True)
        return np.asarray(action[0], dtype=np.float32)
