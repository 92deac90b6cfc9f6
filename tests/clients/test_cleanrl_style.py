"""A CleanRL-style PPO loop: the env setup of cleanrl's ``ppo_continuous_action.py`` on
gymnasium 1.x (its wrappers, its episode-return logging), a few updates, on gymnasium's
SyncVectorEnv of single envs and on the native vector env. The logged returns must be the
episodes' real (unnormalised) returns: a recorder under the wrappers checks them."""

import gymnasium as gym
import numpy as np
import pytest

import softcontact_env  # noqa: F401  (registers the IDs)

torch = pytest.importorskip("torch")
from torch import nn  # noqa: E402
from torch.distributions.normal import Normal  # noqa: E402

ENV_ID = "SoftContact/StaticCubes-Reduced-v0"
DURATION_S = 0.4  # 20 steps an episode


class _RawReturns(gym.Wrapper):
    """Under cleanrl's wrappers: each ended episode's raw return and length."""

    def __init__(self, env, sink):
        super().__init__(env)
        self.sink, self.ret, self.len = sink, 0.0, 0

    def reset(self, **kwargs):
        self.ret, self.len = 0.0, 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, r, te, tr, info = self.env.step(action)
        self.ret += float(r)
        self.len += 1
        if te or tr:
            self.sink.append((self.ret, self.len))
        return obs, r, te, tr, info


class _RawReturnsVec(gym.vector.VectorWrapper):
    """The same for a vector env, in its autoreset mode."""

    def __init__(self, env, sink):
        super().__init__(env)
        self.sink = sink
        self.same_step = env.metadata["autoreset_mode"] is gym.vector.AutoresetMode.SAME_STEP

    def reset(self, **kwargs):
        self.ret = np.zeros(self.num_envs)
        self.len = np.zeros(self.num_envs, int)
        self.live = np.ones(self.num_envs, bool)
        return self.env.reset(**kwargs)

    def step(self, actions):
        obs, r, te, tr, info = self.env.step(actions)
        self.ret[self.live] += r[self.live]
        self.len[self.live] += 1
        done = te | tr
        for i in np.flatnonzero(done):
            self.sink.append((self.ret[i], int(self.len[i])))
        self.ret[done], self.len[done] = 0.0, 0
        self.live = np.ones(self.num_envs, bool) if self.same_step else ~done
        return obs, r, te, tr, info


def make_env(env_id, gamma, sink):
    """cleanrl's ppo_continuous_action.make_env (gymnasium 1.x), the recorder at the bottom."""

    def thunk():
        env = gym.make(env_id, duration_s=DURATION_S)
        env = _RawReturns(env, sink)
        env = gym.wrappers.FlattenObservation(env)
        env = gym.wrappers.RecordEpisodeStatistics(env)
        env = gym.wrappers.ClipAction(env)
        env = gym.wrappers.NormalizeObservation(env)
        env = gym.wrappers.TransformObservation(
            env, lambda obs: np.clip(obs, -10, 10), env.observation_space
        )
        env = gym.wrappers.NormalizeReward(env, gamma=gamma)
        env = gym.wrappers.TransformReward(env, lambda reward: np.clip(reward, -10, 10))
        return env

    return thunk


def make_native(env_id, num_envs, gamma, sink, mode):
    """The same wrappers, vector versions, on the native vector env."""
    envs = gym.make_vec(env_id, num_envs=num_envs, duration_s=DURATION_S, autoreset_mode=mode)
    envs = _RawReturnsVec(envs, sink)
    envs = gym.wrappers.vector.RecordEpisodeStatistics(envs)
    envs = gym.wrappers.vector.ClipAction(envs)
    envs = gym.wrappers.vector.NormalizeObservation(envs)
    envs = gym.wrappers.vector.TransformObservation(envs, lambda obs: np.clip(obs, -10, 10))
    envs = gym.wrappers.vector.NormalizeReward(envs, gamma=gamma)
    envs = gym.wrappers.vector.TransformReward(envs, lambda reward: np.clip(reward, -10, 10))
    return envs


def layer_init(layer, std=2**0.5, bias_const=0.0):
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias_const)
    return layer


class Agent(nn.Module):
    def __init__(self, envs):
        super().__init__()
        n_obs = int(np.prod(envs.single_observation_space.shape))
        n_act = int(np.prod(envs.single_action_space.shape))
        self.critic = nn.Sequential(
            layer_init(nn.Linear(n_obs, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 1), std=1.0),
        )
        self.actor_mean = nn.Sequential(
            layer_init(nn.Linear(n_obs, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, n_act), std=0.01),
        )
        self.actor_logstd = nn.Parameter(torch.zeros(1, n_act))

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        mean = self.actor_mean(x)
        probs = Normal(mean, torch.exp(self.actor_logstd.expand_as(mean)))
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)


