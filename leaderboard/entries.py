"""What a policy argument names, and building it for an env (the leaderboard, ``softcontact-eval``
and the video recorder take the same three forms).

* a reference policy of :mod:`baselines.policies` by name (``adaptive_rls``);
* a user's class or factory, ``module:Class`` (:func:`leaderboard.suite.load_user_policy`);
* a ``softcontact-train`` run folder (``results/agents/sac-seed0``): a trained agent,
  :class:`agents.policy.LearnedPolicy`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from leaderboard.suite import load_user_policy, policy_label

__all__ = ["PolicyEntry", "resolve_policy"]


@dataclass(frozen=True)
class PolicyEntry:
    """One policy entry: ``spec`` is a reference name or ``module:Class``; with ``agent_dir``
    it is the trained agent in that folder (``spec`` its name)."""

    spec: str
    agent_dir: str | None = None

    @property
    def label(self) -> str:
        """The name it is reported under (a user class's attribute name)."""
        return policy_label(self.spec)

    def action_mode(self) -> str:
        """The env's action mode the policy acts in: its class's ``action_mode`` (default
        ``"gains"``), or the one an agent was trained with."""
        if self.agent_dir is not None:
            from agents.policy import LearnedPolicy

            return LearnedPolicy.action_mode_of(self.agent_dir)
        if ":" in self.spec:
            return getattr(load_user_policy(self.spec), "action_mode", "gains")
        from baselines.policies import POLICIES

        return POLICIES[self.spec].action_mode

    def build(self, env):
        """The policy for ``env`` and its kind (``reference``, ``privileged``, ``user``,
        ``learned``); ``ValueError`` if it cannot be built."""
        if self.agent_dir is not None:
            from agents.policy import LearnedPolicy

            return LearnedPolicy(env, self.agent_dir), "learned"
        if ":" in self.spec:
            policy = load_user_policy(self.spec)(env)
            for method in ("reset", "act"):
                if not callable(getattr(policy, method, None)):
                    raise ValueError(f"{self.spec}(env) returned {policy!r}: no {method}() method")
            return policy, "privileged" if getattr(policy, "privileged", False) else "user"
        from baselines.policies import make_policy

        policy = make_policy(self.spec, env)
        return policy, "privileged" if policy.privileged else "reference"

    def channel_overrides(self, scenario, overrides=None) -> dict:
        """The scenario overrides that add the sensing channels a reference policy reads
        (its class's ``channel_overrides``, at their defaults) and ``scenario`` with
        ``overrides`` lacks; ``{}`` for every other policy. A channel the scenario has keeps
        its settings."""
        if self.agent_dir is not None or ":" in self.spec:
            return {}
        from baselines.policies import POLICIES

        needs = getattr(POLICIES[self.spec], "channel_overrides", {})
        if not needs:
            return {}
        from softcontact_env.config import load_scenario

        sc = load_scenario(scenario, **dict(overrides or {}))
        out = {}
        for key, value in needs.items():
            section, name = key.split(".")
            if getattr(getattr(sc, section), name) is None:
                out[key] = value
        return out

    def kind(self) -> str:
        """The kind without building it (for the row of an episode that failed)."""
        if self.agent_dir is not None:
            return "learned"
        if ":" in self.spec:
            try:
                cls = load_user_policy(self.spec)
            except ValueError:
                return "user"
            return "privileged" if getattr(cls, "privileged", False) else "user"
        from baselines.policies import POLICIES

        return "privileged" if getattr(POLICIES[self.spec], "privileged", False) else "reference"


def resolve_policy(spec: str) -> PolicyEntry:
    """The entry a command-line policy argument names: a reference policy's name, an existing
    training run folder, or ``module:Class``; ``ValueError`` naming it otherwise (a class
    that cannot be imported, a folder that is not a finished run)."""
    from baselines.policies import POLICIES

    if not isinstance(spec, str) or not spec:
        raise ValueError(f"policy={spec!r}: must be a non-empty string")
    if spec in POLICIES:
        return PolicyEntry(spec)
    path = Path(spec)
    if path.is_dir():
        from agents.policy import read_run_config

        hp = read_run_config(path)  # ValueError naming the file if it is not a run
        if not (path / "train.json").is_file():
            raise ValueError(f"policy={spec!r}: no train.json (the training did not finish)")
        return PolicyEntry(f"{hp.get('agent', hp['algo'])}-seed{hp['seed']}", str(path))
    if path.exists():
        raise ValueError(f"policy={spec!r}: is a file, not a training run folder")
    if ":" in spec:
        load_user_policy(spec)  # ValueError if it cannot be imported
        return PolicyEntry(spec)
    if "/" in spec or os.sep in spec or spec.startswith("."):
        raise ValueError(f"policy={spec!r}: no such run folder")
    raise ValueError(
        f"policy={spec!r}: not a reference policy (one of {sorted(POLICIES)}), "
        "a training run folder, or module:Class"
    )
