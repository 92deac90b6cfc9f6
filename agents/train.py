"""Train a learned gain-scheduling agent (``softcontact-train``).

The agent picks the admittance controller's ``K_hat``, ``K_P`` and ``K_I`` multipliers every
step, like the reference policies do, from the same observation. It trains with a
stable-baselines3 algorithm (SAC, PPO or TD3) on the batched reduced backend
(:class:`agents.vec_env.BatchedVecEnv`, N environments in one process), with
``VecNormalize`` on observations and rewards and an ``EvalCallback`` on held-out seeds.

A run folder holds everything needed to reuse and to audit the agent::

    model.zip          the SB3 model
    vecnormalize.pkl   the observation statistics the policy was trained with
    config.yaml        the resolved hyperparameters, the command line and the versions
    evaluations.npz    EvalCallback's periodic evaluations (held-out seeds, deterministic)
    train.json         wall time, timesteps, final evaluation (written last: a folder
                       without it is an interrupted run, which the leaderboard retrains)

Hyperparameters come from ``configs/training/agents.yaml`` (``default`` block + one block per
algorithm, as rl-baselines3-zoo does); ``--set key=value`` overrides single keys.

Examples
--------
.. code-block:: console

    softcontact-train --algo sac --seed 0 --out results/agents/sac-seed0
    softcontact-train --algo ppo --seed 1 --set total_timesteps=20000
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import os
import sys
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = ["ALGOS", "TrainArgs", "hyperparams_digest", "load_hyperparams", "train", "main"]

#: the stable-baselines3 algorithms the agents can use
ALGOS = ("sac", "ppo", "td3")

#: keys of a hyperparameter block that configure the run, not the SB3 constructor
RUN_KEYS = (
    "scenario",
    "action_mode",
    "n_envs",
    "total_timesteps",
    "normalize",
    "eval_freq",
    "n_eval_episodes",
    "action_noise_std",
)


def _algo_class(algo: str):
    from stable_baselines3 import PPO, SAC, TD3

    return {"sac": SAC, "ppo": PPO, "td3": TD3}[algo]


def load_hyperparams(
    algo: str, path: str | os.PathLike | None = None, overrides: dict | None = None
) -> dict[str, Any]:
    """The resolved hyperparameters of ``algo``: the file's ``default`` block updated by the
    algorithm's block, then by ``overrides`` (unknown override keys raise ``ValueError``)."""
    if algo not in ALGOS:
        raise ValueError(f"algo={algo!r}: must be one of {ALGOS}")
    if path is None:
        text = (resources.files("softcontact_env.configs") / "training" / "agents.yaml").read_text()
    else:
        text = Path(path).read_text()
    data = yaml.safe_load(text) or {}
    unknown = set(data) - {"default", *ALGOS}
    if unknown:
        raise ValueError(f"hyperparameter file: unknown blocks {sorted(unknown)}")
    hp = copy.deepcopy(data.get("default", {}))
    hp.update(copy.deepcopy(data.get(algo, {})))
    for key, value in (overrides or {}).items():
        if key not in hp:
            raise ValueError(f"--set {key}={value!r}: no such hyperparameter of {algo}")
        hp[key] = value
    for key in ("n_envs", "total_timesteps", "eval_freq", "n_eval_episodes"):
        if not (isinstance(hp.get(key), int) and hp[key] >= 1):
            raise ValueError(f"{key}={hp.get(key)!r}: must be an integer >= 1")
    return hp


def hyperparams_digest(algo: str, seed: int, hyperparams: dict) -> str:
    """A short hash of what defines a run: algorithm, seed and resolved hyperparameters."""
    blob = json.dumps({"algo": algo, "seed": seed, **hyperparams}, sort_keys=True, default=str)
    return hashlib.sha1(blob.encode()).hexdigest()[:10]


@dataclass
class TrainArgs:
    """Settings of one training run.

    Attributes
    ----------
    algo : {"sac", "ppo", "td3"}
    seed : int
        Seeds SB3, torch and the environments (sub-environment ``i`` gets ``seed * n_envs + i``
        inside the scenario's train seeds).
    out : Path
        Run folder (created).
    hyperparams : path or None
        YAML file like ``configs/training/agents.yaml`` (None: the shipped one).
    overrides : dict
        Single hyperparameters replacing the file's.
    """

    algo: str
    seed: int = 0
    out: Path = Path("results/agents/run")
    hyperparams: str | None = None
    overrides: dict = field(default_factory=dict)


def _train_seed(cfg, seed: int, n_envs: int) -> int:
    """The first environment seed of a run: inside the scenario's train seeds when it has
    them (random_tissue), so that its test seeds stay unseen."""
    rt = cfg.random_tissue
    lo, hi = rt.train_seeds if rt is not None else (0, 2**31 - 1)
    first = lo + seed * n_envs
    if first + n_envs > hi:
        raise ValueError(f"seed={seed}: seeds {first}..{first + n_envs - 1} leave train_seeds")
    return first


