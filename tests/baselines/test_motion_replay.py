"""The motion feed-forward's fast path (:class:`baselines.motion.FourierMotionEKF` replaying
filterpy's EKF equations with its model memoized) against the reference path of the same
class -- filterpy's own ``predict``/``update`` calls (``replay = False``) with nothing memoized
(:class:`_Reference`) -- bit for bit: whole closed-loop episodes of every feed-forward policy
on every shipped scenario side by side, the filter alone, and the pieces on their own."""

import numpy as np
import pytest
import scipy.linalg

from baselines.motion import FourierMotionEKF, _inverse_1x1
from baselines.policies.base import _clip
from leaderboard.episodes import _make_env, _make_policy
from leaderboard.suite import EpisodeTask

SCENARIOS = ["static_cubes", "pulsating_membrane", "cardiac", "random_tissue"]
FEED_FORWARD = ["predictive_ff", "predictive_ff_lockin", "adaptive_rls_ff"]


def _bits(a) -> bytes:
    return np.asarray(a, dtype=float).tobytes()


class _Reference(FourierMotionEKF):
    """The filter on filterpy's own calls, every prediction computed afresh (a stale memo
    would show as a difference)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.replay = False

    def _model(self, ahead_s):
        self._memo.clear()
        return super()._model(ahead_s)


@pytest.mark.parametrize("policy", FEED_FORWARD)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_feed_forward_episode_equals_the_reference_path_bit_for_bit(policy, scenario):
    """A reduced-backend episode (the leaderboard's env and policy; its first 300 steps, 6 s,
    the whole 9 s on random_tissue, whose seed 1 acquires the fundamental twice): every
    action, and the motion filter's state after every step, equal those of the same policy on
    the reference filter (:class:`_Reference`) run beside it on its own env of the same seed;
    on the moving scenarios the filter acquires the fundamental (at ~2.9 s)."""
    seed, max_steps = (1, None) if scenario == "random_tissue" else (0, 300)
    task = EpisodeTask(policy, scenario, "reduced", seed)
    envs = [_make_env(task), _make_env(task)]
    try:
        new, ref = (_make_policy(task, env)[0] for env in envs)
        obs, infos = [], []
        for env, p in zip(envs, (new, ref), strict=True):
            o, info = env.reset(seed=task.seed)
            p.reset(info)
            obs.append(o)
            infos.append(info)
        ref.motion = _Reference(ref.step_dt, **ref._motion_kwargs)
        assert new.motion.replay and not ref.motion.replay
        steps = acquired = 0
        was_periodic = False
        done = False
        while not done:
            a_new = new.act(obs[0], infos[0])
            a_ref = ref.act(obs[1], infos[1])
            assert a_new.dtype == a_ref.dtype and a_new.tobytes() == a_ref.tobytes(), steps
            m_new, m_ref = new.motion, ref.motion
            assert m_new.periodic == m_ref.periodic
            assert _bits(m_new.ekf.x) == _bits(m_ref.ekf.x), steps
            assert _bits(m_new.ekf.P) == _bits(m_ref.ekf.P), steps
            acquired += m_new.periodic and not was_periodic
            was_periodic = m_new.periodic
            out = [env.step(a) for env, a in zip(envs, (a_new, a_ref), strict=True)]
            assert out[0][0].tobytes() == out[1][0].tobytes()
            obs = [o[0] for o in out]
            infos = [o[4] for o in out]
            steps += 1
            done = bool(out[0][2] or out[0][3]) or steps == max_steps
        assert steps >= 300
        if scenario != "static_cubes":
            assert acquired >= 1, "the episode never acquired the fundamental"
    finally:
        for env in envs:
            env.close()


def _signal(t):
    # a heartbeat with harmonics on respiration, a level step at 3 s (a stiffness edge)
    return (
        0.4e-3 * np.sin(2 * np.pi * 1.3 * t + 0.3)
        + 0.16e-3 * np.sin(2 * np.pi * 2.6 * t + 1.0)
        + 0.8e-3 * np.sin(2 * np.pi * 0.22 * t + 0.5)
        + 1e-3 * (t > 3.0)
    )


def test_motion_filter_equals_the_reference_path_bit_for_bit():
    """The filter alone, replaying filterpy and memoizing, against :class:`_Reference`, on a
    noisy heartbeat with a level step: state and predictions (each asked for twice, and in
    another order) equal after every sample, across acquisitions."""
    rng = np.random.default_rng(3)
    new, ref = FourierMotionEKF(0.02), _Reference(0.02)
    assert new.replay
    acquisitions = 0
    for n in range(600):
        t = n * 0.02
        y = float(_signal(t) + 3e-6 * rng.standard_normal())
        was = new.periodic
        new.update(t, y)
        ref.update(t, y)
        acquisitions += new.periodic and not was
        assert new.periodic == ref.periodic
        assert _bits(new.ekf.x) == _bits(ref.ekf.x) and _bits(new.ekf.P) == _bits(ref.ekf.P)
        assert _bits(new.ekf.K) == _bits(ref.ekf.K) and _bits(new.ekf.y) == _bits(ref.ekf.y)
        for ahead in (0.0, 0.036, 0.056, 0.076, 0.036, -0.0):
            assert _bits(new.predict(ahead)) == _bits(ref.predict(ahead))
            assert _bits(new.periodic_part(ahead)) == _bits(ref.periodic_part(ahead))
            assert _bits(new.trend(ahead)) == _bits(ref.trend(ahead))
    assert acquisitions >= 1


def test_inverse_of_a_1x1_is_scipys_bit_for_bit():
    """``[[1 / s]]`` is ``scipy.linalg.inv([[s]])`` on 3e4 numbers across the float range."""
    rng = np.random.default_rng(0)
    values = np.concatenate(
        [
            rng.lognormal(-23.0, 3.0, 10_000),
            np.exp(rng.uniform(-690.0, 690.0, 10_000)),
            -np.exp(rng.uniform(-690.0, 690.0, 10_000)),
        ]
    )
    for v in values:
        s = np.array([[v]])
        assert _inverse_1x1(s).tobytes() == scipy.linalg.inv(s).tobytes()
    with pytest.raises(ValueError):  # what filterpy's call raises on a NaN
        _inverse_1x1(np.array([[np.nan]]))


def test_float_clip_equals_np_clip():
    rng = np.random.default_rng(0)
    values = list(rng.normal(0.0, 2.0, 2000)) + [np.nan, np.inf, -np.inf, 0.0, -0.0, 1.0, -1.0]
    bounds = (
        (-1.0, 1.0),
        (50.0, 3000.0),
        (0.0, 1.0),
        (-0.0, 0.0),
        (1.0, 0.0),
        (np.nan, 1.0),
        (-1.0, np.nan),
    )
    for lo, hi in bounds:
        for v in values:
            assert _bits(_clip(float(v), lo, hi)) == _bits(float(np.clip(v, lo, hi))), (v, lo, hi)
