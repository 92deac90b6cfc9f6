"""The agent kinds of configs/training/agents.yaml: sb3-contrib TQC and RecurrentPPO, frame
stacks, residual agents. Each trains briefly and loads back as a LearnedPolicy that acts like
the trained model (its return on the validation seed is train.json's final evaluation)."""

import json

import numpy as np
import pytest

from agents.policy import LearnedPolicy
from agents.train import TrainArgs, train
from softcontact_env.envs import SoftContactEnv

OFF_POLICY = {
    "total_timesteps": 200,
    "n_envs": 2,
    "n_eval_episodes": 1,
    "eval_freq": 1000,
    "learning_starts": 50,
    "batch_size": 32,
    "buffer_size": 1000,
    "gradient_steps": 1,
}
ON_POLICY = {
    "total_timesteps": 256,
    "n_envs": 4,
    "n_steps": 32,
    "batch_size": 64,
    "n_eval_episodes": 1,
    "eval_freq": 1000,
}


def _episode_return(policy_fn, env, seed):
    obs, info = env.reset(seed=seed)
    policy_fn.reset(info)
    total, done, actions = 0.0, False, []
    while not done:
        a = policy_fn.act(obs, info)
        actions.append(a)
        obs, r, te, tr, info = env.step(a)
        total += r
        done = te or tr
    return total, np.array(actions)


@pytest.mark.parametrize(
    "agent,sets",
    [
        # every kind trains for 2-5 s: the slow tier
        pytest.param("tqc", OFF_POLICY, marks=pytest.mark.slow),
        pytest.param("recurrent_ppo", ON_POLICY, marks=pytest.mark.slow),
        pytest.param("sac_stack4", OFF_POLICY, marks=pytest.mark.slow),
        pytest.param("residual_sac_predictive_ff", OFF_POLICY, marks=pytest.mark.slow),
        # a residual on the motion reference it observes: one policy gives both
        pytest.param("residual_ppo_predictive_ff", ON_POLICY, marks=pytest.mark.slow),
        # a residual on the paper's method that observes predictive_ff's motion filter
        pytest.param("residual_ppo_adaptive_rls", ON_POLICY, marks=pytest.mark.slow),
        # trained on randomised scenarios, evaluated on the nominal
        pytest.param("sac_dr", OFF_POLICY, marks=pytest.mark.slow),
        # the batched form: 2 groups of the 4 envs, each its own draw of the loop
        pytest.param(
            "ppo_ffs_dr",
            {**ON_POLICY, "domain_randomization_groups": 2},
            marks=pytest.mark.slow,
        ),
    ],
)
def test_agent_trains_and_loads_back_as_a_learned_policy_acting_like_the_model(
    agent, sets, tmp_path
):
    out = tmp_path / agent
    train(TrainArgs(agent, 0, out, None, dict(sets)))
    info = json.loads((out / "train.json").read_text())
    env = SoftContactEnv(
        "random_tissue", backend="reduced", action_mode=LearnedPolicy.action_mode_of(out)
    )
    policy = LearnedPolicy(env, out)
    assert policy.name == f"{agent}-seed0"
    ret, actions = _episode_return(policy, env, info["eval_seeds"][0])
    # the same episode as SB3's evaluate_policy in training (frame stack, LSTM state, the
    # residual's reference policy all reproduced)
    assert ret == pytest.approx(info["final_eval_return"], rel=1e-4)
    # a second episode from reset acts the same (LSTM state and frame stack reset)
    again, actions2 = _episode_return(policy, env, info["eval_seeds"][0])
    assert np.array_equal(actions, actions2)


@pytest.mark.slow
def test_a_residual_agent_with_a_zero_residual_acts_exactly_like_its_base_policy(tmp_path):
    from baselines.policies import make_policy

    out = tmp_path / "res"
    # no gradient step (learning starts after the budget): the zeroed actor output stays 0
    sets = {**OFF_POLICY, "learning_starts": 10_000}
    train(TrainArgs("residual_sac_adaptive_rls", 0, out, None, sets))
    env = SoftContactEnv("pulsating_membrane", backend="reduced")
    agent_actions = _episode_return(LearnedPolicy(env, out), env, 3)[1]
    base_actions = _episode_return(make_policy("adaptive_rls", env), env, 3)[1]
    assert np.array_equal(agent_actions, base_actions)


def test_residual_env_with_zero_actions_is_its_base_policy():
    from agents.residual import ResidualEnv
    from baselines.policies import make_policy

    mk = lambda: SoftContactEnv("cardiac", backend="reduced", action_mode="gains_ff")  # noqa: E731
    res = ResidualEnv(mk(), "predictive_ff", 0.5)
    ref_env = mk()
    base = make_policy("predictive_ff", ref_env)
    o1, i1 = res.reset(seed=2)
    o2, i2 = ref_env.reset(seed=2)
    base.reset(i2)
    for _ in range(80):
        o1, r1, *_ = res.step(np.zeros(4, dtype=np.float32))
        o2, r2, *_, i2 = ref_env.step(base.act(o2, i2))
        assert np.array_equal(o1, o2) and r1 == r2
    # a non-zero residual changes the action by scale * residual (clipped)
    from agents.residual import residual_action

    assert residual_action([0.9, 0.0], [1.0, -0.5], 0.5).tolist() == [1.0, -0.25]


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_actor_output_init_starts_a_from_scratch_agent_near_the_zero_action(tmp_path, algo):
    """``actor_output_init`` (DDPG's U[-3e-3, 3e-3] output layer): the first deterministic
    actions lie near 0, 10x nearer than with SB3's default init; the target actor is the
    actor, and the same seed draws the same layer; a negative bound is refused."""
    import torch

    from agents.train import build_run

    def first_actions(sets):
        r = build_run(TrainArgs(algo, 0, tmp_path / "run", None, {**OFF_POLICY, **sets}))
        try:
            obs = r.venv.reset()
            actions, _ = r.model.predict(obs, deterministic=True)
            layer = r.model.policy.actor.mu
            layer = layer if isinstance(layer, torch.nn.Linear) else layer[-2]
            weights = layer.weight.detach().clone()
            target = getattr(r.model.policy, "actor_target", None)
            if target is not None:
                for a, b in zip(
                    r.model.policy.actor.state_dict().values(),
                    target.state_dict().values(),
                    strict=True,
                ):
                    assert torch.equal(a, b)
            return np.abs(actions).max(), weights
        finally:
            r.venv.close()
            r.eval_env.close()

    small, w1 = first_actions({"actor_output_init": 3e-3})
    _, w2 = first_actions({"actor_output_init": 3e-3})
    default, _ = first_actions({})
    assert float(w1.abs().max()) <= 3e-3 and torch.equal(w1, w2)
    # (measured: 0.002 against SB3's default init's 0.097 on the reset observations)
    assert small < 0.01 and small < default / 10
    with pytest.raises(ValueError, match="actor_output_init"):
        first_actions({"actor_output_init": -1.0})