def train(args: TrainArgs, command: str | None = None) -> Path:
    """Train one agent; returns its run folder (see the module docstring)."""
    import stable_baselines3
    import torch
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize, sync_envs_normalization

    from agents.vec_env import BatchedVecEnv
    from softcontact_env.config import load_scenario
    from softcontact_env.io import write_text_atomic

    hp = load_hyperparams(args.algo, args.hyperparams, args.overrides)
    digest = hyperparams_digest(args.algo, args.seed, hp)
    run = {k: hp.pop(k) for k in RUN_KEYS if k in hp}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = load_scenario(run["scenario"])
    n = run["n_envs"]

    venv = BatchedVecEnv(run["scenario"], num_envs=n, action_mode=run["action_mode"])
    venv.seed(_train_seed(cfg, args.seed, n))
    venv = VecNormalize(VecMonitor(venv), **run["normalize"])
    # evaluation on held-out seeds (random_tissue: the first test seeds), observations
    # normalised with the training statistics (EvalCallback synchronises them)
    n_eval = run["n_eval_episodes"]
    eval_env = BatchedVecEnv(run["scenario"], num_envs=n_eval, action_mode=run["action_mode"])
    test0 = cfg.random_tissue.test_seeds[0] if cfg.random_tissue is not None else 10**6
    eval_env.seed(test0)
    eval_env = VecNormalize(
        VecMonitor(eval_env), training=False, norm_reward=False, **_obs_only(run["normalize"])
    )
    callback = EvalCallback(
        eval_env,
        n_eval_episodes=n_eval,
        eval_freq=run["eval_freq"],
        log_path=str(out),
        deterministic=True,
        verbose=0,
    )
    kwargs = dict(hp)
    policy = kwargs.pop("policy")
    if "action_noise_std" in run:
        dim = venv.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(
            np.zeros(dim), run["action_noise_std"] * np.ones(dim)
        )
    model = _algo_class(args.algo)(policy, venv, seed=args.seed, device="cpu", verbose=0, **kwargs)
    t0 = time.perf_counter()
    model.learn(total_timesteps=run["total_timesteps"], callback=callback)
    seconds = time.perf_counter() - t0
    model.save(out / "model.zip")
    venv.save(str(out / "vecnormalize.pkl"))
    resolved = {"algo": args.algo, "seed": args.seed, **run, **hp}
    meta = {
        "command": command or f"softcontact-train --algo {args.algo} --seed {args.seed}",
        "hyperparams": resolved,
        "versions": {
            "softcontact": _version(),
            "stable_baselines3": stable_baselines3.__version__,
            "torch": str(torch.__version__),
            "numpy": np.__version__,
        },
    }
    write_text_atomic(out / "config.yaml", yaml.safe_dump(meta, sort_keys=False))
    # a last evaluation with the final statistics, whatever eval_freq was
    sync_envs_normalization(venv, eval_env)
    final, _ = evaluate_policy(model, eval_env, n_eval_episodes=n_eval, deterministic=True)
    write_text_atomic(
        out / "train.json",
        json.dumps(
            {
                "hyperparams_digest": digest,
                "seconds": seconds,
                "timesteps": int(model.num_timesteps),
                "final_eval_return": float(final),
                "evaluations": len(callback.evaluations_results),
            },
            indent=2,
        ),
    )
    venv.close()
    eval_env.close()
    return out


def _obs_only(normalize: dict) -> dict:
    return {k: v for k, v in normalize.items() if k in ("norm_obs", "clip_obs")}


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("softcontact")
    except Exception:  # pragma: no cover - running from a source tree without install
        return "unknown"


def _parse_set(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set {item!r}: expected key=value")
        out[key] = yaml.safe_load(value)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="softcontact-train", description=__doc__.splitlines()[0])
    parser.add_argument("--algo", required=True, choices=ALGOS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--out", default=None, help="run folder (default results/agents/ALGO-seedN)"
    )
    parser.add_argument("--hyperparams", default=None, help="YAML file (default: the shipped one)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override one key"
    )
    args = parser.parse_args(argv)
    import torch

    # the command's process trains one small MLP: one thread is fastest (train() itself leaves
    # the caller's thread settings alone)
    torch.set_num_threads(1)
    try:
        if args.seed < 0:
            raise ValueError(f"--seed={args.seed}: must be >= 0")
        overrides = _parse_set(args.set)
        out = Path(args.out or f"results/agents/{args.algo}-seed{args.seed}")
        command = " ".join(["softcontact-train", *(argv if argv is not None else sys.argv[1:])])
        run = train(TrainArgs(args.algo, args.seed, out, args.hyperparams, overrides), command)
    except (ValueError, FileNotFoundError) as exc:
        print(f"softcontact-train: {exc}", file=sys.stderr)
        return 2
    info = json.loads((run / "train.json").read_text())
    print(
        f"trained {args.algo} seed {args.seed}: {info['timesteps']} steps in "
        f"{info['seconds']:.0f} s, final eval return {info['final_eval_return']:.2f} -> {run}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
