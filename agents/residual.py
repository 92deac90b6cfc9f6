"""Residual agents (residual RL: Johannink et al., ICRA 2019; Silver et al., 2018): the
agent's action is added to a reference policy's action,

    a = clip(a_ref(obs, info) + s * a_agent, -1, 1)      (s: ``residual_scale``)

so an agent whose output is zero acts exactly like the reference (``baselines.policies``,
e.g. the paper's ``adaptive_rls`` or ``predictive_ff``). Training starts there: the actor's
output layer is zeroed (:func:`zero_actor_output`). A reference whose state depends on what
it commanded (``predictive_ff``'s reference tracker) is told the sum that ran, not its own
proposal (:func:`follow`): otherwise its model of the tool's depth drifts by the residual's
integral.

A residual agent that also observes its reference's motion filter (``observe_motion`` set to
its ``residual`` in ``agents.yaml``) trains on :class:`agents.features.VecMotionFeatures` with
``residual_scale``: the features and the reference's proposal come from one policy per
sub-env. A residual on a reference without a motion filter (the paper's ``adaptive_rls``)
may observe another reference's (``observe_motion: predictive_ff``): a
:class:`ResidualVecEnv` over :class:`agents.features.VecMotionFeatures`, whose filters follow
the sums that ran.

:class:`ResidualEnv` wraps one gymnasium env with its own reference policy, fed from that
env's observation and info (for users and rl-zoo3). :class:`ResidualVecEnv` is the vectorised
form the agents train and evaluate on (:func:`agents.train._vec_env`): the batched reduced
backend (or a ``DummyVecEnv`` of plain envs) with one reference policy per sub-env whose RLS
estimators step as one batch
(:class:`baselines.estimators.RowBatch`, bit-identical rows); it gives the same observations,
rewards, dones and infos as a ``DummyVecEnv`` of :class:`ResidualEnv`
(``tests/agents/test_residual_vec_env.py``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper

__all__ = [
    "ResidualEnv",
    "ResidualVecEnv",
    "follow",
    "init_actor_output",
    "residual_action",
    "residual_sum",
    "zero_actor_output",
]


def residual_sum(base: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """``clip(base + scale * residual, -1, 1)`` in float64: the action the reference is told
    ran (:func:`follow`); with a zero residual, the reference's own action bit for bit."""
    # a = clip(a_ref + s a_agent, -1, 1)
    a = np.asarray(base, dtype=np.float64) + scale * np.asarray(residual, dtype=np.float64)
    return np.clip(a, -1.0, 1.0)


def residual_action(base: np.ndarray, residual: np.ndarray, scale: float) -> np.ndarray:
    """``clip(base + scale * residual, -1, 1)`` as float32 (what is sent to the env)."""
    return residual_sum(base, residual, scale).astype(np.float32)


def follow(base, obs, info, sent):
    """The reference's action on ``obs`` after the action ``sent`` ran (None at a reset):
    a reference whose state depends on what it commanded (the motion-compensating ones,
    :meth:`baselines.policies.PredictiveFeedForward.act_after`: its reference tracker rebuilds
    the commanded depth) follows the residual agent's sum instead of its own proposal, which
    did not run; the others act on ``obs`` alone. With a zero residual ``sent`` is the
    reference's own proposal and this is its ``act`` bit for bit."""
    act_after = getattr(base, "act_after", None)
    if act_after is None:
        return base.act(obs, info)
    return act_after(obs, info, sent)


