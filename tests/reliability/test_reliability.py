"""Reliability: fuzzed actions, atomic output, environment lifetimes, and a (slow) soak."""

import gc
import resource

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from softcontact_env.envs import SoftContactEnv, SoftContactVectorEnv
from softcontact_env.tools.io import atomic_output, write_text_atomic

# any finite float, including huge ones: clipped into the action box
actions = st.lists(
    st.lists(st.floats(allow_nan=False, allow_infinity=False, width=32), min_size=3, max_size=3),
    min_size=1,
    max_size=40,
)


@pytest.mark.slow
@settings(max_examples=40, deadline=None, derandomize=True)
@given(seq=actions, scenario=st.sampled_from(["static_cubes", "cardiac", "random_tissue"]))
def test_any_finite_action_sequence_keeps_the_env_finite_and_in_its_spaces(seq, scenario):
    env = SoftContactEnv(scenario, backend="reduced", duration_s=0.8)
    obs, _ = env.reset(seed=7)
    for a in seq:
        obs, reward, term, trunc, info = env.step(np.array(a, dtype=np.float32))
        assert env.observation_space.contains(obs)
        assert np.isfinite(reward)
        assert np.all(np.isfinite(info["force_true_ticks"]))
        if term or trunc:
            obs, _ = env.reset()


def test_vector_env_survives_many_autoresets():
    # short episodes and random actions: every sub-env ends and resets many times
    env = SoftContactVectorEnv(num_envs=8, scenario="random_tissue", duration_s=0.2)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(120):
        obs, reward, term, trunc, _ = env.step(rng.uniform(-1, 1, (8, 3)).astype(np.float32))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
        ends += int(np.sum(term | trunc))
    assert ends >= 8 * 10
    env.close()


def test_atomic_output_keeps_the_old_file_when_the_writer_fails(tmp_path):
    path = tmp_path / "sub" / "table.csv"
    write_text_atomic(path, "old\n")
    with pytest.raises(RuntimeError):
        with atomic_output(path) as tmp:
            tmp.write_text("half a tab")
            raise RuntimeError("interrupted")
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in path.parent.iterdir()) == ["table.csv"]  # no debris
    write_text_atomic(path, "new\n")
    assert path.read_text() == "new\n"


def test_pybullet_clients_are_released_on_close():
    import pybullet

    ids = []
    for _ in range(20):
        env = SoftContactEnv("static_cubes", backend="pybullet")
        env.reset(seed=0)
        env.step(np.zeros(3))
        ids.append(env.sim._cid)
        env.close()
    for cid in ids:
        assert pybullet.getConnectionInfo(physicsClientId=cid)["isConnected"] == 0
    # client ids are reused once released, so they stay bounded
    assert len(set(ids)) <= 2


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@pytest.mark.slow
def test_soak_pybullet_env_many_resets_and_clients_without_growth():
    # 10 full episodes in one env, then 100 create/step/close cycles: the peak RSS stops
    # growing after the first cycles (no leak of bodies, clients or trace buffers)
    env = SoftContactEnv("cardiac", backend="pybullet")
    action = env.mapper.from_params(600.0)
    for seed in range(10):
        env.reset(seed=seed)
        while True:
            _, _, term, trunc, _ = env.step(action)
            if term or trunc:
                break
    env.close()
    warm = None
    for k in range(100):
        e = SoftContactEnv("random_tissue", backend="pybullet")
        e.reset(seed=k)
        for _ in range(5):
            e.step(np.zeros(3))
        e.close()
        gc.collect()
        if k == 20:
            warm = _rss_mb()
    assert _rss_mb() - warm < 30.0
