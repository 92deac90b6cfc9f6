"""Residual training side by side: the former ``DummyVecEnv`` of
:class:`agents.residual.ResidualEnv` (one RLS estimator stepped per sub-env and step) against
:class:`agents.residual.ResidualVecEnv` on the rows of the batched reduced backend (the
references' estimators stepped as one batch), in
one process, one after the other, with the same settings; prints the seconds of each
``model.learn`` (``train.json``'s ``seconds``), their ratio, and whether the two trained
models are equal bit for bit.

.. code-block:: console

    python -m agents.residual_timing --algo residual_sac_predictive_ff \\
        --set total_timesteps=8000 --set eval_freq=500
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np


def _same_model(a: Path, b: Path) -> bool:
    """The two runs' saved policy parameters, evaluations and normalisation equal (``==``)."""
    import torch
    from stable_baselines3.common.save_util import load_from_zip_file

    _, pa, _ = load_from_zip_file(a / "model.zip", device="cpu")
    _, pb, _ = load_from_zip_file(b / "model.zip", device="cpu")
    sa, sb = pa["policy"], pb["policy"]
    if sa.keys() != sb.keys() or not all(torch.equal(sa[k], sb[k]) for k in sa):
        return False
    for name in ("evaluations.npz", "vecnormalize.npz"):
        x, y = np.load(a / name), np.load(b / name)
        if x.files != y.files or not all(np.array_equal(x[k], y[k], equal_nan=True) for k in x):
            return False
    return True


def main(argv: list[str] | None = None) -> int:
    import torch

    import agents.train as T

    parser = argparse.ArgumentParser(
        prog="python -m agents.residual_timing", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--algo", default="residual_sac_predictive_ff", help="a residual agent")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget", default="default")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)  # as softcontact-train
    try:
        overrides = T._parse_set(args.set)
        hp = T.load_hyperparams(args.algo, None, overrides, args.budget)
        if hp["residual"] == "none":
            raise ValueError(f"--algo={args.algo!r}: not a residual agent")
        if hp.get("observe_motion", "none") != "none":
            # both paths would train the same ResidualVecEnv / VecMotionFeatures
            raise ValueError(
                f"--algo={args.algo!r}: observes a motion filter "
                f"(observe_motion={hp['observe_motion']!r}), which only the batched path runs"
            )
        seconds = {}
        with tempfile.TemporaryDirectory() as tmp:
            outs = {}
            for per_env in (True, False):
                T._RESIDUAL_PER_ENV = per_env
                out = Path(tmp) / ("per_env" if per_env else "vec_env")
                T.train(T.TrainArgs(args.algo, args.seed, out, None, overrides, args.budget))
                seconds[per_env] = json.loads((out / "train.json").read_text())["seconds"]
                outs[per_env] = out
            T._RESIDUAL_PER_ENV = False
            same = _same_model(outs[True], outs[False])
    except (ValueError, FileNotFoundError) as exc:
        print(f"agents.residual_timing: {exc}", file=sys.stderr)
        return 2
    steps = hp["total_timesteps"]
    print(f"{args.algo} seed {args.seed}, {steps} timesteps, {hp['n_envs']} envs:")
    print(f"  DummyVecEnv of ResidualEnv (former): {seconds[True]:8.1f} s")
    print(f"  ResidualVecEnv (backend rows):       {seconds[False]:8.1f} s")
    print(f"  ratio former / batched: {seconds[True] / seconds[False]:.2f}x")
    print(f"  models equal bit for bit: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