class ResidualEnv(gym.Wrapper):
    """The env as a residual agent sees it: its action is the residual on top of reference
    policy ``base`` (a ``baselines.policies`` name), scaled by ``scale``. One env with its
    own reference (for users and rl-zoo3); many envs: :class:`ResidualVecEnv`, the same
    rollouts with the references' RLS estimators stepped as one batch."""

    def __init__(self, env: gym.Env, base: str, scale: float = 1.0):
        from baselines.policies import make_policy

        super().__init__(env)
        if not scale > 0:
            raise ValueError(f"residual_scale={scale!r}: must be > 0")
        self.base = make_policy(base, env)
        self.scale = float(scale)
        self._obs = None
        self._info: dict = {}
        self._sent: np.ndarray | None = None

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.base.reset(info)
        self._obs, self._info, self._sent = obs, info, None
        return obs, info

    def step(self, action):
        # the reference follows the sum that ran last step (follow), then proposes
        ref = follow(self.base, self._obs, self._info, self._sent)
        self._sent = residual_sum(ref, action, self.scale)
        obs, reward, terminated, truncated, info = self.env.step(self._sent.astype(np.float32))
        self._obs, self._info = obs, info
        return obs, reward, terminated, truncated, info


class ResidualVecEnv(VecEnvWrapper):
    """A vector env of plain envs as residual agents see it: sub-env ``i``'s action is
    the residual on top of its own reference policy ``base`` (a ``baselines.policies`` name),
    scaled by ``scale``, as in a ``DummyVecEnv`` of :class:`ResidualEnv` but with the
    references' RLS estimators stepped as one batch
    (:func:`baselines.estimators.share_estimators`: when they are batchable and of equal
    settings; otherwise each keeps its own).

    Each step runs the batch on every sub-env's probe samples of its current observation,
    then each reference acts on its observation and info. SB3's auto-reset: a sub-env whose
    episode ended is reset by the ``DummyVecEnv``; its reference is reset with that env's
    reset info (``reset_infos``) and acts on the reset observation next step, exactly as
    :class:`ResidualEnv` does.

    Parameters
    ----------
    venv : BatchedVecEnv or DummyVecEnv, or a VecEnvWrapper of one
        The plain envs: rows of the batched reduced backend (each reference policy built on
        its row, :class:`softcontact_env.backends.rows.RowEnv`: what training uses), or a
        ``DummyVecEnv`` of plain envs (e.g. reduced ``SoftContactEnv``; each reference built
        on its sub-env); or those under a wrapper that appends observation columns
        (:class:`agents.features.VecMotionFeatures` of another reference's motion filter,
        which then follows the sums that ran): the reference reads the env's own columns
        (its ``obs_layout``) and ignores the appended ones.
    base : str
        The reference policy.
    scale : float
        ``residual_scale`` (> 0): ``a = clip(a_ref + scale * a_agent, -1, 1)``.
    """

    def __init__(self, venv, base: str, scale: float = 1.0):
        from agents.features import VecMotionFeatures, VecSchedulingFeatures
        from agents.vec_env import BatchedVecEnv
        from baselines.estimators import share_estimators
        from baselines.policies import make_policy
        from softcontact_env.backends.rows import RowEnv

        # the plain envs, under the wrappers that only append observation columns, if any
        # (a normalising or stacking wrapper would change the columns the reference reads)
        inner = venv
        while isinstance(inner, VecEnvWrapper):
            if not isinstance(inner, (VecMotionFeatures, VecSchedulingFeatures)):
                raise ValueError(
                    f"venv={type(inner).__name__}: a ResidualVecEnv goes under VecNormalize, "
                    "VecFrameStack and VecMonitor, over the plain envs or a wrapper that "
                    "appends observations (VecMotionFeatures, VecSchedulingFeatures)"
                )
            if getattr(inner, "residual_scale", None) is not None:
                raise ValueError(
                    f"residual_scale={inner.residual_scale!r}: this VecMotionFeatures already "
                    "adds a residual to its own reference; a ResidualVecEnv over it would add "
                    "a second one"
                )
            inner = inner.venv
        if isinstance(inner, BatchedVecEnv):
            envs = [RowEnv(inner.sim, i) for i in range(inner.num_envs)]
        elif isinstance(inner, DummyVecEnv):
            envs = inner.envs
        else:
            raise ValueError(
                f"venv={type(inner).__name__}: must be a BatchedVecEnv or a DummyVecEnv of "
                "plain envs, or a wrapper of one that appends observations (VecMotionFeatures)"
            )
        #: the plain envs' VecEnv (its reset infos are the episodes'; a wrapper's stay empty)
        self._plain = inner
        if not scale > 0:
            raise ValueError(f"residual_scale={scale!r}: must be > 0")
        super().__init__(venv)
        self._rows = isinstance(inner, BatchedVecEnv)
        self.bases = [make_policy(base, env) for env in envs]
        self.scale = float(scale)
        self._batches = share_estimators(self.bases)
        layout = envs[0].unwrapped.obs_layout
        self._disp = layout["probe_displacement"]
        self._force = layout["probe_force"]
        self._obs: np.ndarray | None = None
        self._infos: list[dict] = [{} for _ in range(self.num_envs)]
        # per sub-env, the action that ran last (None after a reset), as ResidualEnv's
        self._sent: list[np.ndarray | None] = [None] * self.num_envs

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.reset_infos = self._plain.reset_infos
        for base, info in zip(self.bases, self.reset_infos, strict=True):
            # (a RowEnv gives its policy the row's tissue; a single env's reset info)
            base.reset(None if self._rows else info)
        self._obs, self._infos = np.array(obs), list(self.reset_infos)
        self._sent = [None] * self.num_envs
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        obs, infos = self._obs, self._infos
        if obs is None:
            raise RuntimeError("ResidualVecEnv: step before reset")
        for batch in self._batches:
            batch.step(obs[:, self._disp], obs[:, self._force])
        ref = np.stack(
            [follow(b, obs[i], infos[i], self._sent[i]) for i, b in enumerate(self.bases)]
        )
        total = residual_sum(ref, actions, self.scale)
        self._sent = list(total)
        self.venv.step_async(total.astype(np.float32))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.reset_infos = self._plain.reset_infos
        self._infos = list(infos)
        for i in np.flatnonzero(dones):
            # auto-reset: obs[i] is the reset observation, the reference starts over
            self.bases[i].reset(None if self._rows else self.reset_infos[i])
            self._infos[i] = self.reset_infos[i]
            self._sent[i] = None
        self._obs = np.array(obs)
        return obs, rewards, dones, infos


