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

The shipped configs are package data; their installed paths, for ``-conf`` or any other tool
(``NAME`` is a file's name with or without its suffix, or its path under the configs folder)::

    python -m softcontact_env.tools.zoo --config-path rl_zoo3_ppo
    softcontact-config-path rl_zoo3_ppo          # the same, as a console script
    python -m rl_zoo3.train --algo ppo --env SoftContact/RandomTissue-v0 \\
        --gym-packages softcontact_env -conf "$(softcontact-config-path rl_zoo3_ppo)" -f logs

The shipped files train on the reduced backend (``env_kwargs``); the zoo's evaluation
environment takes only the command line's ``--eval-env-kwargs`` (default: none, so the
PyBullet arm) and ``record_video`` renders the PyBullet arm, which sees the same observations.
``enjoy`` runs the env the agent trained on, the file's ``env_kwargs`` (the reduced backend);
it renders with ``render_mode="human"`` (PyBullet's GUI, needs a display) unless
``--no-render``, so without ``--no-render`` (and without ``--env-kwargs``) this shim passes
``--env-kwargs backend:'pybullet'``: the arm, in its GUI.
"""

from __future__ import annotations

import runpy
import sys
from importlib import resources

__all__ = ["SCRIPTS", "config_path", "config_path_main", "main", "hyperparams_path"]

#: the zoo scripts this shim runs
SCRIPTS = ("train", "enjoy", "record_video", "record_training")


def hyperparams_path(algo: str) -> str | None:
    """Path of the shipped rl-zoo3 hyperparameter file of ``algo``, or None if none ships."""
    path = resources.files("softcontact_env.configs") / "training" / f"rl_zoo3_{algo}.yml"
    return str(path) if path.is_file() else None


def config_path(name: str) -> str:
    """The installed path of a shipped config file.

    Parameters
    ----------
    name : str
        The file's name (``"rl_zoo3_ppo.yml"``), its name without the suffix
        (``"rl_zoo3_ppo"``, ``"quick"``) or its path under the configs folder
        (``"training/rl_zoo3_ppo.yml"``, ``"benchmark/quick"``).

    Returns
    -------
    str
        The file's path in the installed package ``softcontact_env.configs``.

    Raises
    ------
    ValueError
        ``name`` matches no shipped file, or several (the message lists them).
    """
    root = resources.files("softcontact_env.configs")
    found: list[str] = []
    folders = [p for p in root.iterdir() if p.is_dir() and p.name[0] not in "._"]
    for folder in sorted(folders, key=lambda p: p.name):
        for item in sorted(folder.iterdir(), key=lambda p: p.name):
            if not item.is_file() or item.name.rsplit(".", 1)[-1] not in ("yaml", "yml"):
                continue
            stem = item.name.rsplit(".", 1)[0]
            rel = f"{folder.name}/{item.name}"
            if name in (item.name, stem, rel, f"{folder.name}/{stem}"):
                found.append(str(item))
    if len(found) == 1:
        return found[0]
    if found:
        raise ValueError(f"name={name!r}: several shipped configs match: {found}")
    raise ValueError(f"name={name!r}: no shipped config (see {root})")


def config_path_main(argv: list[str] | None = None) -> int:
    """``softcontact-config-path NAME``: print the installed path of a shipped config."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="softcontact-config-path",
        description="Print the installed path of a shipped config file, e.g. for rl-zoo3's "
        "-conf: softcontact-config-path rl_zoo3_ppo",
    )
    parser.add_argument("name", help="file name, with or without suffix, or folder/name")
    args = parser.parse_args(argv)
    try:
        print(config_path(args.name))
    except ValueError as exc:
        print(f"softcontact-config-path: {exc}", file=sys.stderr)
        return 2
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "--config-path":
        return config_path_main(argv[1:])
    if not argv or argv[0] not in SCRIPTS:
        got = argv[0] if argv else None
        print(
            f"softcontact_env.tools.zoo: script={got!r}: one of {SCRIPTS} (or --config-path NAME)",
            file=sys.stderr,
        )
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
    if script == "enjoy" and "--no-render" not in rest and "--env-kwargs" not in rest:
        # the zoo applies the file's env_kwargs (the reduced backend, which shows nothing):
        # watching means the arm, which sees the same observations
        rest += ["--env-kwargs", "backend:'pybullet'"]
    # the zoo's scripts read sys.argv (this is the command line's process)
    sys.argv = [f"rl_zoo3.{script}", *rest]
    runpy.run_module(f"rl_zoo3.{script}", run_name="__main__", alter_sys=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
