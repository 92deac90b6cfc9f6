"""The scheduling variable as an observation (``observe_estimator``): the features equal the
reference estimator run beside the env, bit for bit, in the batched training env, the
gymnasium wrapper and the leaderboard's LearnedPolicy."""

import numpy as np
import pytest

from agents.features import VecSchedulingFeatures
from agents.vec_env import BatchedVecEnv
from baselines.policies import make_policy
from baselines.scheduling import SchedulingFeatures
from softcontact_env.envs import SoftContactEnv


def _beside(policy, obs, first: bool) -> np.ndarray:
    """The features from ``adaptive_rls``'s own estimator fed the same observation: its
    estimate plus the probe's inertia as the action that selects it, and ln(sigma/K)."""
    est = policy.estimator
    if not first:
        est.update_ticks(
            obs[policy.layout["probe_displacement"]], obs[policy.layout["probe_force"]]
        )
    k = float(est.stiffness) + policy.inertia_n_per_m
    if not k > 0:  # no usable estimate: the softest stiffness, the largest uncertainty
        return np.array([-1.0, 3.0], dtype=np.float32)
    rel = float(est.stiffness_variance) / k**2
    log_rel_std = np.clip(0.5 * np.log(rel), -12.0, 3.0)
    return np.array([policy.mapper.from_params(k)[0], log_rel_std], dtype=np.float32)


def test_batched_features_equal_the_paper_estimator_run_beside_each_env_bit_for_bit():
    n, seed = 2, 11
    venv = VecSchedulingFeatures(BatchedVecEnv("random_tissue", num_envs=n), "rls")
    venv.seed(seed)
    envs = [SoftContactEnv("random_tissue", backend="reduced") for _ in range(n)]
    refs = [make_policy("adaptive_rls", e) for e in envs]
    obs = venv.reset()
    singles = [e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]
    for r in refs:
        r.reset()
    steps = envs[0].unwrapped.scenario.task.max_episode_steps
    rng = np.random.default_rng(0)
    ended, ended_at = 0, [0] * n  # the step each env's episode started at
    for t in range(steps + 5):  # across the end of the first episode and its reset
        for i in range(n):
            np.testing.assert_array_equal(obs[i, :-2], singles[i])
            expected = _beside(refs[i], singles[i], first=ended_at[i] == t)
            assert obs[i, -2:].tobytes() == expected.tobytes(), (t, i, obs[i, -2:], expected)
        if t == steps // 2:
            mid = obs[:, -2].copy()
        a = rng.uniform(-0.2, 0.2, size=(n, 3)).astype(np.float32)
        obs, _, dones, infos = venv.step(a)
        for i in range(n):
            o, _, te, tr, _ = envs[i].step(a[i])
            if te or tr:
                ended += 1
                term = infos[i]["terminal_observation"]
                np.testing.assert_array_equal(term[:-2], o)
                assert term[-2:].tobytes() == _beside(refs[i], o, first=False).tobytes()
                o, _ = envs[i].reset()
                refs[i].reset()
                ended_at[i] = t + 1
            singles[i] = o
        assert list(dones) == [ended_at[i] == t + 1 for i in range(n)]
    assert ended == n  # every env crossed a reset
    # in contact mid-episode, feature 0 selects a stiffness inside the action's range
    assert np.all(np.abs(mid) < 1.0), mid


@pytest.mark.parametrize("estimator", ["rls", "rls_exp", "kf", "lockin"])
def test_gymnasium_wrapper_equals_the_batched_features(estimator):
    from baselines.wrappers import StiffnessEstimate

    env = StiffnessEstimate(SoftContactEnv("static_cubes", backend="reduced"), estimator)
    venv = VecSchedulingFeatures(BatchedVecEnv("static_cubes", num_envs=1), estimator)
    venv.seed(3)
    obs, _ = env.reset(seed=3)
    vobs = venv.reset()
    steps = env.unwrapped.scenario.task.max_episode_steps
    for _ in range(steps + 5):  # across the reset
        assert obs.tobytes() == vobs[0].tobytes()
        assert env.observation_space.contains(obs)
        a = np.full(3, 0.2, np.float32)
        obs, _, te, tr, _ = env.step(a)
        vobs, *_ = venv.step(a[None])
        if te or tr:
            obs, _ = env.reset()


def test_unknown_or_unbatchable_estimator_is_a_value_error_naming_it():
    from agents.hyperparams import load_hyperparams

    env = SoftContactEnv("static_cubes", backend="reduced")
    u = env.unwrapped
    with pytest.raises(ValueError, match="observe_estimator='batch'"):
        SchedulingFeatures(u.scenario, u.obs_layout, "batch", 1)
    with pytest.raises(ValueError, match="observe_estimator='nope'"):
        load_hyperparams("ppo", overrides={"observe_estimator": "nope"})


