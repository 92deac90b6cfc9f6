"""One episode of a reference policy and its metrics, for the studies.

The same loop and metrics as the leaderboard's episodes (:class:`softcontact_env.rollout.
Rollout`, whose ``metrics`` fill a row of ``episodes.csv``), without the leaderboard: the
studies sit below it in the layers.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["reference_episode"]


def reference_episode(
    policy: str | Callable[..., Any],
    scenario: str,
    backend: str,
    seed: int,
    overrides: tuple | dict = (),
    settle_s: float = 1.0,
) -> dict[str, Any]:
    """The metrics of one episode (:attr:`RolloutResult.metrics`: ``rmse_n``, ``ripple_n``,
    ``k_hat_error``, ``unsafe`` ...).

    ``policy`` is a name of :data:`baselines.policies.POLICIES` or a policy class that takes
    the env as its one argument; ``overrides`` are dotted scenario keys (a mapping or its
    sorted items); ``settle_s`` (s) is the settling time the metrics skip after first
    contact, the leaderboard's default."""
    from baselines.policies import POLICIES, make_policy
    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.rollout import Rollout

    cls = POLICIES[policy] if isinstance(policy, str) and policy in POLICIES else policy
    if isinstance(cls, str):
        raise ValueError(f"policy={policy!r}: must be one of {sorted(POLICIES)} or a class")
    env = SoftContactEnv(
        scenario,
        backend=backend,
        action_mode=getattr(cls, "action_mode", "gains"),
        overrides=dict(overrides),
    )
    try:
        built = make_policy(policy, env) if isinstance(policy, str) else cls(env)
        return dict(Rollout(env, built, settle_s=settle_s).run(seed).metrics)
    finally:
        env.close()
