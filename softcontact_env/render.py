"""Recording an episode to GIF or MP4 (the tissue's stiffness map is
:func:`softcontact_env.tissue.stiffness_image`).

``python -m softcontact_env.render --scenario pulsating_membrane --out episode.gif`` records
one episode of the PyBullet arm with the fixed-gain controller (imageio; MP4 needs the
``imageio-ffmpeg`` package).
"""

from __future__ import annotations

import argparse
import sys

# the stiffness map lives beside the tissue (the PyBullet backend textures its surface with it)
from softcontact_env.tissue import stiffness_image, stiffness_texture

__all__ = ["stiffness_texture", "stiffness_image", "record_episode", "main"]


def record_episode(
    scenario: str, out: str, seed: int = 0, every: int = 5, max_steps: int | None = None
) -> int:
    """Record one fixed-gain episode on the PyBullet arm; a frame every ``every`` steps."""
    import imageio.v2 as imageio

    from softcontact_env.envs import SoftContactEnv
    from softcontact_env.groundtruth import operating_stiffness

    env = SoftContactEnv(scenario, backend="pybullet", render_mode="rgb_array")
    env.reset(seed=seed)
    # the paper's fixed gains: the stiffest probe stiffness along the path
    k = float(operating_stiffness(env.scenario)["stiffness_probe_n_per_m"].max())
    action = env.mapper.from_params(k)
    frames, steps = [env.render()], 0
    done = False
    while not done and (max_steps is None or steps < max_steps):
        _, _, term, trunc, _ = env.step(action)
        steps += 1
        done = term or trunc
        if steps % every == 0:
            frames.append(env.render())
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
