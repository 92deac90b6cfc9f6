"""Recording an episode to GIF or MP4 (the tissue's stiffness map is
:func:`softcontact_env.tissue.stiffness_image`).

``python -m softcontact_env.render --scenario pulsating_membrane --out episode.gif`` records
one episode of the PyBullet arm with a policy (``--policy``, default the fixed gains;
imageio; MP4 needs the ``imageio-ffmpeg`` package). ``softcontact-eval --video`` records
with it too.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping
from typing import Any

from softcontact_env.rollout import Policy

# the stiffness map lives beside the tissue (the PyBullet backend textures its surface with it)
from softcontact_env.tissue import stiffness_image, stiffness_texture

__all__ = ["stiffness_texture", "stiffness_image", "record_episode", "main"]


def record_episode(
    scenario: str,
    out: str,
    seed: int = 0,
    every: int = 5,
    max_steps: int | None = None,
    policy: str | Callable[[Any], Policy] = "fixed",
    action_mode: str | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> int:
    """Record one episode of ``policy`` on the PyBullet arm to ``out`` (``.gif`` or ``.mp4``),
    a frame every ``every`` steps; returns the number of frames.

    ``policy`` is what ``softcontact-eval --policy`` takes (a reference policy's name,
    ``module:Class``, a training run folder), or a callable building the policy from the env
    (then ``action_mode`` is the env's, default ``"gains"``). ``overrides`` are the scenario's
    dotted overrides (e.g. ``{"task.duration_s": 2.0}``)."""
    import imageio.v2 as imageio

    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.rollout import Rollout

    if isinstance(policy, str):
        from leaderboard.entries import resolve_policy

        entry = resolve_policy(policy)
        build, mode = (lambda env: entry.build(env)[0]), entry.action_mode()
    else:
        build, mode = policy, action_mode or "gains"
    env = SoftContactEnv(
        scenario,
        backend="pybullet",
        render_mode="rgb_array",
        action_mode=mode,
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m softcontact_env.render",
        description="Record an episode of the PyBullet arm.",
    )
    parser.add_argument("--scenario", default="pulsating_membrane")
    parser.add_argument("--out", default="episode.gif", help=".gif or .mp4")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, default=5, help="record every Nth step")
    parser.add_argument("--max-steps", type=int, default=None)
    parser.add_argument(
        "--policy",
        default="fixed",
        help="a reference policy's name, module:Class, or a training run folder",
    )
    args = parser.parse_args(argv)
    if not args.out.endswith((".gif", ".mp4")):
        print(f"render: --out={args.out!r}: must end in .gif or .mp4", file=sys.stderr)
        return 2
    try:
        n = record_episode(
            args.scenario, args.out, args.seed, args.every, args.max_steps, args.policy
        )
    except ValueError as exc:
        print(f"render: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {n} frames to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
