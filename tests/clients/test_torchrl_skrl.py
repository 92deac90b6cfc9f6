"""TorchRL and skrl on the registered IDs: short real runs of each client's own code (the
``clients`` extra). TorchRL keeps ``backend=`` for itself, so it reaches the backends through
the per-backend IDs; both want the native vector env in ``SAME_STEP`` mode."""

import functools

import gymnasium as gym
import numpy as np
import pytest

import softcontact_env  # noqa: F401  (registers the IDs)

torchrl = pytest.importorskip("torchrl")
pytest.importorskip("tensordict")

from torchrl.envs import GymEnv, GymWrapper, ParallelEnv  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

SHORT = {"duration_s": 0.2}  # 10 steps an episode


@pytest.mark.slow  # ~8 s: the first reduced env compiles its kernels when the cache is cold
@pytest.mark.parametrize(
    ("env_id", "backend"),
    [("SoftContact/StaticCubes-Reduced-v0", "reduced"), ("SoftContact/Cardiac-Arm-v0", "pybullet")],
)
def test_torchrl_gym_env_on_each_backend(env_id, backend):
    env = GymEnv(env_id, **SHORT)
    assert env._env.unwrapped.backend_name == backend
    check_env_specs(env)
    td = env.rollout(25, break_when_any_done=False)
    assert td.batch_size == (25,)
    assert int(td["next", "done"].sum()) == 2  # two 10-step episodes ended
    assert np.isfinite(td["next", "reward"].numpy()).all()
    env.close()


def test_torchrl_wraps_the_native_vector_env_in_same_step_mode():
    venv = gym.make_vec(
        "SoftContact/StaticCubes-Reduced-v0", num_envs=4, autoreset_mode="SameStep", **SHORT
    )
    env = GymWrapper(venv)
    check_env_specs(env)
    td = env.rollout(25, break_when_any_done=False)
    assert td.batch_size == (4, 25)
    assert int(td["next", "done"].sum()) == 8  # each sub-environment ended two episodes
    # SAME_STEP: no zero-reward reset transition in the data
    assert (td["next", "reward"] != 0).all()
    env.close()


def test_torchrl_refuses_next_step_as_it_says():
    venv = gym.make_vec("SoftContact/StaticCubes-Reduced-v0", num_envs=2, **SHORT)
    with pytest.raises(Exception, match="SAME_STEP or DISABLED"):
        GymWrapper(venv)


@pytest.mark.slow  # ~20 s: two worker processes import torch and the env
def test_torchrl_parallel_env():
    # a worker process imports nothing: "module:ID" makes gymnasium import the IDs
    make = functools.partial(GymEnv, "softcontact_env:SoftContact/StaticCubes-Reduced-v0", **SHORT)
    env = ParallelEnv(2, make)
    try:
        check_env_specs(env)
        td = env.rollout(12, break_when_any_done=False)
        assert td.batch_size == (2, 12)
        assert int(td["next", "done"].sum()) == 2
    finally:
        env.close()


def _skrl_ppo(env, timesteps):
    """skrl's PPO and SequentialTrainer on ``env`` (wrapped by skrl's ``wrap_env``), small
    networks; returns the agent's memory."""
    import torch
    from skrl.agents.torch.ppo import PPO, PPO_CFG
    from skrl.envs.wrappers.torch import wrap_env
    from skrl.memories.torch import RandomMemory
    from skrl.models.torch import DeterministicMixin, GaussianMixin, Model
    from skrl.trainers.torch import SequentialTrainer

    class Policy(GaussianMixin, Model):
        def __init__(self, observation_space, action_space):
            Model.__init__(self, observation_space=observation_space, action_space=action_space)
            GaussianMixin.__init__(self, clip_actions=True)
            self.net = torch.nn.Sequential(
                torch.nn.Linear(self.num_observations, 32),
                torch.nn.Tanh(),
                torch.nn.Linear(32, self.num_actions),
            )
            self.log_std = torch.nn.Parameter(torch.zeros(self.num_actions))

        def compute(self, inputs, role=""):
            return self.net(inputs["observations"]), {"log_std": self.log_std}

    class Value(DeterministicMixin, Model):
        def __init__(self, observation_space, action_space):
            Model.__init__(self, observation_space=observation_space, action_space=action_space)
            DeterministicMixin.__init__(self)
            self.net = torch.nn.Sequential(
                torch.nn.Linear(self.num_observations, 32), torch.nn.Tanh(), torch.nn.Linear(32, 1)
            )

        def compute(self, inputs, role=""):
            return self.net(inputs["observations"]), {}

    torch.manual_seed(0)
    env = wrap_env(env, wrapper="gymnasium")
    spaces = (env.observation_space, env.action_space)
    cfg = PPO_CFG(rollouts=32, learning_epochs=2, mini_batches=2)
    cfg.experiment.write_interval = 0  # no TensorBoard files, no checkpoints
    cfg.experiment.checkpoint_interval = 0
    memory = RandomMemory(memory_size=32, num_envs=env.num_envs)
    agent = PPO(
        models={"policy": Policy(*spaces), "value": Value(*spaces)},
        memory=memory,
        observation_space=spaces[0],
        action_space=spaces[1],
        cfg=cfg,
    )
    trainer_cfg = {"timesteps": timesteps, "headless": True, "disable_progressbar": True}
    SequentialTrainer(
        env=env, agents=agent, cfg={**trainer_cfg, "close_environment_at_exit": False}
    ).train()
    return memory, env


@pytest.mark.slow  # ~10 s: a few hundred steps of skrl's PPO on a single env and a vector env
def test_skrl_wrap_env_and_ppo_single_and_vector(tmp_path, monkeypatch):
    pytest.importorskip("skrl")
    monkeypatch.chdir(tmp_path)  # skrl's experiment folder, if it writes one
    single = gym.make("SoftContact/StaticCubes-Reduced-v0", duration_s=0.4)
    memory, env = _skrl_ppo(single, 200)
    assert env.num_envs == 1
    assert memory.get_tensor_by_name("truncated").any()
    venv = gym.make_vec(
        "SoftContact/StaticCubes-Reduced-v0", num_envs=4, autoreset_mode="SameStep", duration_s=0.4
    )
    memory, env = _skrl_ppo(venv, 200)
    assert env.num_envs == 4
    rewards = memory.get_tensor_by_name("rewards")
    assert memory.get_tensor_by_name("truncated").any()
    # SAME_STEP: every transition is real (NEXT_STEP would add a zero-reward reset step)
    assert (rewards != 0).all() and np.isfinite(rewards.numpy()).all()