def logged_returns(infos):
    """cleanrl's logging on gymnasium 1.x: ``infos["episode"]`` under NEXT_STEP (and the
    vector RecordEpisodeStatistics in every mode), ``infos["final_info"]["episode"]`` for
    single-env statistics under SAME_STEP."""
    for source in (infos, infos.get("final_info", {})):
        if "episode" in source:
            for i in np.flatnonzero(source["_episode"]):
                yield float(source["episode"]["r"][i]), int(source["episode"]["l"][i])


def ppo(envs, num_steps=32, updates=3, epochs=2, minibatches=4, gamma=0.99, seed=1):
    """cleanrl's PPO update, shortened; returns the logged (return, length) pairs."""
    torch.manual_seed(seed)
    n = envs.num_envs
    agent = Agent(envs)
    optimizer = torch.optim.Adam(agent.parameters(), lr=3e-4, eps=1e-5)
    obs_shape, act_shape = envs.single_observation_space.shape, envs.single_action_space.shape
    obs = torch.zeros((num_steps, n, *obs_shape))
    actions = torch.zeros((num_steps, n, *act_shape))
    logprobs, rewards, dones, values = (torch.zeros((num_steps, n)) for _ in range(4))
    logged = []
    next_obs, _ = envs.reset(seed=seed)
    next_obs, next_done = torch.Tensor(next_obs), torch.zeros(n)
    for _ in range(updates):
        for step in range(num_steps):
            obs[step], dones[step] = next_obs, next_done
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
                values[step] = value.flatten()
            actions[step], logprobs[step] = action, logprob
            next_obs, reward, terminations, truncations, infos = envs.step(action.cpu().numpy())
            next_done = np.logical_or(terminations, truncations)
            rewards[step] = torch.tensor(reward).view(-1)
            next_obs, next_done = torch.Tensor(next_obs), torch.Tensor(next_done)
            logged.extend(logged_returns(infos))
        with torch.no_grad():
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages = torch.zeros_like(rewards)
            lastgaelam = 0
            for t in reversed(range(num_steps)):
                nextnonterminal = 1.0 - (next_done if t == num_steps - 1 else dones[t + 1])
                nextvalues = next_value if t == num_steps - 1 else values[t + 1]
                delta = rewards[t] + gamma * nextvalues * nextnonterminal - values[t]
                advantages[t] = lastgaelam = delta + gamma * 0.95 * nextnonterminal * lastgaelam
            returns = advantages + values
        b_obs, b_act = obs.reshape((-1, *obs_shape)), actions.reshape((-1, *act_shape))
        b_logprobs, b_adv = logprobs.reshape(-1), advantages.reshape(-1)
        b_returns = returns.reshape(-1)
        batch = num_steps * n
        for _ in range(epochs):
            for mb in np.array_split(np.random.default_rng(seed).permutation(batch), minibatches):
                _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb], b_act[mb])
                ratio = (newlogprob - b_logprobs[mb]).exp()
                adv = (b_adv[mb] - b_adv[mb].mean()) / (b_adv[mb].std() + 1e-8)
                pg_loss = torch.max(-adv * ratio, -adv * torch.clamp(ratio, 0.8, 1.2)).mean()
                v_loss = 0.5 * ((newvalue.view(-1) - b_returns[mb]) ** 2).mean()
                loss = pg_loss - 0.0 * entropy.mean() + 0.5 * v_loss
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
                optimizer.step()
    envs.close()
    return logged


def _check(logged, real, n_envs):
    # 3 updates x 32 steps x n_envs, 20-step episodes (shorter when one ends unsafely)
    assert len(logged) >= 4 * n_envs
    assert len(logged) == len(real)
    np.testing.assert_allclose(sorted(logged), sorted(real), rtol=1e-6)
    assert all(r < 0 and 1 <= n <= 20 for r, n in logged)


@pytest.mark.slow  # ~10 s: 3 PPO updates
@pytest.mark.parametrize("mode", ["NextStep", "SameStep"])
def test_cleanrl_ppo_on_sync_vector_env_logs_real_returns(mode):
    real = []
    envs = gym.vector.SyncVectorEnv(
        [make_env(ENV_ID, 0.99, real) for _ in range(4)], autoreset_mode=mode
    )
    _check(ppo(envs), real, 4)


@pytest.mark.slow  # ~10 s: 3 PPO updates
def test_cleanrl_ppo_on_the_native_vector_env_logs_real_returns():
    # NEXT_STEP: gymnasium's vector observation wrappers refuse SAME_STEP
    real = []
    _check(ppo(make_native(ENV_ID, 4, 0.99, real, "NextStep")), real, 4)
