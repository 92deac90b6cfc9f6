"""A learned entry's runs are its training seeds (Agarwal et al. 2021: a run is an
independent training run), a reference entry's its episodes: the per-seed matrix, the
intervals it gives, and the report's mark on too few seeds."""

import numpy as np
import pytest

from leaderboard.report import MIN_TRAINING_SEEDS, aggregate, markdown, ranking
from leaderboard.score import aggregate_scores, score_matrix, seed_score_matrix
from leaderboard.suite import BenchmarkConfig

SCENARIOS = ["static_cubes", "cardiac"]
EPISODES = [0, 1, 2, 3]


def _row(policy, scenario, seed, score, kind="reference"):
    row = {
        "policy": policy,
        "entry": policy.rpartition("-seed")[0] if kind == "learned" else policy,
        "kind": kind,
        "scenario": scenario,
        "backend": "reduced",
        "seed": seed,
        "score": float(score),
        "unsafe": False,
    }
    for m in ("rmse_n", "mae_n", "max_overshoot_n", "time_in_band", "ripple_n", "return"):
        row[m] = 1.0
    row["k_hat_error"] = float("nan")
    return row


def _agent(name, scores):
    """Rows of agent ``name``: ``scores[k][scenario]`` the episode scores of training seed k."""
    return [
        _row(f"{name}-seed{k}", s, e, v, "learned")
        for k, by in enumerate(scores)
        for s in SCENARIOS
        for e, v in zip(EPISODES, by[s], strict=True)
    ]


def _reference(name, by):
    return [_row(name, s, e, v) for s in SCENARIOS for e, v in zip(EPISODES, by[s], strict=True)]


def test_seed_matrix_holds_each_training_seeds_episode_mean_per_scenario():
    rng = np.random.default_rng(3)
    scores = [{s: rng.normal(20, 15, len(EPISODES)).tolist() for s in SCENARIOS} for _ in range(3)]
    rows = _agent("sac", scores)
    rows = [rows[i] for i in rng.permutation(len(rows))]  # the rows' order does not matter
    m = seed_score_matrix(rows, "sac", "reduced", SCENARIOS)
    assert m.shape == (3, len(SCENARIOS))
    expected = [[np.mean(scores[k][s]) for s in SCENARIOS] for k in range(3)]
    assert m.tolist() == expected
    # the aggregate's runs are those rows, not the 12 episodes per scenario
    agg = aggregate_scores(rows, "reduced", SCENARIOS, ["sac"], reps=200)["sac"]
    assert (agg["runs"], agg["runs_are"]) == (3, "training seeds")
    from rliable import metrics

    assert agg["iqm"] == metrics.aggregate_iqm(m)
    assert agg["iqm"] != metrics.aggregate_iqm(score_matrix(rows, "sac", "reduced", SCENARIOS))


def test_seed_matrix_rejects_a_training_seed_missing_episodes():
    rows = _agent("sac", [{s: [1.0] * 4 for s in SCENARIOS}] * 2)
    rows = [r for r in rows if not (r["policy"] == "sac-seed1" and r["seed"] == 3)]
    with pytest.raises(ValueError, match="episodes per training seed differ"):
        seed_score_matrix(rows, "sac", "reduced", SCENARIOS)


def test_interval_covers_the_spread_between_training_seeds_not_episodes():
    # the same 16 episode scores per scenario, arranged two ways: `split` has training seeds
    # that disagree (each seed's episodes equal), `spread` seeds that agree (each seed's
    # episodes spread alike); with episodes as runs both would have the same spread
    values = [0.0, 10.0, 30.0, 40.0]
    split = _agent("split", [{s: [v] * 4 for s in SCENARIOS} for v in values])
    spread = _agent("spread", [{s: values for s in SCENARIOS}] * 4)
    pooled = [
        sorted(score_matrix(rows, e, "reduced", SCENARIOS).ravel())
        for rows, e in ((split, "split"), (spread, "spread"))
    ]
    assert pooled[0] == pooled[1]
    agg = aggregate_scores(split + spread, "reduced", SCENARIOS, ["split", "spread"], reps=500)
    assert agg["split"]["iqm_high"] - agg["split"]["iqm_low"] > 10.0
    assert agg["spread"]["iqm_low"] == agg["spread"]["iqm_high"] == agg["spread"]["iqm"] == 20.0


def test_probability_of_improvement_of_seeds_is_against_the_references_episode_mean():
    # adaptive_rls: deterministic, episodes 0..90 (mean 45); every training seed's mean is
    # 50 (its own episodes spread like the reference's): each seed beats the reference's
    # mean, though not each of its episodes
    ref = _reference("adaptive_rls", {s: [0.0, 30.0, 60.0, 90.0] for s in SCENARIOS})
    agent = _agent("sac", [{s: [5.0, 35.0, 65.0, 95.0] for s in SCENARIOS}] * 3)
    mine = _reference("mine", {s: [5.0, 35.0, 65.0, 95.0] for s in SCENARIOS})
    agg = aggregate_scores(
        ref + agent + mine, "reduced", SCENARIOS, ["adaptive_rls", "sac", "mine"]
    )
    assert agg["sac"]["p_improve"] == agg["sac"]["p_low"] == agg["sac"]["p_high"] == 1.0
    # a deterministic entry with the same episodes: episodes against episodes (10 of 16)
    assert agg["mine"]["p_improve"] == pytest.approx(10 / 16)
    assert (agg["mine"]["runs"], agg["mine"]["runs_are"]) == (4, "episodes")


