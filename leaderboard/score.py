"""The leaderboard's normalised score and its aggregates (rliable).

Per episode, on the same scenario, backend and seed::

    score = 100 (RMSE_fixed - RMSE) / (RMSE_fixed - RMSE_clairvoyant)

0 is the paper's fixed-gain controller, 100 the privileged limit (``clairvoyant``); a policy
worse than fixed gains scores below 0. Over the scenarios of a backend the scores are
aggregated with the interquartile mean (IQM) and stratified-bootstrap 95 % intervals of
``rliable`` (Agarwal, Schwarzer, Castro, Courville, Bellemare, "Deep reinforcement learning
at the edge of the statistical precipice", NeurIPS 2021), with each entry's probability of
improvement over the paper's method (``adaptive_rls``). An entry's runs are its episodes
(agents: every training seed x episode seed); the scenarios are the tasks.
"""

from __future__ import annotations

import warnings

import numpy as np

__all__ = [
    "LOW",
    "HIGH",
    "REFERENCE",
    "episode_scores",
    "score_matrix",
    "aggregate_scores",
    "probability_of_improvement",
]

#: the entries that define 0 and 100, and the one improvement is measured against
LOW, HIGH, REFERENCE = "fixed", "clairvoyant", "adaptive_rls"


def episode_scores(rows: list[dict], low: str = LOW, high: str = HIGH) -> list[float]:
    """The normalised score of each row (NaN where the cell has no ``low``/``high`` row or
    where they do not differ), in the order of ``rows``."""
    ref: dict[tuple, dict[str, float]] = {}
    for r in rows:
        if r["policy"] in (low, high):
            cell = (r["scenario"], r["backend"], int(r["seed"]))
            ref.setdefault(cell, {})[r["policy"]] = float(r["rmse_n"])
    out = []
    for r in rows:
        cell = ref.get((r["scenario"], r["backend"], int(r["seed"])), {})
        lo, hi = cell.get(low, np.nan), cell.get(high, np.nan)
        span = lo - hi
        # 100 (RMSE_fixed - RMSE) / (RMSE_fixed - RMSE_clairvoyant)
        ok = np.isfinite(span) and span > 0
        out.append(float(100.0 * (lo - float(r["rmse_n"])) / span) if ok else float("nan"))
    return out


def score_matrix(rows: list[dict], entry: str, backend: str, scenarios: list[str]) -> np.ndarray:
    """``(runs, tasks)`` matrix of ``rows``' ``score`` for one entry (rows whose ``entry``
    key names it) on one backend, one column per scenario, runs in seed order. Raises
    ``ValueError`` if the scenarios hold different numbers of episodes."""
    cols = []
    for s in scenarios:
        rs = sorted(
            (
                r
                for r in rows
                if r["entry"] == entry and r["backend"] == backend and r["scenario"] == s
            ),
            key=lambda r: (r["policy"], int(r["seed"])),
        )
        cols.append([float(r["score"]) for r in rs])
    sizes = {len(c) for c in cols}
    if len(sizes) != 1:
        raise ValueError(
            f"{entry} on {backend}: episodes per scenario differ {dict(zip(scenarios, map(len, cols), strict=True))}"
        )
    return np.array(cols, dtype=float).T


def aggregate_scores(
    rows: list[dict],
    backend: str,
    scenarios: list[str],
    entries: list[str],
    reference: str = REFERENCE,
    reps: int = 2000,
    seed: int = 0,
) -> dict[str, dict[str, float]]:
    """IQM of the score with its 95 % stratified-bootstrap interval, and the probability of
    improvement over ``reference`` with its interval, per entry (rliable, ``reps``
    replications from ``numpy.random.RandomState(seed)``: reproducible). Rows need
    ``entry``, ``policy``, ``scenario``, ``backend``, ``seed`` and ``score``; entries with a
    non-finite score are reported as NaN."""
    state = np.random.get_state()  # noqa: NPY002 - rliable uses the legacy global generator
    # rliable 1.2.0 draws its stratified resampling indices from numpy's global generator
    # (its random_state reaches only arch's own draws): seed it for this call, then restore
    # the caller's state
    np.random.seed(seed)  # noqa: NPY002
    try:
        with warnings.catch_warnings():
            # arch deprecates the random_state keyword that rliable 1.2.0 passes
            warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
            return _aggregate(rows, backend, scenarios, entries, reference, reps, seed)
    finally:
        np.random.set_state(state)  # noqa: NPY002


def probability_of_improvement(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """``P(X > Y)`` averaged over tasks, bit-identical to rliable's
    ``metrics.probability_of_improvement`` (runs x tasks matrices) and about 100x faster.

    rliable takes per task the Mann-Whitney statistic ``U = sum_ij [x_i > y_j] + 0.5 [x_i =
    y_j]`` from ``scipy.stats.mannwhitneyu`` (a rank sum: a whole or half number, exact in
    floating point), divided by ``n_x n_y``, and 0.5 where the two columns are equal; here ``U``
    is the same count taken directly. Inside the bootstrap (2 000 replications per entry and
    backend) scipy's per-call overhead took most of the leaderboard's report time."""
    num_runs_x, num_runs_y = scores_x.shape[0], scores_y.shape[0]
    per_task = []
    for task in range(scores_x.shape[1]):
        x, y = scores_x[:, task], scores_y[:, task]
        if np.array_equal(x, y):
            per_task.append(0.5)
            continue
        # U = #(x_i > y_j) + 0.5 #(x_i = y_j)
        u = np.float64(np.count_nonzero(x[:, None] > y[None, :])) + 0.5 * np.float64(
            np.count_nonzero(x[:, None] == y[None, :])
        )
        per_task.append(u / (num_runs_x * num_runs_y))
    return np.mean(per_task)


def _aggregate(rows, backend, scenarios, entries, reference, reps, seed):
    from rliable import library as rly
    from rliable import metrics

    out: dict[str, dict[str, float]] = {}
    mats = {e: score_matrix(rows, e, backend, scenarios) for e in entries}
    ref = mats.get(reference)
    for e, m in mats.items():
        res = {
            k: float("nan") for k in ("iqm", "iqm_low", "iqm_high", "p_improve", "p_low", "p_high")
        }
        if m.size and np.all(np.isfinite(m)):
            point, interval = rly.get_interval_estimates(
                {e: m},
                lambda x: np.array([metrics.aggregate_iqm(x)]),
                reps=reps,
                random_state=np.random.RandomState(seed),
            )
            res["iqm"] = float(point[e][0])
            res["iqm_low"], res["iqm_high"] = (float(v) for v in interval[e][:, 0])
            if ref is not None and ref.size and np.all(np.isfinite(ref)) and e != reference:
                key = f"{e},{reference}"
                point, interval = rly.get_interval_estimates(
                    {key: [m, ref]},
                    lambda x, y: np.array([probability_of_improvement(x, y)]),
                    reps=reps,
                    random_state=np.random.RandomState(seed),
                )
                res["p_improve"] = float(point[key][0])
                res["p_low"], res["p_high"] = (float(v) for v in interval[key][:, 0])
        out[e] = res
    return out
