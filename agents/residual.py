"""Residual agents (residual RL: Johannink et al., ICRA 2019; Silver et al., 2018): the
agent's action is added to a reference policy's action,

    a = clip(a_ref(obs, info) + s * a_agent, -1, 1)      (s: ``residual_scale``)

so an agent whose output is zero acts exactly like the reference (``baselines.policies``,
e.g. the paper's ``adaptive_rls`` or ``predictive_ff``). Training starts there: the actor's
output layer is zeroed (:func:`zero_actor_output`).

:class:`ResidualEnv` wraps one gymnasium env with its own reference policy, fed from that
env's observation and info; a vectorised training env is a ``DummyVecEnv`` of them (one
reference per sub-env).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

__all__ = ["ResidualEnv", "residual_action", "zero_actor_output"]


def residual_action(base: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """``clip(base + scale * residual, -1, 1)`` as float32."""
    # a = clip(a_ref + s a_agent, -1, 1)
    a = np.asarray(base, dtype=np.float64) + scale * np.asarray(residual, dtype=np.float64)
    return np.clip(a, -1.0, 1.0).astype(np.float32)


class ResidualEnv(gym.Wrapper):
    """The env as a residual agent sees it: its action is the residual on top of reference
    policy ``base`` (a ``baselines.policies`` name), scaled by ``scale``."""

    def __init__(self, env: gym.Env, base: str, scale: float = 1.0):
        from baselines.policies import make_policy

        super().__init__(env)
        if not scale > 0:
            raise ValueError(f"residual_scale={scale!r}: must be > 0")
        self.base = make_policy(base, env)
        self.scale = float(scale)
        self._obs = None
        self._info: dict = {}

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.base.reset(info)
        self._obs, self._info = obs, info
        return obs, info

    def step(self, action):
        a = residual_action(self.base.act(self._obs, self._info), action, self.scale)
        obs, reward, terminated, truncated, info = self.env.step(a)
        self._obs, self._info = obs, info
        return obs, reward, terminated, truncated, info


def zero_actor_output(model) -> None:
    """Zero the weights and bias of the actor's output layer (SAC, TQC, TD3, PPO,
    RecurrentPPO), so that the deterministic action is 0: a residual agent starts as its
    reference policy."""
    import torch

    policy = model.policy
    layers = []
    if hasattr(policy, "action_net"):  # PPO, RecurrentPPO: the Gaussian's mean
        layers.append(policy.action_net)
    actor = getattr(policy, "actor", None)
    if actor is not None:
        mu = actor.mu
        # SAC / TQC: a Linear before tanh; TD3: Sequential(..., Linear, Tanh)
        layers.append(mu if isinstance(mu, torch.nn.Linear) else mu[-2])
    if not layers:
        raise ValueError(f"{type(model).__name__}: no actor output layer to zero")
    with torch.no_grad():
        for layer in layers:
            layer.weight.zero_()
            layer.bias.zero_()
    target = getattr(policy, "actor_target", None)
    if target is not None:
        target.load_state_dict(actor.state_dict())
