"""The stable-baselines3 / sb3-contrib algorithms an agent can train with, by name."""

from __future__ import annotations

__all__ = ["ALGOS"]

#: the stable-baselines3 / sb3-contrib algorithms the agents can use (``recurrent_ppo``:
#: sb3-contrib's RecurrentPPO, an LSTM policy; ``tqc``: sb3-contrib's TQC)
ALGOS = ("sac", "ppo", "td3", "tqc", "recurrent_ppo")


def _algo_class(algo: str):
    """The SB3 / sb3-contrib class of ``algo`` (one of :data:`ALGOS`; imported on call)."""
    from sb3_contrib import TQC, RecurrentPPO
    from stable_baselines3 import PPO, SAC, TD3

    return {"sac": SAC, "ppo": PPO, "td3": TD3, "tqc": TQC, "recurrent_ppo": RecurrentPPO}[algo]
