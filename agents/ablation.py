"""The agents' ablation table: each change to an agent's training and its measured effect on
the validation learning curves, over training seeds (``python -m agents.ablation``).

Every variant of ``configs/training/ablations.yaml`` is an agent of
``configs/training/agents.yaml`` with a few ``--set`` overrides; each trains on every seed of
the file at its budget (:func:`agents.train.train`, one run folder per variant and seed under
``--out``; a finished run -- one with ``train.json`` -- is reused, so an interrupted table
resumes). From each run's ``evaluations.npz`` (the deterministic evaluations on the 8 fixed
validation seeds, :mod:`agents.evaluation`) it takes the mean force RMSE over the episodes
(N) at the first and the last evaluation, and the change over the last 20 % of the steps
(the ``default`` budget's convergence criterion of issue 25: under 5 % once flat). Across
seeds: the mean and a 95 % percentile bootstrap interval (``scipy.stats.bootstrap``, 2 000
resamples, seeded).

.. code-block:: console

    python -m agents.ablation --jobs 2                      # results/ablation/, prints the table
    python -m agents.ablation --jobs 2 --update-readme      # and writes it into README.md

``--update-readme`` replaces the text between ``<!-- ablation:begin -->`` and
``<!-- ablation:end -->`` in ``README.md``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["AblationConfig", "Variant", "load_ablations", "run_ablations", "table", "main"]


def _default_config() -> Path:
    from importlib import resources

    return Path(str(resources.files("softcontact_env.configs") / "training" / "ablations.yaml"))


BEGIN, END = "<!-- ablation:begin -->", "<!-- ablation:end -->"


@dataclass(frozen=True)
class Variant:
    """One row of the table: a name and its ``--set`` overrides (dotted keys)."""

    name: str
    overrides: dict

    @property
    def slug(self) -> str:
        """The run folder's name."""
        return re.sub(r"[^a-z0-9]+", "-", self.name.lower()).strip("-")[:60]


@dataclass(frozen=True)
class AblationConfig:
    agent: str
    budget: str
    seeds: tuple[int, ...]
    variants: tuple[Variant, ...]


def load_ablations(path: str | Path | None = None) -> AblationConfig:
    """The ablation file (None: the shipped one), checked: ``ValueError`` naming the field and
    the value."""
    from agents.hyperparams import load_hyperparams
    from softcontact_env.config import read_yaml_file

    path = _default_config() if path is None else path
    data = read_yaml_file(path, "ablations")
    if not isinstance(data, dict):
        raise ValueError(f"ablations={str(path)!r}: must hold a mapping")
    unknown = set(data) - {"agent", "budget", "seeds", "variants"}
    if unknown:
        raise ValueError(f"ablations.{sorted(unknown)[0]}: unknown key")
    agent, budget = data.get("agent"), data.get("budget", "default")
    if not isinstance(agent, str):
        raise ValueError(f"ablations.agent={agent!r}: must be an agent's name")
    seeds = data.get("seeds")
    if not (
        isinstance(seeds, list)
        and seeds
        and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
    ):
        raise ValueError(f"ablations.seeds={seeds!r}: must be a list of ints >= 0")
    variants = []
    for i, v in enumerate(data.get("variants") or []):
        if not (isinstance(v, dict) and isinstance(v.get("name"), str)):
            raise ValueError(f"ablations.variants[{i}]={v!r}: needs a name")
        sets = v.get("set") or {}
        if not isinstance(sets, dict):
            raise ValueError(f"ablations.variants[{i}].set={sets!r}: must be a mapping")
        # every variant must resolve (unknown keys, wrong types, ranges: ValueError)
        try:
            load_hyperparams(agent, None, dict(sets), budget)
        except ValueError as exc:
            raise ValueError(f"ablations.variants[{i}] ({v['name']}): {exc}") from None
        variants.append(Variant(v["name"], dict(sets)))
    if not variants:
        raise ValueError("ablations.variants: none")
    if len({v.slug for v in variants}) != len(variants):
        raise ValueError("ablations.variants: two names give the same run folder")
    return AblationConfig(agent, budget, tuple(seeds), tuple(variants))


def _train_one(agent: str, seed: int, out: str, overrides: dict, budget: str) -> str:
    from agents.train import TrainArgs, train

    if not (Path(out) / "train.json").is_file():
        train(TrainArgs(agent, seed, Path(out), None, overrides, budget))
    return out


def run_ablations(cfg: AblationConfig, out: str | Path, jobs: int = 1) -> dict[str, list[Path]]:
    """Train every variant on every seed (finished runs reused); the run folders by variant."""
    from softcontact_env.tools.parallel import parallel_map

    out = Path(out)
    tasks, keys = [], []
    for v in cfg.variants:
        for s in cfg.seeds:
            folder = out / v.slug / f"{cfg.agent}-seed{s}"
            tasks.append((cfg.agent, s, str(folder), v.overrides, cfg.budget))
            keys.append(v.name)
    done = parallel_map(_train_one, tasks, jobs=jobs, desc="ablation runs")
    runs: dict[str, list[Path]] = {v.name: [] for v in cfg.variants}
    for name, folder in zip(keys, done, strict=True):
        runs[name].append(Path(folder))
    return runs


