"""The leaderboard's normalised score and its aggregates (rliable).

Per episode, on the same scenario, backend and seed::

    score = 100 (RMSE_fixed - RMSE) / (RMSE_fixed - RMSE_clairvoyant)

0 is the paper's fixed-gain controller, 100 the privileged limit (``clairvoyant``); a policy
worse than fixed gains scores below 0. Over the scenarios of a backend the scores are
aggregated with the interquartile mean (IQM) and stratified-bootstrap 95 % intervals of
``rliable`` (Agarwal, Schwarzer, Castro, Courville, Bellemare, "Deep reinforcement learning
at the edge of the statistical precipice", NeurIPS 2021), with each entry's probability of
improvement over the paper's method (``adaptive_rls``). The scenarios are the tasks; a run
is what is random in an entry (Agarwal et al.: an independent training run):

* a learned entry (its rows' policy names carry a training seed, ``sac-seed1``): a run is a
  training seed, its score on a scenario the mean over that seed's episodes
  (:func:`seed_score_matrix`); the interval says how far another set of training seeds
  could move the IQM;
* a reference entry (deterministic: its only randomness is the episode): a run is an episode
  (:func:`score_matrix`); the interval says how far another set of episode seeds could.

The probability of improvement of a learned entry compares each training seed's mean with
the reference's mean over the same episodes (one run per scenario), not with its single
episodes: the two are evaluated on the same episode seeds, so the spread between episodes
(one tissue is harder than another) is shared by both sides, and a seed's mean against
single episodes would count that shared spread as a difference. A deterministic reference
evaluated again on those seeds gives that mean again, so its per-seed matrix would be that
one row repeated (the same probability). Reference entries keep episodes against episodes.
"""

from __future__ import annotations

import warnings

import numpy as np

