"""Reproducible evaluation during training: fixed held-out validation seeds and the
leaderboard's metric at every evaluation.

SB3's ``EvalCallback`` evaluates on whatever tissues its eval env happens to draw next (the
env is never reseeded), so two evaluations of the same model differ. :class:`FixedSeedEval`
reseeds the eval env to the same validation seeds before every evaluation, so that an
evaluation is a function of the model (and the normalisation statistics) only, and equals
plain SB3 ``evaluate_policy`` on an env seeded the same way (see :func:`validation_seeds`).

The validation seeds are *not* the leaderboard's: for ``random_tissue`` the leaderboard uses
the scenario's ``test_seeds``; validation uses the ``VALIDATION_SPAN`` seeds just below them,
which lie outside ``train_seeds`` too (checked). Scenarios without a seed split use the same
range below 1 000 000.

Every evaluation also records the leaderboard's ranking metric, the force RMSE after first
contact + ``settle_s`` (:func:`softcontact_env.metrics.force_metrics`), per episode, and
whether the episode ended unsafely; they are saved beside EvalCallback's arrays in
``evaluations.npz`` (``rmse_n``: (evaluations, episodes) in N, NaN where the tool never
touched; ``unsafe``: same shape, bool).
"""

from __future__ import annotations

import os

import numpy as np
from stable_baselines3.common.callbacks import EvalCallback

from softcontact_env.metrics import force_metrics

__all__ = ["VALIDATION_SPAN", "FixedSeedEval", "validation_seeds"]

#: how many seeds below the held-out test seeds are reserved for validation
VALIDATION_SPAN = 100


def validation_seeds(cfg, n_episodes: int) -> list[int]:
    """The ``n_episodes`` validation seeds of scenario ``cfg``: the first of the
    ``VALIDATION_SPAN`` seeds just below its test seeds (random_tissue), else below 10**6.
    ``ValueError`` if there are too few or they overlap the train seeds."""
    rt = cfg.random_tissue
    test0 = rt.test_seeds[0] if rt is not None else 10**6
    first = test0 - VALIDATION_SPAN
    if not 1 <= n_episodes <= VALIDATION_SPAN:
        raise ValueError(f"n_eval_episodes={n_episodes}: must lie in [1, {VALIDATION_SPAN}]")
    if rt is not None and first < rt.train_seeds[1]:
        raise ValueError(
            f"random_tissue.train_seeds={rt.train_seeds}: overlaps the validation seeds "
            f"{first}..{test0 - 1}"
        )
    return list(range(first, first + n_episodes))


class FixedSeedEval(EvalCallback):
    """``EvalCallback`` whose eval env is reset to the same seeds at every evaluation, and
    which records the force RMSE (and unsafe flag) of each evaluation episode.

    Parameters
    ----------
    eval_env : VecEnv
        One sub-environment per evaluation episode; it must put ``force_true_ticks`` (N) in
        every step's info (``BatchedVecEnv(..., info_keys=("force_true_ticks",))``).
    first_seed : int
        Sub-environment ``i`` is reseeded with ``first_seed + i`` before every evaluation.
    force_desired_n, dt_s, settle_s :
        Of the RMSE (N, s, s), as the leaderboard computes it.
    **kwargs :
        ``EvalCallback``'s arguments.
    """

    def __init__(
        self,
        eval_env,
        first_seed: int,
        force_desired_n: float,
        dt_s: float,
        settle_s: float = 1.0,
        **kwargs,
    ):
        super().__init__(eval_env, **kwargs)
        self.first_seed = int(first_seed)
        self.force_desired_n = float(force_desired_n)
        self.dt_s = float(dt_s)
        self.settle_s = float(settle_s)
        self.rmse_n: list[list[float]] = []
        self.unsafe: list[list[bool]] = []
        self._forces: dict[int, list[np.ndarray]] = {}
        self._episode: dict[int, tuple[float, bool]] = {}

    def _log_success_callback(self, locals_: dict, globals_: dict) -> None:
        super()._log_success_callback(locals_, globals_)
        i, info = locals_["i"], locals_["info"]
        self._forces.setdefault(i, []).append(np.asarray(info["force_true_ticks"], dtype=float))
        if locals_["done"]:
            trace = np.concatenate(self._forces.pop(i))
            m = force_metrics(trace, self.force_desired_n, self.dt_s, self.settle_s)
            self._episode[i] = (m["rmse_n"], bool(info.get("unsafe", False)))

    def _on_step(self) -> bool:
        evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if evaluating:
            # the same tissues at every evaluation (VecEnv.seed: sub-env i gets seed + i)
            self.eval_env.seed(self.first_seed)
            self._forces, self._episode = {}, {}
        keep_going = super()._on_step()
        if evaluating:
            n = self.eval_env.num_envs
            self.rmse_n.append([self._episode.get(i, (np.nan, False))[0] for i in range(n)])
            self.unsafe.append([self._episode.get(i, (np.nan, False))[1] for i in range(n)])
            if self.log_path is not None:
                self.save(self.log_path)
            if self.rmse_n[-1]:
                self.logger.record("eval/rmse_n", float(np.nanmean(self.rmse_n[-1])))
                self.logger.record("eval/unsafe", int(np.sum(self.unsafe[-1])))
        return keep_going

    def save(self, path: str | os.PathLike) -> None:
        """``evaluations.npz`` (path without the suffix, as EvalCallback's ``log_path``):
        EvalCallback's ``timesteps``, ``results``, ``ep_lengths`` plus ``rmse_n``,
        ``unsafe`` and ``seeds``."""
        np.savez(
            path,
            timesteps=np.asarray(self.evaluations_timesteps),
            results=np.asarray(self.evaluations_results),
            ep_lengths=np.asarray(self.evaluations_length),
            rmse_n=np.asarray(self.rmse_n, dtype=float),
            unsafe=np.asarray(self.unsafe, dtype=bool),
            seeds=self.first_seed + np.arange(self.eval_env.num_envs),
        )
