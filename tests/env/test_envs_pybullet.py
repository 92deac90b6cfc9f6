"""The PyBullet KUKA iiwa backend: API, determinism, agreement with the reduced backend."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import softcontact_env
from softcontact_env.envs import SoftContactEnv

IDS = softcontact_env.ENV_IDS


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env(env_id):
    env = gym.make(env_id, backend="pybullet", duration_s=0.4)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = SoftContactEnv("static_cubes", backend="pybullet", duration_s=0.4)
    sb3_check(env, warn=True)
    env.close()


def _rollout(env, seed, steps, action, check_reward=None):
    obs, _ = env.reset(seed=seed)
    rows = [obs]
    prev = np.zeros_like(action)
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(action)
        rows.append(np.concatenate([obs, [r, info["force_true"]]]))
        if check_reward is not None:  # each term against the documented formula
            check_reward(env, action, prev, r, info)
        prev = action
        if term or trunc:
            break
    return rows


def test_default_backend_is_pybullet():
    env = gym.make("SoftContact/StaticCubes-v0", duration_s=0.2)
    assert env.unwrapped.backend_name == "pybullet"
    env.close()


def test_same_seed_same_rollout_other_seed_other_rollout_and_reward_formula(check_reward):
    def rollout(seed, action):
        env = SoftContactEnv("pulsating_membrane", backend="pybullet")
        rows = _rollout(env, seed, 40, action, check_reward)
        env.close()
        return rows

    # the first step goes from the reset's zero last action to 0.3: the action term is live
    action = np.array([0.3, -0.2, 0.1])
    a, b, c = rollout(3, action), rollout(3, action), rollout(4, action)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    assert len(c) == len(a)
    # another seed: another sensor noise (and surface phase) stream, another rollout
    assert not any(np.array_equal(x, y) for x, y in zip(a[1:], c[1:], strict=True))


def test_two_envs_stepped_alternately_equal_each_alone():
    alone = _rollout(SoftContactEnv("static_cubes", backend="pybullet"), 0, 30, np.zeros(3))
    e1 = SoftContactEnv("static_cubes", backend="pybullet")
    e2 = SoftContactEnv("static_cubes", backend="pybullet")
    o1, _ = e1.reset(seed=0)
    o2, _ = e2.reset(seed=5)
    assert np.array_equal(o1, alone[0])
    for k in range(30):
        o1, r1, _, _, i1 = e1.step(np.zeros(3))
        e2.step(np.array([0.5, -0.5, 0.2]))
        assert np.array_equal(np.concatenate([o1, [r1, i1["force_true"]]]), alone[k + 1])
    e1.close()
    e2.close()


def test_backends_agree_on_the_static_scenario():
    traces = {}
    for backend in ("reduced", "pybullet"):
        env = SoftContactEnv("static_cubes", backend=backend)
        env.reset(seed=0)
        action = env.mapper.from_params(533.0)
        rows = []
        while True:
            _, _, term, trunc, info = env.step(action)
            rows.append(
                np.column_stack(
                    [
                        info["force_true_ticks"],
                        info["stiffness_probe_true_ticks"],
                        np.full(20, info["lateral_position"]),
                    ]
                )
            )
            if term or trunc:
                break
        env.close()
        traces[backend] = np.concatenate(rows)
    red, pyb = traces["reduced"], traces["pybullet"]
    assert red.shape == pyb.shape
    contact = np.flatnonzero(red[:, 0] > 0)[0]
    rms = np.sqrt(np.mean((red[contact:, 0] - pyb[contact:, 0]) ** 2))
    assert rms < 0.3, rms
    # the true local stiffness is the same function of the position along the path
    for s in (0.002, 0.02, 0.04, 0.06, 0.069):
        i = np.flatnonzero(np.isclose(red[:, 2], s, atol=2e-4))
        j = np.flatnonzero(np.isclose(pyb[:, 2], s, atol=2e-4))
        assert i.size and j.size
        assert red[i[-1], 1] == pytest.approx(pyb[j[-1], 1], rel=1e-6)


def test_probe_tip_follows_its_20_hz_command():
    env = SoftContactEnv("static_cubes", backend="pybullet")
    env.reset(seed=0)
    shaft = []
    for _ in range(60):
        _, _, _, _, info = env.step(np.zeros(3))
        shaft.append(info["probe_shaft_ticks"])
    x = np.concatenate(shaft)[200:]  # after 0.2 s, in contact
    amplitude = (x.max() - x.min()) / 2
    assert amplitude == pytest.approx(env.scenario.probe.amplitude_m, rel=0.05)
    # and it oscillates at 20 Hz
    spectrum = np.abs(np.fft.rfft(x - x.mean()))
    freqs = np.fft.rfftfreq(x.size, 1e-3)
    assert freqs[np.argmax(spectrum)] == pytest.approx(20.0, abs=1.0)
    env.close()


def test_wrist_sensor_reads_the_applied_contact_force():
    env = SoftContactEnv(
        "static_cubes",
        backend="pybullet",
        overrides={"sensor.noise_std_n": 0.0, "sensor.resolution_n": 0.0},
    )
    env.reset(seed=0)
    for _ in range(100):
        _, _, _, _, info = env.step(np.zeros(3))
    # in steady contact the tared wrist reading equals the true contact force (tool inertia
    # aside) to within a few per cent
    true = info["force_true_ticks"]
    meas = info["force_ticks"]
    assert true.mean() > 3.0
    assert meas.mean() == pytest.approx(true.mean(), rel=0.03)
    env.close()


def test_bad_input_and_close_twice():
    env = SoftContactEnv("static_cubes", backend="pybullet")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan, 0.0, 0.0]))
    env.close()
    env.close()
    with pytest.raises(ValueError, match="num_envs"):
        from softcontact_env.envs import make_backend

        make_backend(env.scenario, "pybullet", 2, "gains")
    from softcontact_env.backends.pybullet import PyBulletBackend

    for kwargs in ({"solver_iterations": 0}, {"jacobian_every": 2.5}, {"cartesian_gain": 1.0}):
        name = next(iter(kwargs))
        with pytest.raises(ValueError, match=name):
            PyBulletBackend(env.scenario, **kwargs)
    with pytest.raises(ValueError, match="backend_options.solver_iter"):
        SoftContactEnv(backend="pybullet", backend_options={"solver_iter": 5})
    with pytest.raises(ValueError, match="backend_options"):
        SoftContactEnv(backend="reduced", backend_options={"solver_iterations": 5})


def test_rgb_array_frames():
    env = SoftContactEnv("pulsating_membrane", backend="pybullet", render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    for _ in range(25):
        env.step(np.zeros(3))
    f1 = env.render()
    env.close()
    assert f0.shape == (360, 480, 3) and f0.dtype == np.uint8
    assert f0.std() > 5  # not a blank frame
    assert not np.array_equal(f0, f1)  # the surface moved


@pytest.mark.slow
def test_runs_inside_sb3_subproc_vec_env():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    def make(seed):
        def _f():
            env = SoftContactEnv("static_cubes", backend="pybullet", duration_s=0.2)
            env.reset(seed=seed)
            return env

        return _f

    venv = SubprocVecEnv([make(0), make(1)])
    venv.seed(0)
    obs = venv.reset()
    for _ in range(12):  # past the 10-step episode: auto-reset inside the workers
        obs, rewards, dones, infos = venv.step(np.zeros((2, 3), np.float32))
    assert obs.shape == (2, 48) and np.all(np.isfinite(obs))
    venv.close()


def test_blocked_loop_equals_the_batched_loop():
    # the float loop that runs sensor, low-pass and admittance law once per step, plain
    # (compiled=False) or compiled (the default), gives what the generic tick-by-tick loop of
    # Backend gives, bit for bit
    def rollout(path):
        env = SoftContactEnv("cardiac", backend="pybullet", step_path=path)
        assert env.sim.step_path == path
        env.reset(seed=3)
        rows, infos = [], []
        for k in range(40):
            obs, r, term, trunc, info = env.step(np.array([0.1, -0.2, 0.3]) * np.sin(k))
            rows.append(np.concatenate([obs, [r, term, trunc], info["force_true_ticks"]]))
            infos.append(info)
        env.close()
        return np.array(rows), infos

    slow, slow_infos = rollout("reference")
    for path in ("compiled", "float"):
        fast, fast_infos = rollout(path)
        assert np.array_equal(fast, slow), path
        for a, b in zip(fast_infos, slow_infos, strict=True):
            assert a.keys() == b.keys()
            for key in a:
                assert np.array_equal(a[key], b[key]), (path, key)


def test_solver_iterations_default_matches_fifty():
    # the default 10 solver iterations (PyBullet's default is 50) change the contact force by
    # far less than the sensor noise
    forces = []
    for iterations in (10, 50):
        env = SoftContactEnv(
            "static_cubes", backend="pybullet", backend_options={"solver_iterations": iterations}
        )
        env.reset(seed=0)
        action = env.mapper.from_params(533.0)
        trace = []
        for _ in range(150):
            _, _, _, _, info = env.step(action)
            trace.append(info["force_true_ticks"])
        env.close()
        forces.append(np.concatenate(trace))
    rms = np.sqrt(np.mean((forces[0] - forces[1]) ** 2))
    assert rms < 0.1 * env.scenario.sensor.noise_std_n, rms


@pytest.mark.parametrize("jacobian_every", [1, 80])
def test_the_tool_stays_normal_and_on_path_for_any_jacobian_refresh(jacobian_every):
    # the attitude correction is spread over the refresh interval, so a rare refresh does not
    # destabilise it (with a fixed per-tick gain, every 40 ticks diverged)
    from softcontact_env.backends.pybullet import PyBulletBackend

    env = SoftContactEnv("static_cubes", backend="pybullet")
    env.sim.close()
    env.sim = PyBulletBackend(env.scenario, jacobian_every=jacobian_every)
    env.reset(seed=0)
    sim, action = env.sim, env.mapper.from_params(533.0)
    for _ in range(150):
        _, _, term, _, _ = env.step(action)
        assert not term
        lateral = np.hypot(sim._face[0] - sim._targets_x[-1], sim._face[1] - sim._targets_y[-1])
        assert lateral < 5e-5
        assert -sim._face_rot[2, 2] > np.cos(np.radians(0.01))  # tool axis along -z
    env.close()
