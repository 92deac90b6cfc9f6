"""The leaderboard's agents: training the ones that are missing or stale
(``softcontact-train``'s :func:`agents.train.train`, in parallel processes or on Ray) and
reading what a finished run wrote (``train.json``)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from leaderboard.suite import BenchmarkConfig
from softcontact_env.tools.io import load_json_bounded, read_bounded, shell_join
from softcontact_env.tools.parallel import parallel_map

__all__ = [
    "TRAIN_JSON",
    "read_train_json",
    "agent_is_stale",
]


def _train_missing(
    cfg: BenchmarkConfig,
    agents_dir: Path,
    jobs: int,
    retrain: bool,
    ray_address: str | None = None,
) -> None:
    from agents.train import TrainArgs, train

    todo = []
    for algo, seed in cfg.agent_runs:
        args = TrainArgs(
            algo,
            seed,
            agents_dir / f"{algo}-seed{seed}",
            cfg.agents.hyperparams,
            dict(cfg.agents.overrides),
            cfg.agents.budget,
        )
        if retrain or agent_is_stale(args):
            todo.append(args)
    if not todo:
        return
    print(f"training {len(todo)} agent(s) into {agents_dir}/ ...", flush=True)
    args = [(a, _train_command(a)) for a in todo]
    parallel_map(train, args, min(jobs, len(todo)), ray_address, "training", progress=False)


#: the entries of train.json and their types
TRAIN_JSON = {
    "hyperparams_digest": str,
    "seconds": (int, float),
    "timesteps": int,
    "final_eval_return": (int, float),
}


def read_train_json(run_dir: str | os.PathLike, keys=tuple(TRAIN_JSON)) -> dict:
    """``run_dir/train.json`` (what a finished ``softcontact-train`` run wrote last), with
    ``keys`` checked; ``ValueError`` naming the file and what is wrong."""
    path = Path(run_dir) / "train.json"
    try:
        info = load_json_bounded(read_bounded(path, "train.json").decode("utf-8"), str(path))
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file (the agent was not trained)") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(
            f"{path}: not valid JSON ({type(exc).__name__}); delete the run folder or pass "
            "--retrain"
        ) from None
    if not isinstance(info, dict):
        raise ValueError(f"{path}: must hold a JSON object")
    for key in keys:
        tp = TRAIN_JSON[key]
        if not isinstance(info.get(key), tp) or isinstance(info.get(key), bool):
            raise ValueError(f"{path}: {key}={info.get(key)!r} is missing or of the wrong type")
    return info


def agent_is_stale(args) -> bool:
    """True if the run folder lacks a file of a finished run (``train.json`` is written last:
    an interrupted or missing run) or was trained with other hyperparameters than ``args``
    resolve to now. A ``train.json`` that does not parse raises ``ValueError`` naming it."""
    from agents.hyperparams import hyperparams_digest, load_hyperparams
    from agents.policy import RUN_FILES

    run = Path(args.out)
    if not all((run / name).is_file() for name in RUN_FILES):
        return True
    hp = load_hyperparams(args.algo, args.hyperparams, args.overrides, args.budget)
    saved = read_train_json(run, ("hyperparams_digest",))["hyperparams_digest"]
    return saved != hyperparams_digest(args.algo, args.seed, hp)


def _train_command(args) -> str:
    argv = ["softcontact-train", "--algo", args.algo, "--seed", str(args.seed)]
    argv += ["--out", str(args.out)]
    if args.budget != "default":
        argv += ["--budget", args.budget]
    for k, v in args.overrides.items():
        argv += ["--set", f"{k}={v}"]
    return shell_join(argv)
