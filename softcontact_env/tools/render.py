"""Recording an episode to GIF or MP4 (the tissue's stiffness map is
:func:`softcontact_env.physics.tissue.stiffness_image`).

``python -m softcontact_env.tools.render --scenario pulsating_membrane --out episode.gif`` records
one episode of the PyBullet arm with the fixed-gain controller (imageio; MP4 needs the
``imageio-ffmpeg`` package); :func:`record_episode` plays any policy, and
``softcontact-eval --policy P --video out.mp4`` records any policy argument with it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping
from typing import Any

# the stiffness map lives beside the tissue (the PyBullet backend textures its surface with it)
from softcontact_env.physics.tissue import stiffness_image, stiffness_texture
from softcontact_env.rollout import Policy

__all__ = ["stiffness_texture", "stiffness_image", "record_episode", "main"]


def record_episode(
    scenario: str,
    out: str,
    seed: int = 0,
    every: int = 5,
    max_steps: int | None = None,
    policy: Callable[[Any], Policy] | None = None,
    action_mode: str = "gains",
    overrides: Mapping[str, Any] | None = None,
) -> int:
    """Record one episode of a policy on the PyBullet arm to ``out`` (``.gif`` or ``.mp4``),
    a frame every ``every`` steps; returns the number of frames.

    ``policy(env)`` builds the policy (any :class:`~softcontact_env.rollout.Policy`) for the
    env made with ``action_mode``; None plays the paper's fixed gains (``K_hat`` the stiffest
    probe stiffness along the path). ``overrides`` are the scenario's dotted overrides (e.g.
    ``{"task.duration_s": 2.0}``). ``softcontact-eval --video`` records any policy argument
    (reference name, ``module:Class``, training run folder) with it."""
    import imageio.v2 as imageio

    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.rollout import Rollout

    build = _FixedGains if policy is None else policy
    env = SoftContactEnv(
        scenario,
        backend="pybullet",
        render_mode="rgb_array",
        action_mode=action_mode,
        overrides=dict(overrides or {}),
    )
    frames: list = []

    def grab(*_) -> None:
        # the arm after the reset, then every ``every`` steps
        if loop.steps % every == 0:
            frames.append(env.render())

    try:
        loop = Rollout(env, build(env), max_steps=max_steps, after_reset=grab, after_step=grab)
        loop.run(seed)
    finally:
        env.close()
    fps = max(1, int(round(env.metadata["render_fps"] / every)))
    if out.endswith(".gif"):
        imageio.mimsave(out, frames, duration=1.0 / fps, loop=0)
    else:
        imageio.mimsave(out, frames, fps=fps)
    return len(frames)


class _FixedGains:
    """The paper's fixed gains: ``K_hat`` the stiffest probe stiffness along the path (N/m),
    nominal PI gains."""

    action_mode, privileged = "gains", False

    def __init__(self, env):
        from softcontact_env.groundtruth import operating_stiffness

        base = env.unwrapped
        k = float(operating_stiffness(base.scenario)["stiffness_probe_n_per_m"].max())
        self.action = base.mapper.from_params(k)

    def reset(self, info=None) -> None:
        pass

    def act(self, obs, info=None):
        return self.action


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m softcontact_env.tools.render",
        description="Record an episode of the PyBullet arm.",
    )
    parser.add_argument("--scenario", default="pulsating_membrane")
    parser.add_argument("--out", default="episode.gif", help=".gif or .mp4")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, default=5, help="record every Nth step")
    parser.add_argument("--max-steps", type=int, default=None)
    args = parser.parse_args(argv)
    if not args.out.endswith((".gif", ".mp4")):
        print(f"render: --out={args.out!r}: must end in .gif or .mp4", file=sys.stderr)
        return 2
    try:
        n = record_episode(args.scenario, args.out, args.seed, args.every, args.max_steps)
    except ValueError as exc:
        print(f"render: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {n} frames to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
