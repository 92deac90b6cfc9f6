"""The second force-error integrator on a learned feed-forward (agents.integrator)."""

import numpy as np
import pytest

from softcontact_env.config import load_scenario
from softcontact_env.envs import SoftContactEnv

# the tool held on cube C1 of static_cubes (50 kPa), never sliding
HELD = {"task.slide_delay_s": 8.5}


def _held_episode(action, tau_s=None):
    """The true force (N) per tick of one episode at a constant action, with the integrator
    of time constant ``tau_s`` (None: without), and the scenario."""
    from agents.integrator import BiasIntegrator

    cfg = load_scenario("static_cubes", **HELD)
    env = SoftContactEnv(cfg, backend="reduced", action_mode="gains_ff")
    integ = BiasIntegrator(cfg, env.unwrapped.obs_layout, tau_s) if tau_s else None
    obs, _ = env.reset(seed=0)
    forces, done = [], False
    while not done:
        a = integ.correct(0, obs, action).astype(np.float32) if integ else action
        obs, _, te, tr, info = env.step(a)
        forces.append(np.asarray(info["force_true_ticks"]))
        done = te or tr
    env.close()
    return np.concatenate(forces), cfg


@pytest.mark.slow  # three 9-s episodes
def test_a_constant_feed_forward_is_a_constant_force_error_that_the_integrator_removes():
    """The incremental PI law's steady state: a constant feed-forward ``v_ff`` leaves the
    force ``c K_hat v_ff / K_I`` below F_d (module docstring of agents.integrator); the second
    integrator takes that error to zero."""
    from softcontact_env.task import ActionMapper

    # K_hat = 267 N/m (C K = 1 on C1: the loop as tuned), nominal gains, v_ff = 0.4 mm/s
    action = np.array([-0.2725, 0.0, 0.0, 0.02], dtype=np.float32)
    f, cfg = _held_episode(action)
    k_hat, _, ki, vff = ActionMapper(cfg, "gains_ff").to_params(action[None].astype(float))
    predicted = -cfg.stiffness_scale * k_hat[0] * vff[0] / ki[0]  # F - F_d, N
    last = slice(-3000, None)  # the last 3 s
    error = f[last].mean() - cfg.task.force_desired_n
    assert predicted == pytest.approx(-0.128, rel=0.01)  # 3 x 267 N/m x 0.4 mm/s / 2.5 / s
    assert error == pytest.approx(predicted, rel=0.1)
    f2, _ = _held_episode(action, tau_s=1.0)
    assert abs(f2[last].mean() - cfg.task.force_desired_n) < 0.1 * abs(predicted)
    # a feed-forward of zero mean needs no correction, and the integrator keeps F_d
    zero = action.copy()
    zero[3] = 0.0
    f3, _ = _held_episode(zero, tau_s=1.0)
    assert abs(f3[last].mean() - cfg.task.force_desired_n) < 0.02


def test_the_integrator_starts_at_first_contact_and_restarts_each_episode():
    from agents.integrator import BiasIntegrator

    cfg = load_scenario("static_cubes")
    layout = SoftContactEnv(cfg, backend="reduced", action_mode="gains_ff").obs_layout
    integ = BiasIntegrator(cfg, layout, 1.0, n=2)
    obs = np.zeros(layout["probe_force"].stop, dtype=np.float32)
    a = np.array([0.0, 0.0, 0.0, 0.1])
    obs[layout["force_error_integral"]] = 2.0  # the approach's integral (no force yet)
    np.testing.assert_array_equal(integ.correct(0, obs, a), a)  # before contact: as chosen
    obs[layout["force_filtered"]] = 1.0  # first contact: the integral starts here
    np.testing.assert_array_equal(integ.correct(0, obs, a), a)
    obs[layout["force_error_integral"]] = 2.5  # 0.5 N s since contact: it presses (v_c < 0)
    assert integ.correct(0, obs, a)[3] < 0.1
    assert np.isnan(integ.start[1])  # the other row has not touched yet
    integ.reset(0)
    obs[layout["force_filtered"]] = 0.0
    np.testing.assert_array_equal(integ.correct(0, obs, a), a)
    huge = obs.copy()
    huge[layout["force_filtered"]] = 1.0
    integ.correct(1, huge, a)
    huge[layout["force_error_integral"]] = 1e6
    assert integ.correct(1, huge, a)[3] == -1.0  # clipped to the action range


def test_bad_bias_integrator_settings_are_value_errors_naming_the_field():
    from agents.hyperparams import load_hyperparams
    from agents.integrator import BiasIntegrator

    cfg = load_scenario("static_cubes")
    layout = SoftContactEnv(cfg, backend="reduced", action_mode="gains_ff").obs_layout
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="bias_integrator_s"):
            BiasIntegrator(cfg, layout, bad)
    with pytest.raises(ValueError, match="bias_integrator_s"):
        load_hyperparams("ppo", overrides={"bias_integrator_s": 1.0})  # action_mode gains
    with pytest.raises(ValueError, match="bias_integrator_s"):
        load_hyperparams("ppo_ffs", overrides={"bias_integrator_s": 0.0})
    with pytest.raises(ValueError, match="residual"):
        load_hyperparams("residual_ppo_adaptive_rls", overrides={"bias_integrator_s": 1.0})
    assert load_hyperparams("ppo_ffs_i2")["bias_integrator_s"] == 1.0


@pytest.mark.slow  # a training run and four episodes
def test_an_agent_with_the_integrator_acts_on_the_leaderboard_as_it_trained(tmp_path, capsys):
    """LearnedPolicy runs the integrator itself: its return on the validation seed is
    train.json's final evaluation (the training code's vector env with VecBiasIntegrator
    above the motion features), and the integrator changed the actions sent."""
    import json

    from agents.policy import LearnedPolicy
    from agents.train import TrainArgs, train

    sets = {
        "total_timesteps": 256,
        "n_envs": 4,
        "n_steps": 32,
        "batch_size": 64,
        "n_eval_episodes": 1,
        "eval_freq": 1000,
    }
    out = tmp_path / "run"
    train(TrainArgs("ppo_ffs_i2", 0, out, None, sets))
    info = json.loads((out / "train.json").read_text())
    env = SoftContactEnv("random_tissue", backend="reduced", action_mode="gains_ff")
    returns = []
    for with_integrator in (True, False):
        policy = LearnedPolicy(env, out)
        if not with_integrator:
            policy._integrator = None  # the same agent without it: another return
        obs, i = env.reset(seed=info["eval_seeds"][0])
        policy.reset(i)
        total, done = 0.0, False
        while not done:
            obs, r, te, tr, i = env.step(policy.act(obs, i))
            total += r
            done = te or tr
        returns.append(total)
    assert returns[0] == pytest.approx(info["final_eval_return"], rel=1e-4)
    assert returns[1] != pytest.approx(returns[0], rel=1e-3)

    # the steady-state check: one JSON line per tau_b, the return the sum of its terms
    from agents.integrator import main

    assert main(["--policy", str(out), "--seeds", "1", "--tau-b", "run", "none"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["tau_b"] for r in rows] == ["run", "none"]
    for r in rows:
        terms = [r[k] for k in r if k.startswith("reward_")]
        assert len(terms) == 4 and r["return"] == pytest.approx(sum(terms))
        assert np.isfinite(r["predicted_mean_error_n"]) and abs(r["ff_action"]) <= 1.0
    assert rows[0]["rmse_n"] != rows[1]["rmse_n"]
    assert main(["--policy", str(out), "--seeds", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "seeds=0" in err[0]