__all__ = [
    "LOW",
    "HIGH",
    "REFERENCE",
    "episode_scores",
    "agent_run",
    "score_matrix",
    "seed_score_matrix",
    "aggregate_scores",
    "iqm_score",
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


def agent_run(policy: str) -> tuple[str, int | None]:
    """The entry a row's policy name is reported under and its training seed:
    ``("sac", 1)`` for an agent's ``sac-seed1``, ``(policy, None)`` for any other policy."""
    name, sep, seed = policy.rpartition("-seed")
    return (name, int(seed)) if sep and seed.isdigit() else (policy, None)


def seed_score_matrix(
    rows: list[dict], entry: str, backend: str, scenarios: list[str]
) -> np.ndarray:
    """``(training seeds, tasks)`` matrix of a learned entry on one backend: per training
    seed (rows in ascending seed order, read from the rows' ``policy``, :func:`agent_run`)
    and scenario, the mean ``score`` over that seed's episodes (in episode-seed order).

    Parameters
    ----------
    rows : list of dict
        Episode rows with ``entry``, ``policy``, ``scenario``, ``backend``, ``seed`` and
        ``score``.
    entry, backend : str
        The entry (rows whose ``entry`` key names it) and the backend.
    scenarios : list of str
        The tasks, one column each.

    Returns
    -------
    numpy.ndarray
        Shape ``(n_training_seeds, len(scenarios))``; ``(0, len(scenarios))`` without rows.

    Raises
    ------
    ValueError
        If a row of the entry has no training seed, a training seed has no episode on a
        scenario, or the training seeds hold different numbers of episodes on one scenario.
    """
    cells: dict[tuple[int, str], list[tuple[int, float]]] = {}
    for r in rows:
        if r["entry"] != entry or r["backend"] != backend:
            continue
        train_seed = agent_run(r["policy"])[1]
        if train_seed is None:
            raise ValueError(
                f"{entry} on {backend}: policy={r['policy']!r} has no training seed "
                "(a learned entry's rows are named <agent>-seed<N>)"
            )
        cells.setdefault((train_seed, r["scenario"]), []).append(
            (int(r["seed"]), float(r["score"]))
        )
    train_seeds = sorted({k for k, _ in cells})
    out = np.empty((len(train_seeds), len(scenarios)))
    for j, s in enumerate(scenarios):
        sizes = {k: len(cells.get((k, s), ())) for k in train_seeds}
        if len(set(sizes.values())) > 1 or 0 in sizes.values():
            raise ValueError(
                f"{entry} on {backend}, {s}: episodes per training seed differ {sizes}"
            )
        for i, k in enumerate(train_seeds):
            out[i, j] = np.mean([v for _, v in sorted(cells[(k, s)])])
    return out


def score_matrix(rows: list[dict], entry: str, backend: str, scenarios: list[str]) -> np.ndarray:
    """``(runs, tasks)`` matrix of ``rows``' ``score`` for one entry (rows whose ``entry``
    key names it) on one backend, one column per scenario, a run per episode in seed order
    (a reference entry's runs; a learned entry's are :func:`seed_score_matrix`'s). Raises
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
) -> dict[str, dict]:
    """IQM of the score with its 95 % stratified-bootstrap interval, and the probability of
    improvement over ``reference`` with its interval, per entry (rliable, ``reps``
    replications from ``numpy.random.RandomState(seed)``: reproducible), with ``runs``,
    how many runs per scenario the interval resamples, and ``runs_are`` what they are
    (``"training seeds"`` for a learned entry, ``"episodes"`` for a reference one: the
    module's docstring). Rows need ``entry``, ``policy``, ``scenario``, ``backend``,
    ``seed`` and ``score``; entries with a non-finite score are reported as NaN."""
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


def iqm_score(rows: list[dict], entry: str, backend: str, scenarios: list[str]) -> float:
    """The point estimate of :func:`aggregate_scores` without its intervals: the IQM of
    ``entry``'s runs x ``scenarios`` matrix on ``backend`` (:func:`seed_score_matrix` for a
    learned entry, :func:`score_matrix` for a reference one), NaN without rows or with a
    non-finite score. Rows as :func:`aggregate_scores` takes them."""
    from rliable import metrics

    learned = _is_learned(rows, entry, backend)
    m = (seed_score_matrix if learned else score_matrix)(rows, entry, backend, scenarios)
    if not (m.size and np.all(np.isfinite(m))):
        return float("nan")
    return float(metrics.aggregate_iqm(m))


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


def _is_learned(rows: list[dict], entry: str, backend: str) -> bool:
    """True if ``entry``'s rows on ``backend`` carry a training seed (:func:`agent_run`);
    ``ValueError`` if some do and some do not."""
    kinds = {
        agent_run(r["policy"])[1] is not None
        for r in rows
        if r["entry"] == entry and r["backend"] == backend
    }
    if len(kinds) > 1:
        raise ValueError(f"{entry} on {backend}: rows with and without a training seed")
    return kinds == {True}


def _aggregate(rows, backend, scenarios, entries, reference, reps, seed):
    from rliable import library as rly
    from rliable import metrics

    learned = {e: _is_learned(rows, e, backend) for e in entries}
    mats = {
        e: (seed_score_matrix if learned[e] else score_matrix)(rows, e, backend, scenarios)
        for e in entries
    }
    ref = mats.get(reference)
    out: dict[str, dict] = {}
    # the reference entries first: the bootstrap draws from numpy's global generator, seeded
    # once per call, so each entry's interval depends on the matrices before it; this way the
    # references' do not depend on the agents' (the same as without agents, tested)
    for e in sorted(entries, key=lambda e: learned[e]):
        m = mats[e]
        res: dict = {
            k: float("nan") for k in ("iqm", "iqm_low", "iqm_high", "p_improve", "p_low", "p_high")
        }
        res["runs"] = int(m.shape[0])
        res["runs_are"] = "training seeds" if learned[e] else "episodes"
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
                x, y = m, ref
                # a deterministic side against training seeds: its mean over the same
                # episodes, one run per scenario (the module's docstring says why)
                if learned[e] and not learned[reference]:
                    y = ref.mean(axis=0, keepdims=True)
                elif learned[reference] and not learned[e]:
                    x = m.mean(axis=0, keepdims=True)
                key = f"{e},{reference}"
                point, interval = rly.get_interval_estimates(
                    {key: [x, y]},
                    lambda x, y: np.array([probability_of_improvement(x, y)]),
                    reps=reps,
                    random_state=np.random.RandomState(seed),
                )
                res["p_improve"] = float(point[key][0])
                res["p_low"], res["p_high"] = (float(v) for v in interval[key][:, 0])
        out[e] = res
    return {e: out[e] for e in entries}
