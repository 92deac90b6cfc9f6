"""rl-baselines3-zoo on the SoftContact IDs (the ``zoo`` extra: ``pip install "softcontact[zoo]"``).

The zoo's ``train`` and ``enjoy`` register the IDs with ``--gym-packages softcontact_env``; its
``record_video`` has no such option. This shim registers them and then runs the zoo script
with the rest of the command line; ``train`` gets the shipped hyperparameters of its
``--algo`` (``configs/training/rl_zoo3_<algo>.yml``, keyed by env ID) unless ``-conf`` is given::

    python -m softcontact_env.tools.zoo train --algo ppo --env SoftContact/PulsatingMembrane-v0 -f logs
    python -m softcontact_env.tools.zoo enjoy --algo ppo --env SoftContact/PulsatingMembrane-v0 \\
        -f logs --no-render -n 450
    python -m softcontact_env.tools.zoo record_video --algo ppo --env SoftContact/PulsatingMembrane-v0 \\
        -f logs -n 450 -o videos

The shipped files train on the reduced backend (``env_kwargs``); the zoo's evaluation
environment takes only the command line's ``--eval-env-kwargs`` (default: none, so the
PyBullet arm) and ``record_video`` renders the PyBullet arm, which sees the same observations.
``enjoy`` renders with ``render_mode="human"`` (PyBullet's GUI) unless ``--no-render``.
"""

from __future__ import annotations

import runpy
import sys
from importlib import resources

__all__ = ["SCRIPTS", "main", "hyperparams_path"]

#: the zoo scripts this shim runs
SCRIPTS = ("train", "enjoy", "record_video", "record_training")


def hyperparams_path(algo: str) -> str | None:
    """Path of the shipped rl-zoo3 hyperparameter file of ``algo``, or None if none ships."""
    path = resources.files("softcontact_env.configs") / "training" / f"rl_zoo3_{algo}.yml"
    return str(path) if path.is_file() else None


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in SCRIPTS:
        got = argv[0] if argv else None
        print(f"softcontact_env.tools.zoo: script={got!r}: one of {SCRIPTS}", file=sys.stderr)
        return 2
    script, rest = argv[0], argv[1:]
    try:
        import rl_zoo3  # noqa: F401
    except ImportError:
        print(
            'softcontact_env.tools.zoo: needs rl-zoo3: pip install "softcontact[zoo]"',
            file=sys.stderr,
        )
        return 2
    import softcontact_env  # noqa: F401  (registers the IDs)

    if script == "train" and not {"-conf", "--conf-file"} & set(rest):
        i = rest.index("--algo") + 1 if "--algo" in rest else len(rest)
        conf = hyperparams_path(rest[i]) if i < len(rest) else None
        if conf is not None:
            rest += ["-conf", conf]
    # the zoo's scripts read sys.argv (this is the command line's process)
    sys.argv = [f"rl_zoo3.{script}", *rest]
    runpy.run_module(f"rl_zoo3.{script}", run_name="__main__", alter_sys=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