def _actor_output_layers(model) -> list:
    """The actor's output layers of an SB3 model (SAC, TQC, TD3, PPO, RecurrentPPO)."""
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
        raise ValueError(f"{type(model).__name__}: no actor output layer")
    return layers


def _sync_actor_target(model) -> None:
    policy = model.policy
    target = getattr(policy, "actor_target", None)
    if target is not None:
        target.load_state_dict(policy.actor.state_dict())


def zero_actor_output(model) -> None:
    """Zero the weights and bias of the actor's output layer (SAC, TQC, TD3, PPO,
    RecurrentPPO), so that the deterministic action is 0: a residual agent starts as its
    reference policy."""
    import torch

    with torch.no_grad():
        for layer in _actor_output_layers(model):
            layer.weight.zero_()
            layer.bias.zero_()
    _sync_actor_target(model)


def init_actor_output(model, bound: float) -> None:
    """Draw the weights and bias of the actor's output layer from ``U[-bound, bound]``, as
    DDPG does (Lillicrap et al., ICLR 2016: 3e-3), from torch's generator (seeded by the
    model's seed): a from-scratch agent's first actions are near 0 (the middle of every
    action coordinate: ``K_hat`` at the geometric middle of its range, the nominal PI gains,
    no feed-forward), with the hidden layers' random features intact (``agents.yaml``:
    ``actor_output_init``; measured on the reset observations: |a| <= 0.002 at 3e-3, 0.1
    with SB3's default init)."""
    import torch

    if not (bound >= 0 and np.isfinite(bound)):
        raise ValueError(f"actor_output_init={bound!r}: must be a finite number >= 0")
    with torch.no_grad():
        for layer in _actor_output_layers(model):
            layer.weight.uniform_(-bound, bound)
            layer.bias.uniform_(-bound, bound)
    _sync_actor_target(model)