@pytest.mark.slow
def test_reference_entries_do_not_depend_on_the_agents_beside_them():
    rng = np.random.default_rng(0)
    refs = []
    for name in ("adaptive_rls", "fixed", "mine"):
        refs += _reference(name, {s: rng.normal(0, 20, 4).tolist() for s in SCENARIOS})
    agent = _agent("sac", [{s: rng.normal(0, 20, 4).tolist() for s in SCENARIOS} for _ in range(2)])
    alone = aggregate_scores(refs, "reduced", SCENARIOS, ["adaptive_rls", "fixed", "mine"])
    # the agent listed first: its bootstrap draws do not come before the references'
    both = aggregate_scores(
        agent + refs, "reduced", SCENARIOS, ["sac", "adaptive_rls", "fixed", "mine"]
    )
    assert list(both) == ["sac", "adaptive_rls", "fixed", "mine"]
    for e in alone:  # == but NaN equal to NaN (adaptive_rls has no P against itself)
        np.testing.assert_equal(both[e], alone[e])


def _board(n_seeds):
    rng = np.random.default_rng(1)
    rows = []
    for name in ("adaptive_rls", "fixed"):
        rows += _reference(name, {s: rng.normal(0, 20, 4).tolist() for s in SCENARIOS})
    scores = [{s: rng.normal(30, 20, 4).tolist() for s in SCENARIOS} for _ in range(n_seeds)]
    rows += _agent("sac", scores)
    cfg = BenchmarkConfig(
        scenarios=SCENARIOS, backends={"reduced": {"seeds": 4}}, policies=["fixed"]
    )
    summary = aggregate(rows)
    ranks = {"reduced": ranking(summary, "reduced", SCENARIOS, rows)}
    md = markdown(cfg, summary, [], "softcontact-bench", ranks=ranks)
    table = {}  # each entry's row of the ranking (its first row: the secondary table's after)
    for ln in md.splitlines():
        if ln.startswith("| ") and "`" in ln:
            table.setdefault(ln.split("`")[1], ln)
    return md, table


@pytest.mark.parametrize("n_seeds", [1, MIN_TRAINING_SEEDS - 1])
def test_report_marks_a_learned_row_with_fewer_than_5_training_seeds(n_seeds):
    md, table = _board(n_seeds)
    seeds = f"{n_seeds} training seed{'s' if n_seeds > 1 else ''}"
    assert f"| learned | {seeds} |" in table["sac"]
    assert table["sac"].count("‡") == 2  # the score's interval and P's
    assert "‡" not in table["adaptive_rls"] and "| 4 episodes |" in table["adaptive_rls"]
    assert "‡ `sac`: fewer than 5 training seeds" in md


def test_report_does_not_mark_5_training_seeds():
    md, table = _board(MIN_TRAINING_SEEDS)
    assert "| learned | 5 training seeds |" in table["sac"]
    assert "‡" not in table["sac"]
    assert "‡ `" not in md
    # the header still says what each kind's interval covers
    assert "agent's run is a training seed" in md and "its runs are its episodes" in md


def test_budget_table_sums_each_kinds_training_over_its_seeds():
    from leaderboard.report import _budget_lines

    agents = [
        {"name": f"ppo-seed{s}", "timesteps": 401408, "seconds": 360.0, "final_eval_return": 0}
        for s in range(5)
    ] + [{"name": "td3_ffs-seed0", "timesteps": 256000, "seconds": 7200.0, "final_eval_return": 0}]
    lines = _budget_lines(agents)
    assert "| `ppo` | 5 | 401408 | 0.50 |" in lines  # 5 x 360 s = 0.5 CPU-h
    assert "| `td3_ffs` | 1 | 256000 | 2.00 |" in lines


def test_score_matrix_of_rows_read_back_from_disk_is_the_same():
    # the report aggregates rows read back from episodes.csv: their strings are new objects
    # equal to the settings' names, and must select the same episodes
    import json

    rng = np.random.default_rng(5)
    rows = _reference("mine", {s: rng.normal(30, 10, len(EPISODES)).tolist() for s in SCENARIOS})
    back = json.loads(json.dumps(rows))
    names = ["".join(list(s)) for s in SCENARIOS]  # equal, not the same objects
    m = score_matrix(back, "".join(list("mine")), "".join(list("reduced")), names)
    assert m.shape == (len(EPISODES), len(SCENARIOS))
    assert m.tolist() == score_matrix(rows, "mine", "reduced", SCENARIOS).tolist()


@pytest.mark.slow
def test_aggregate_scores_intervals_are_2000_bootstrap_replications():
    # the leaderboard's intervals: 2 000 replications (score.py, the report's tables)
    rng = np.random.default_rng(6)
    rows = []
    for name in ("adaptive_rls", "mine"):
        rows += _reference(name, {s: rng.normal(20, 15, len(EPISODES)).tolist() for s in SCENARIOS})
    entries = ["adaptive_rls", "mine"]

    def bounds(**kw):
        mine = aggregate_scores(rows, "reduced", SCENARIOS, entries, **kw)["mine"]
        return [mine[k] for k in ("iqm_low", "iqm_high", "p_low", "p_high")]

    assert bounds() == bounds(reps=2000)
    assert bounds() != bounds(reps=2001)
