"""The per-backend IDs, the one default backend, and the native vector env's autoreset modes
against gymnasium's own SyncVectorEnv of single environments (same seeds, same numbers)."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import softcontact_env
from softcontact_env.envs import (
    DEFAULT_BACKEND,
    SoftContactEnv,
    SoftContactVectorEnv,
    resolve_autoreset_mode,
)


def test_every_scenario_has_an_id_per_backend():
    assert len(softcontact_env.BACKEND_IDS) == 2 * len(softcontact_env.ENV_IDS)
    assert softcontact_env.BACKEND_IDS["SoftContact/Cardiac-Reduced-v0"] == ("cardiac", "reduced")
    assert softcontact_env.BACKEND_IDS["SoftContact/Cardiac-Arm-v0"] == ("cardiac", "pybullet")
    for env_id in (*softcontact_env.ENV_IDS, *softcontact_env.BACKEND_IDS):
        assert env_id in gym.registry


@pytest.mark.parametrize(
    ("env_id", "backend"),
    [
        ("SoftContact/StaticCubes-v0", DEFAULT_BACKEND),
        ("SoftContact/StaticCubes-Arm-v0", "pybullet"),
        ("SoftContact/StaticCubes-Reduced-v0", "reduced"),
    ],
)
def test_make_and_every_make_vec_mode_use_the_ids_backend(env_id, backend):
    env = gym.make(env_id, duration_s=0.1)
    assert env.unwrapped.backend_name == backend
    env.close()
    for mode in ("sync", "vector_entry_point", None):
        venv = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, duration_s=0.1)
        if isinstance(venv.unwrapped, SoftContactVectorEnv):
            assert backend == "reduced" and mode != "sync"
        else:
            assert all(e.unwrapped.backend_name == backend for e in venv.unwrapped.envs)
        venv.close()


def test_default_id_backend_keyword_still_reaches_the_native_env():
    venv = gym.make_vec("SoftContact/StaticCubes-v0", num_envs=2, backend="reduced")
    assert isinstance(venv.unwrapped, SoftContactVectorEnv)


@pytest.mark.parametrize(
    ("given", "mode"),
    [
        (AutoresetMode.SAME_STEP, AutoresetMode.SAME_STEP),
        ("SameStep", AutoresetMode.SAME_STEP),
        ("same_step", AutoresetMode.SAME_STEP),
        ("DISABLED", AutoresetMode.DISABLED),
        ("NextStep", AutoresetMode.NEXT_STEP),
    ],
)
def test_autoreset_mode_by_enum_value_or_name(given, mode):
    assert resolve_autoreset_mode(given) is mode
    venv = SoftContactVectorEnv(2, autoreset_mode=given)
    assert venv.autoreset_mode is mode and venv.metadata["autoreset_mode"] is mode
    assert SoftContactVectorEnv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP


def test_bad_autoreset_mode_names_the_field():
    with pytest.raises(ValueError, match="autoreset_mode='sometimes'"):
        SoftContactVectorEnv(2, autoreset_mode="sometimes")


def _pair(scenario, n, mode):
    kwargs = {"scenario": scenario, "duration_s": 0.6}
    native = SoftContactVectorEnv(n, autoreset_mode=mode, **kwargs)
    ref = SyncVectorEnv(
        [lambda: SoftContactEnv(backend="reduced", **kwargs)] * n, autoreset_mode=mode
    )
    return native, ref


def _same(x, y, where):
    assert np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True), where


@pytest.mark.parametrize(
    "mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED]
)
@pytest.mark.parametrize("scenario", ["cardiac", "random_tissue"])
def test_autoreset_modes_equal_sync_vector_env(scenario, mode):
    """Random actions end episodes at different steps (over-force, contact loss, truncation):
    observations, rewards, flags, the scalar info and SAME_STEP's final_obs / final_info equal
    SyncVectorEnv's bit for bit; DISABLED resets the ended ones through reset_mask."""
    n = 3
    native, ref = _pair(scenario, n, mode)
    _same(native.reset(seed=7)[0], ref.reset(seed=7)[0], "reset")
    rng = np.random.default_rng(2)
    ended = 0
    for k in range(70):
        a = rng.uniform(-1, 1, (n, 3)).astype(np.float32)
        out, want = native.step(a), ref.step(a)
        for x, y in zip(out[:4], want[:4], strict=True):
            _same(x, y, k)
        info, ref_info = out[4], want[4]
        for key in ("force_true", "time", "unsafe", "reward_tracking"):
            _same(info[key], ref_info[key], (k, key))
        done = out[2] | out[3]
        ended += int(done.sum())
        if mode is AutoresetMode.SAME_STEP:
            assert ("final_obs" in info) == bool(done.any()) == ("final_obs" in ref_info)
            if done.any():
                _same(info["_final_obs"], ref_info["_final_obs"], k)
                _same(info["_final_info"], ref_info["_final_info"], k)
                for i in np.flatnonzero(done):
                    _same(info["final_obs"][i], ref_info["final_obs"][i], (k, i))
                    for key in ("force_true", "time", "unsafe"):
                        got, exp = info["final_info"][key][i], ref_info["final_info"][key][i]
                        assert got == exp, (k, i, key)
                assert info["final_info"]["_time"].tolist() == done.tolist()
        else:
            assert "final_obs" not in info
        if mode is AutoresetMode.DISABLED and done.any():
            with pytest.raises(ResetNeeded, match="DISABLED"):
                native.step(a)
            obs, _ = native.reset(options={"reset_mask": done})
            ref_obs, _ = ref.reset(options={"reset_mask": done})
            _same(obs, ref_obs, k)
    assert ended >= 3  # the comparison crossed resets