@pytest.mark.parametrize(
    "observe",
    [
        pytest.param({"observe_estimator": "rls"}, id="estimator"),
        pytest.param({"observe_motion": "predictive_ff", "action_mode": "gains_ff"}, id="motion"),
        # the heavy tier: both feature sets, stacked
        pytest.param(
            {
                "observe_motion": "predictive_ff",
                "observe_estimator": "lockin",
                "frame_stack": 2,
                "action_mode": "gains_ff",
            },
            id="both_stacked",
            marks=pytest.mark.slow,
        ),
    ],
)
def test_an_agent_observing_the_features_acts_on_the_leaderboard_as_it_trained(tmp_path, observe):
    """LearnedPolicy computes the features itself (one env, its own estimator and reference
    policy): its return on the validation seed is train.json's final evaluation (SB3
    evaluate_policy on the training code's vector env with the feature wrappers)."""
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
        **observe,
    }
    out = tmp_path / "run"
    train(TrainArgs("ppo", 0, out, None, sets))
    info = json.loads((out / "train.json").read_text())
    env = SoftContactEnv(
        "random_tissue", backend="reduced", action_mode=LearnedPolicy.action_mode_of(out)
    )
    policy = LearnedPolicy(env, out)
    obs, i = env.reset(seed=info["eval_seeds"][0])
    policy.reset(i)
    total, done = 0.0, False
    while not done:
        obs, r, te, tr, i = env.step(policy.act(obs, i))
        total += r
        done = te or tr
    assert total == pytest.approx(info["final_eval_return"], rel=1e-4)


def test_motion_features_give_predictive_ff_its_own_feed_forward_as_a_linear_law():
    """A MotionFeatures shadow fed predictive_ff's actions: its features reproduce the
    policy's deadbeat feed-forward through the documented linear law, every step it
    predicts (to float32 rounding)."""
    from baselines.scheduling import MotionFeatures

    env = SoftContactEnv("cardiac", backend="reduced", action_mode="gains_ff")
    ctrl = make_policy("predictive_ff", env)
    shadow = MotionFeatures(env)
    obs, info = env.reset(seed=0)
    ctrl.reset(info)
    shadow.reset(info)
    g, w = ctrl.correction, ctrl.slope_weight
    lead_step = (ctrl.step_dt + ctrl.latency_s + ctrl.lag_s) / ctrl.step_dt  # A / h
    sent, predicted, done = None, 0, False
    while not done:
        f = shadow(obs, info, sent)
        a = ctrl.act(obs, info)
        if f[4] == 1.0:
            predicted += 1
            law = g * (f[0] + f[1] + w * f[3] * lead_step) + (1.0 - g) * f[2]
            assert float(np.clip(law, -1, 1)) == pytest.approx(float(a[3]), abs=1e-6)
        else:
            assert not np.any(f)
        sent = np.asarray(a, dtype=float)
        obs, _, te, tr, info = env.step(a)
        done = te or tr
    assert predicted > 300  # in contact for most of the episode


@pytest.mark.parametrize("kind", ["batched", "dummy"])
def test_vec_motion_features_equal_one_shadow_per_env_across_a_reset(kind):
    """Both vector forms (rows of one batched backend, or single envs), their references' RLS
    estimators as one batch, equal one shadow reference per single env, bit for bit."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.features import VecMotionFeatures
    from agents.vec_env import BatchedVecEnv
    from baselines.scheduling import MotionFeatures

    n, seed = 2, 5

    def make():
        return SoftContactEnv("pulsating_membrane", backend="reduced", action_mode="gains_ff")

    if kind == "batched":
        plain = BatchedVecEnv("pulsating_membrane", num_envs=n, action_mode="gains_ff")
    else:
        plain = DummyVecEnv([make, make])
    venv = VecMotionFeatures(plain)
    assert venv._batches, "the references' RLS estimators step as one batch"
    venv.seed(seed)
    envs = [make() for _ in range(n)]
    shadows = [MotionFeatures(e) for e in envs]
    obs = venv.reset()
    singles, feats = [], []
    for i, (e, m) in enumerate(zip(envs, shadows, strict=True)):
        o, info = e.reset(seed=seed + i)
        m.reset(info)
        singles.append(o)
        feats.append(m(o, info, None))
    rng = np.random.default_rng(1)
    steps = envs[0].unwrapped.scenario.task.max_episode_steps
    ended = predicted = 0
    for _ in range(steps + 5):
        for i in range(n):
            expected = np.concatenate([singles[i], feats[i]]).astype(np.float32)
            assert obs[i].tobytes() == expected.tobytes()
        a = rng.uniform(-0.3, 0.3, size=(n, 4)).astype(np.float32)
        a[:, 3] = rng.uniform(-1.5, 1.5, size=n)  # out of range: clipped as the env does
        obs, _, dones, infos = venv.step(a)
        for i in range(n):
            sent = np.clip(a[i], -1, 1).astype(np.float32).astype(float)
            o, _, te, tr, info = envs[i].step(a[i])
            f = shadows[i](o, info, sent)
            if te or tr:
                ended += 1
                term = infos[i]["terminal_observation"]
                assert term.tobytes() == np.concatenate([o, f]).astype(np.float32).tobytes()
                o, info = envs[i].reset()
                shadows[i].reset(info)
                f = shadows[i](o, info, None)
            singles[i], feats[i] = o, f
            predicted += int(f[4] == 1.0)
            assert bool(dones[i]) == (te or tr)
    assert ended == n
    # the motion filter ran (in contact, after the warm-up) on part of the steps
    assert predicted > 50, predicted
    assert venv.observation_space.contains(obs[0])


def test_observe_motion_needs_the_feed_forward_action_and_a_motion_reference():
    from agents.hyperparams import load_hyperparams

    with pytest.raises(ValueError, match="needs action_mode='gains_ff'"):
        load_hyperparams("ppo", overrides={"observe_motion": "predictive_ff"})
    with pytest.raises(ValueError, match="observe_motion='adaptive_rls'"):
        load_hyperparams(
            "ppo", overrides={"observe_motion": "adaptive_rls", "action_mode": "gains_ff"}
        )
