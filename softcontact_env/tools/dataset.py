"""Offline datasets: a policy's episodes on a registered environment as a Minari dataset.

Minari is the Farama Foundation's format for offline RL and imitation learning (the optional
``offline`` extra: ``pip install "softcontact[offline]"``). :func:`record_dataset` steps the
environment through Minari's ``DataCollector`` with every step's ``info`` (the ground truth:
true force, stiffness, surface motion ...), so a dataset can be filtered or relabelled later::

    from baselines.policies import make_policy
    from softcontact_env.tools.dataset import record_dataset

    ds = record_dataset(
        "softcontact/pulsating_membrane/adaptive_rls-v0",
        "SoftContact/PulsatingMembrane-v0",
        lambda env: make_policy("adaptive_rls", env),
        n_episodes=10,
        env_kwargs={"backend": "reduced"},
    )

    import minari
    ds = minari.load_dataset("softcontact/pulsating_membrane/adaptive_rls-v0")
    env = ds.recover_environment()  # gym.make with the recorded ID and keyword arguments

Datasets are written where Minari keeps them (``MINARI_DATASETS_PATH``, default
``~/.minari/datasets``). The command line, with the reference policies, is
``softcontact-dataset`` (:mod:`baselines.dataset`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym

from softcontact_env.rollout import Policy, Rollout

__all__ = ["ActingPolicy", "record_dataset"]

#: what the recorder needs of a policy (the reference policies and agents have it)
ActingPolicy = Policy


def record_dataset(
    dataset_id: str,
    env_id: str,
    make_policy: Callable[[gym.Env], ActingPolicy],
    n_episodes: int,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    algorithm_name: str | None = None,
    description: str | None = None,
    author: str | None = None,
    author_email: str | None = None,
    code_permalink: str | None = None,
):
    """Record ``n_episodes`` episodes (reset seeds ``seed``, ``seed + 1``, ...) of the policy
    ``make_policy(env)`` on ``gym.make(env_id, **env_kwargs)``; returns the
    ``minari.MinariDataset``.

    ``env_kwargs`` must be JSON-serialisable (scenario names or YAML paths, not config objects):
    they are stored in the dataset's environment spec, which ``recover_environment()`` remakes.
    ``dataset_id`` follows Minari's ``(namespace/)(env_name/)dataset_name-vN``; an existing
    dataset of that ID raises ``ValueError`` (``minari.delete_dataset`` removes it). The
    environment it was recorded on is also its evaluation environment.
    """
    import minari

    from softcontact_env import __version__

    if not (isinstance(n_episodes, int) and n_episodes >= 1):
        raise ValueError(f"n_episodes={n_episodes!r}: must be an integer >= 1")
    if dataset_id in minari.list_local_datasets():
        raise ValueError(f"dataset_id={dataset_id!r}: exists already (minari.delete_dataset)")
    env = minari.DataCollector(gym.make(env_id, **dict(env_kwargs or {})), record_infos=True)
    try:
        policy = make_policy(env)
        loop = Rollout(env, policy)
        for episode in range(n_episodes):
            loop.run(seed + episode)
        return env.create_dataset(
            dataset_id=dataset_id,
            eval_env=env.spec,
            algorithm_name=algorithm_name or getattr(policy, "name", type(policy).__name__),
            author=author,
            author_email=author_email,
            code_permalink=code_permalink,
            description=description
            or f"{n_episodes} episodes on {env_id} {dict(env_kwargs or {})}, reset seeds "
            f"{seed}..{seed + n_episodes - 1}",
            requirements=[f"softcontact=={__version__}"],
        )
    finally:
        env.close()