def test_next_step_partial_reset_keeps_the_others_pending_reset():
    # as SyncVectorEnv: a reset_mask clears only the masked sub-environments' pending reset
    native, ref = _pair("static_cubes", 2, AutoresetMode.NEXT_STEP)
    native.reset(seed=1)
    ref.reset(seed=1)
    a = np.zeros((2, 3), np.float32)
    for _ in range(30):  # the 0.6 s episodes end at step 30
        native.step(a)
        ref.step(a)
    mask = np.array([True, False])
    _same(
        native.reset(options={"reset_mask": mask})[0], ref.reset(options={"reset_mask": mask})[0], 0
    )
    for k in range(3):
        out, want = native.step(a), ref.step(a)
        for x, y in zip(out[:4], want[:4], strict=True):
            _same(x, y, k)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_record_episode_statistics_gives_the_real_returns(mode):
    venv = gym.wrappers.vector.RecordEpisodeStatistics(
        gym.make_vec(
            "SoftContact/Cardiac-Reduced-v0", num_envs=3, duration_s=0.4, autoreset_mode=mode
        )
    )
    venv.reset(seed=3)
    rng = np.random.default_rng(0)
    returns, lengths = np.zeros(3), np.zeros(3, int)
    live = np.ones(3, bool)  # NEXT_STEP: the step after an end is not part of an episode
    recorded, real = [], []
    for _ in range(60):
        _, r, te, tr, info = venv.step(rng.uniform(-1, 1, (3, 3)).astype(np.float32))
        returns[live] += r[live]
        lengths[live] += 1
        done = te | tr
        if done.any():
            assert info["_episode"].tolist() == done.tolist()
            for i in np.flatnonzero(done):
                recorded.append((info["episode"]["r"][i], info["episode"]["l"][i]))
                real.append((returns[i], lengths[i]))
        returns[done], lengths[done] = 0.0, 0
        live = ~done if mode is AutoresetMode.NEXT_STEP else np.ones(3, bool)
    assert len(recorded) >= 3
    np.testing.assert_allclose(recorded, real, rtol=1e-12)