def run_curve(folder: Path) -> dict:
    """A run's validation curve: steps, mean RMSE per evaluation (N), unsafe episodes at the
    last one, wall seconds."""
    with np.load(folder / "evaluations.npz") as e:
        steps = np.asarray(e["timesteps"], dtype=float)
        rmse = np.nanmean(np.asarray(e["rmse_n"], dtype=float), axis=1)
        unsafe = int(np.sum(np.asarray(e["unsafe"])[-1]))
    info = json.loads((folder / "train.json").read_text())
    return {"steps": steps, "rmse": rmse, "unsafe": unsafe, "seconds": float(info["seconds"])}


def _tail_change(steps: np.ndarray, rmse: np.ndarray) -> float:
    """Relative change of the RMSE over the last 20 % of the steps: ``(last - at 80 %) / at
    80 %`` (the evaluation nearest 80 % of the last step)."""
    i = int(np.argmin(np.abs(steps - 0.8 * steps[-1])))
    return float((rmse[-1] - rmse[i]) / rmse[i])


def _interval(values: np.ndarray) -> tuple[float, float, float]:
    """Mean and 95 % percentile bootstrap interval over seeds (one value: no interval)."""
    from scipy.stats import bootstrap

    values = np.asarray(values, dtype=float)
    mean = float(np.mean(values))
    if values.size < 2 or np.all(values == values[0]):
        return mean, mean, mean
    res = bootstrap((values,), np.mean, n_resamples=2000, method="percentile", random_state=0)
    return mean, float(res.confidence_interval.low), float(res.confidence_interval.high)


def summarise(runs: dict[str, list[Path]]) -> list[dict]:
    """Per variant: the seeds' first and last validation RMSE, last - first, the tail change,
    unsafe episodes at the last evaluation, wall time, each as (mean, low, high)."""
    rows = []
    for name, folders in runs.items():
        curves = [run_curve(f) for f in folders]
        first = np.array([c["rmse"][0] for c in curves])
        last = np.array([c["rmse"][-1] for c in curves])
        rows.append(
            {
                "name": name,
                "seeds": len(curves),
                "steps": int(curves[0]["steps"][-1]),
                "first": _interval(first),
                "last": _interval(last),
                "delta": _interval(last - first),
                "tail": _interval(np.array([_tail_change(c["steps"], c["rmse"]) for c in curves])),
                "unsafe": int(sum(c["unsafe"] for c in curves)),
                "episodes": int(sum(8 for _ in curves)),
                "seconds": float(np.mean([c["seconds"] for c in curves])),
            }
        )
    return rows


def table(cfg: AblationConfig, rows: list[dict], command: str) -> str:
    """The Markdown table."""

    def fmt(t: tuple[float, float, float], d: int = 2, pct: bool = False) -> str:
        m, lo, hi = (100 * x for x in t) if pct else t
        unit = " %" if pct else ""
        return f"{m:.{d}f} [{lo:.{d}f}, {hi:.{d}f}]{unit}"

    by_name = {v.name: v for v in cfg.variants}
    lines = [
        f"`{cfg.agent}` at the `{cfg.budget}` budget, {len(cfg.seeds)} training seeds per row "
        "(mean [95 % bootstrap interval] over the seeds): the deterministic validation force "
        "RMSE (N, 8 held-out tissues) at the first and the last evaluation, its change, and "
        "its relative change over the last 20 % of the steps. Generated by "
        f"`{command}`.",
        "",
        "| change | `--set` | env steps | first eval RMSE (N) | last eval RMSE (N) "
        "| last - first (N) | change, last 20 % | unsafe (last eval) | wall per run (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        sets = " ".join(f"{k}={v}" for k, v in by_name[r["name"]].overrides.items()) or "–"
        lines.append(
            f"| {r['name']} | `{sets}` | {r['steps']} | {fmt(r['first'])} | {fmt(r['last'])} "
            f"| {fmt(r['delta'])} | {fmt(r['tail'], 1, pct=True)} | "
            f"{r['unsafe']}/{r['episodes']} | {r['seconds']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def update_readme(text: str, readme: Path) -> None:
    """Replace the README's text between the ablation markers with ``text``."""
    from softcontact_env.tools.io import write_marked_block

    write_marked_block(readme, BEGIN, END, text.removesuffix("\n"))


def main(argv: list[str] | None = None) -> int:
    from softcontact_env.tools.io import shell_join

    parser = argparse.ArgumentParser(
        prog="python -m agents.ablation", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--config", default=None, help="the ablation file (default: shipped)")
    parser.add_argument("--out", default="results/ablation", help="run folders")
    parser.add_argument("--jobs", type=int, default=1, help="training processes")
    parser.add_argument(
        "--update-readme", action="store_true", help="write the table into README.md"
    )
    parser.add_argument("--readme", default="README.md", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    try:
        if args.jobs < 1:
            raise ValueError(f"--jobs={args.jobs}: must be >= 1")
        cfg = load_ablations(args.config)
        runs = run_ablations(cfg, args.out, args.jobs)
        argv_used = sys.argv[1:] if argv is None else argv
        command = shell_join(["python", "-m", "agents.ablation", *argv_used])
        text = table(cfg, summarise(runs), command)
        print(text, end="")
        if args.update_readme:
            update_readme(text, Path(args.readme))
    except (ValueError, FileNotFoundError) as exc:
        print(f"agents.ablation: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
