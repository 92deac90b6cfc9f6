"""The leaderboard's two-pass track (``configs/benchmark/two_pass.yaml``): a benchmark's own
score zero (``score_low``), the policies' own episode metrics (``mapped_ff``'s map) in the
rows, the store and the secondary table, and a batched cell's two-pass rows equal to
``rollout``'s."""

from __future__ import annotations

import math

import numpy as np
import pytest

from leaderboard.cells import _cell_rows, _run_batched, _SingleEnvRows
from leaderboard.cli import main, with_cli_entries
from leaderboard.episodes import (
    COLUMN_TYPES,
    COLUMNS,
    POLICY_METRICS,
    episode_columns,
    implausible,
    reports_episode_metrics,
    run_episode,
)
from leaderboard.report import aggregate, markdown, ranking, robustness_lines, score_figure
from leaderboard.score import episode_scores
from leaderboard.store import EpisodeStore
from leaderboard.suite import BenchmarkConfig, EpisodeTask, load_benchmark

#: the track's protocol
TWO = (("task.first_pass_speed_m_s", 0.005), ("task.passes", 2))
#: a short two-pass episode: pass 1 at 20 mm/s, 2 s of pass 2
SHORT_TWO = (("task.duration_s", 2.0), ("task.first_pass_speed_m_s", 0.02), ("task.passes", 2))


def _cfg(**kw) -> BenchmarkConfig:
    base = dict(
        scenarios=["static_cubes"],
        backends={"reduced": {"seeds": 2}},
        policies=["fixed", "adaptive_rls", "mapped_ff", "clairvoyant"],
    )
    base.update(kw)
    return BenchmarkConfig(**base)


# -- the score's zero ------------------------------------------------------------------------
def test_score_low_is_fixed_by_default_and_the_two_pass_tracks_is_adaptive_rls():
    assert _cfg().score_low == "fixed"
    assert load_benchmark("default").score_low == "fixed"
    track = load_benchmark("two_pass")
    assert track.score_low == "adaptive_rls"
    assert track.scenario_overrides == {"task.passes": 2, "task.first_pass_speed_m_s": 0.005}
    assert {"fixed", "adaptive_rls", "predictive_ff", "mapped_ff", "clairvoyant"} <= set(
        track.policies
    )
    assert not (track.agents.algos or track.stress or track.robustness)


@pytest.mark.parametrize(
    ("low", "match"),
    [
        ("nope", r"score_low='nope': is not one of the benchmark's policies"),
        ("clairvoyant", r"score_low='clairvoyant': is the score's 100"),
    ],
)
def test_a_bad_score_low_raises_naming_the_field(low, match):
    with pytest.raises(ValueError, match=match):
        _cfg(score_low=low)
    with pytest.raises(ValueError, match=match):
        load_benchmark("default", score_low=low)


def test_score_low_may_name_a_reference_the_benchmark_does_not_list():
    assert _cfg(policies=["fixed"], score_low="adaptive_lockin").score_low == "adaptive_lockin"


def test_score_low_changes_no_row_so_not_the_digest():
    cfg = load_benchmark("default")
    moved = load_benchmark("default", score_low="adaptive_rls")
    assert cfg.digest(COLUMNS) == moved.digest(COLUMNS)
    # the episode settings still count
    assert cfg.digest(COLUMNS) != load_benchmark("default", settle_s=0.5).digest(COLUMNS)


def test_a_split_with_a_score_low_of_its_own_is_refused(tmp_path):
    split = tmp_path / "split.yaml"
    split.write_text(
        "scenarios: [static_cubes]\nbackends: {reduced: {seeds: 1}}\npolicies: []\n"
        "score_low: adaptive_rls\n"
    )
    with pytest.raises(ValueError, match=r"robustness\[0\].*score_low='adaptive_rls'"):
        _cfg(robustness=[str(split)])


def _rows(rmse: dict[str, float], scenario: str = "static_cubes", seed: int = 0) -> list[dict]:
    return [
        {"policy": p, "scenario": scenario, "backend": "reduced", "seed": seed, "rmse_n": v}
        for p, v in rmse.items()
    ]


def test_episode_scores_put_the_chosen_low_at_zero():
    rows = _rows({"fixed": 5.0, "adaptive_rls": 1.0, "mapped_ff": 0.6, "clairvoyant": 0.2})
    by_fixed = dict(zip((r["policy"] for r in rows), episode_scores(rows), strict=True))
    by_rls = dict(
        zip((r["policy"] for r in rows), episode_scores(rows, low="adaptive_rls"), strict=True)
    )
    assert by_fixed["fixed"] == 0.0 and by_fixed["clairvoyant"] == 100.0
    assert by_rls["adaptive_rls"] == 0.0 and by_rls["clairvoyant"] == 100.0
    assert by_rls["mapped_ff"] == pytest.approx(50.0)
    assert by_rls["fixed"] == pytest.approx(-500.0)


def test_the_cli_adds_the_configs_own_anchors_to_chosen_scenarios():
    cfg = with_cli_entries(_cfg(score_low="adaptive_rls"), ["cardiac"], ["mapped_ff"])
    assert cfg.policies == ["adaptive_rls", "clairvoyant", "mapped_ff"]
    assert cfg.score_low == "adaptive_rls" and cfg.scenarios == ["cardiac"]
    default = with_cli_entries(load_benchmark("default"), ["static_cubes"], ["mapped_ff"])
    assert default.policies == ["fixed", "adaptive_rls", "clairvoyant", "mapped_ff"]


# -- the report --------------------------------------------------------------------------------
def _full_row(policy: str, seed: int, rmse: float, **extra) -> dict:
    row = {c: float("nan") for c in COLUMNS}
    row.update(
        policy=policy,
        kind="privileged" if policy == "clairvoyant" else "reference",
        scenario="static_cubes",
        backend="reduced",
        seed=seed,
        rmse_n=rmse,
        mae_n=rmse,
        max_overshoot_n=0.1,
        time_in_band=0.5,
        ripple_n=0.05,
        steps=100,
        unsafe=False,
        unsafe_cause="",
        failed="",
        config="x",
    )
    row.update(extra)
    return row


_REPORTS: dict[str, str] = {}


def _report(cfg: BenchmarkConfig, rows: list[dict]) -> str:
    # each report once per session (the bootstrap of its intervals is ~3 s)
    key = repr((cfg, rows))
    if key not in _REPORTS:
        _REPORTS[key] = _build_report(cfg, rows)
    return _REPORTS[key]


def _build_report(cfg: BenchmarkConfig, rows: list[dict]) -> str:
    for r, s in zip(rows, episode_scores(rows, low=cfg.score_low), strict=True):
        r["score"] = s
    summary = aggregate(rows)
    ranks = {b: ranking(summary, b, cfg.scenario_labels, rows) for b in cfg.backends}
    return markdown(cfg, summary, [], "softcontact-bench", None, "d", ranks)


def _track_rows(with_map: bool) -> list[dict]:
    rows = []
    for seed in (0, 1):
        rows += [
            _full_row("fixed", seed, 1.5 + seed),
            _full_row("adaptive_rls", seed, 1.0 + seed),
            _full_row("clairvoyant", seed, 0.1),
        ]
        extra = {}
        if with_map:
            extra = dict(
                map_median_error=0.02 + 0.01 * seed,
                map_edge_error_mm=0.3 if seed == 0 else math.inf,
                map_calibration=0.95,
                map_edges=6.0,
            )
        rows.append(_full_row("mapped_ff", seed, 0.5 + seed, **extra))
    return rows


@pytest.mark.slow
def test_the_report_names_the_score_low():
    default = _report(_cfg(), _track_rows(False))
    assert "`100 (RMSE_fixed - RMSE) / (RMSE_fixed - RMSE_clairvoyant)`" in default
    assert "so 0 is the paper's fixed-gain controller and 100" in default
    assert "score_low" not in default and "Scenario overrides" not in default
    track = _report(
        _cfg(score_low="adaptive_rls", scenario_overrides=dict(TWO)), _track_rows(False)
    )
    assert "`100 (RMSE_adaptive_rls - RMSE) / (RMSE_adaptive_rls - RMSE_clairvoyant)`" in track
    assert "so 0 is the paper's adaptive controller (`adaptive_rls`) and 100" in track
    assert "fixed-gain controller" not in track
    assert "`task.passes: 2`" in track and "docs/two_pass.md" in track
    # the reference's own P cell is "–", its score 0 on every episode
    line = next(x for x in track.splitlines() if x.startswith("| ") and "`adaptive_rls`" in x)
    assert "| 0 [0, 0] | – |" in line


@pytest.mark.slow
def test_the_robustness_text_and_score_axis_name_the_score_low(tmp_path, monkeypatch):
    table = {
        "splits": ["x"],
        "scenarios": ["static_cubes"],
        "seeds": [0],
        "entries": [
            {
                "policy": "fixed",
                "kind": "reference",
                "nominal": 1.0,
                "splits": {"x": {"score": 2.0, "drop": -1.0, "unsafe": 0, "episodes": 1}},
            }
        ],
    }
    assert "(as above: 0 fixed gains, 100" in "\n".join(robustness_lines(_cfg(), {"r": table}))
    text = "\n".join(robustness_lines(_cfg(score_low="adaptive_rls"), {"r": table}))
    assert "(as above: 0 `adaptive_rls`, 100" in text
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.axes import Axes

    labels = []
    monkeypatch.setattr(Axes, "set_xlabel", lambda self, text, **kw: labels.append(text))
    for low in ("fixed", "adaptive_rls"):
        cfg = _cfg(score_low=low)
        rows = _track_rows(False)
        for r, s in zip(rows, episode_scores(rows, low=low), strict=True):
            r["score"] = s
        ranks = {"reduced": ranking(aggregate(rows), "reduced", cfg.scenario_labels, rows)}
        score_figure(cfg, ranks, tmp_path / f"{low}.png")
    assert labels == [
        "normalised score (IQM, 95 % CI): 0 fixed gains, 100 clairvoyant",
        "normalised score (IQM, 95 % CI): 0 adaptive_rls, 100 clairvoyant",
    ]


def _secondary(md: str) -> list[str]:
    lines = md.splitlines()
    i = next(k for k, x in enumerate(lines) if x.startswith("| policy | time in band"))
    out = []
    for x in lines[i:]:
        if not x.startswith("|"):
            break
        out.append(x)
    return out


@pytest.mark.slow
def test_the_secondary_table_has_the_map_columns_only_with_map_rows():
    plain = _secondary(_report(_cfg(), _track_rows(False)))
    assert plain[0] == (
        "| policy | time in band | max overshoot (N) | ripple > 5 Hz (N) | K_hat error |"
    )
    table = _secondary(_report(_cfg(score_low="adaptive_rls"), _track_rows(True)))
    assert table[0].endswith(
        "| map median \\|K_map/K − 1\\| | map edge error (mm) | map calibration (95 % band) |"
    )
    assert table[1] == "|" + "---|" * 8
    mapped = next(x for x in table if x.startswith("| `mapped_ff`"))
    # the means over the finite episodes; the edge error's infinite one counted apart
    assert mapped.endswith("| 2.5 % | 0.30 (1 of 2 found too few edges) | 95 % |")
    rls = next(x for x in table if x.startswith("| `adaptive_rls`"))
    assert rls.endswith("| – | – | – |")


def test_aggregate_adds_the_policy_metrics_only_when_rows_carry_them():
    plain = aggregate(_track_rows(False))
    assert not any(k.startswith("map_") for g in plain for k in g)
    summary = aggregate(_track_rows(True))
    mapped = next(g for g in summary if g["policy"] == "mapped_ff")
    assert mapped["map_median_error_mean"] == pytest.approx(0.025)
    assert mapped["map_edge_error_mm_mean"] == pytest.approx(0.3)
    assert mapped["map_edge_error_mm_inf"] == 1
    fixed = next(g for g in summary if g["policy"] == "fixed")
    assert math.isnan(fixed["map_median_error_mean"]) and fixed["map_edge_error_mm_inf"] == 0


# -- the rows and the store ----------------------------------------------------------------------
def test_the_episode_columns_gain_the_policy_metrics_only_with_a_policy_reporting_them():
    assert reports_episode_metrics("mapped_ff")
    assert not reports_episode_metrics("fixed")
    assert episode_columns(load_benchmark("default").policies) == COLUMNS
    assert episode_columns(["fixed", "mapped_ff"]) == (*COLUMNS, *POLICY_METRICS)


def test_the_store_keeps_the_policy_metrics_and_nan_for_the_others(tmp_path):
    store = EpisodeStore(tmp_path / "episodes.csv", episode_columns(["mapped_ff"]), COLUMN_TYPES)
    nan = {m: float("nan") for m in POLICY_METRICS}
    rows = [{**nan, **r} for r in _track_rows(True)]
    store.start()
    for r in rows:
        store.append(r)
    store.close()
    back, notes = store.read()
    assert not notes and len(back) == len(rows)
    fixed = next(r for r in back if r["policy"] == "fixed")
    assert all(math.isnan(fixed[m]) for m in POLICY_METRICS)
    mapped = [r for r in back if r["policy"] == "mapped_ff"]
    assert [r["map_edge_error_mm"] for r in mapped] == [0.3, math.inf]
    assert implausible({**mapped[0], "wall_s": 1.0, "return": -1.0}) is None
    bad = {**mapped[0], "wall_s": 1.0, "return": -1.0, "map_calibration": -0.5}
    assert "map_calibration" in implausible(bad)


# -- a cell's two-pass rows --------------------------------------------------------------------
def _same(a: dict, b: dict, keys) -> None:
    for key in keys:
        x, y = a[key], b[key]
        if isinstance(x, float) and math.isnan(x):
            assert isinstance(y, float) and math.isnan(y), key
        else:
            assert x == y, (key, x, y)


def test_a_policy_reporting_episode_metrics_steps_an_env_per_row():
    tasks = [EpisodeTask("mapped_ff", "static_cubes", "reduced", s, None, TWO) for s in (0, 1)]
    rows, built = _cell_rows(tasks)
    assert type(rows) is _SingleEnvRows and len(built) == 2
    rows.close()


@pytest.mark.slow
def test_a_batched_two_pass_cell_scores_pass_two_as_run_episode_does():
    # k_hat_error's window starts at pass 2's first contact, not pass 1's
    tasks = [
        EpisodeTask("adaptive_lockin", "static_cubes", "reduced", s, None, SHORT_TWO, 0.5)
        for s in (0, 1)
    ]
    batched = _run_batched(tasks)
    for row, task in zip(batched, tasks, strict=True):
        single = run_episode(task)
        assert not single["failed"] and np.isfinite(single["k_hat_error"])
        _same(row, single, [c for c in single if c != "wall_s"])


@pytest.mark.slow
def test_a_two_pass_cell_row_of_mapped_ff_equals_run_episodes_with_its_map():
    task = EpisodeTask("mapped_ff", "static_cubes", "reduced", 0, None, SHORT_TWO, 0.5)
    (row,) = _run_batched([task])
    single = run_episode(task)
    assert not row["failed"] and set(POLICY_METRICS) <= set(row)
    assert row.keys() == single.keys()
    _same(row, single, [c for c in single if c != "wall_s"])


@pytest.mark.slow  # two full two-pass episodes, ~15 s
def test_a_leaderboard_cell_row_of_mapped_ff_equals_softcontact_evals():
    from leaderboard.entries import PolicyEntry
    from leaderboard.evaluate import evaluate

    (row,) = _run_batched([EpisodeTask("mapped_ff", "static_cubes", "reduced", 0, None, TWO)])
    (ev,), _ = evaluate(PolicyEntry("mapped_ff"), "static_cubes", "reduced", [0], dict(TWO))
    # (the episode's own metrics that the leaderboard's rows do not record)
    keys = [k for k in ev if k not in ("seed", "kind", "rmse_all_n", "mean_error_n")]
    assert set(POLICY_METRICS) <= set(keys)
    _same(row, ev, keys)
    assert ev["map_edges"] >= 1 and ev["rmse_n"] < 1.0


@pytest.mark.slow  # a tiny two-pass benchmark, run then resumed (~40 s)
def test_a_two_pass_benchmark_writes_the_map_columns_and_resumes(tmp_path, capsys):
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(
        "scenarios: [static_cubes]\nbackends: {reduced: {seeds: 2}}\n"
        "policies: [fixed, adaptive_rls, mapped_ff, clairvoyant]\n"
        "scenario_overrides: {task.passes: 2, task.first_pass_speed_m_s: 0.02, "
        "task.duration_s: 2.0}\nscore_low: adaptive_rls\nsettle_s: 0.5\n"
    )
    out = tmp_path / "lb"
    args = ["--config", str(cfg), "--out", str(out), "--figures", "", "--no-progress"]
    assert main([*args, "--jobs", "1"]) == 0
    first = {p: (out / p).read_bytes() for p in ("episodes.csv", "summary.csv", "LEADERBOARD.md")}
    header = first["episodes.csv"].decode().splitlines()[0].split(",")
    assert header == [*COLUMNS, *POLICY_METRICS]
    assert "map edge error (mm)" in first["LEADERBOARD.md"].decode()
    capsys.readouterr()
    assert main([*args, "--jobs", "1", "--resume"]) == 0
    assert "8 episodes (8 reused)" in capsys.readouterr().out
    assert {p: (out / p).read_bytes() for p in first} == first


def test_a_score_that_rounds_to_zero_is_never_minus_zero():
    from leaderboard.report import _score_cell

    cell = _score_cell({"score": {"iqm": -0.3, "iqm_low": -0.4, "iqm_high": 2.6}})
    assert cell == "0 [0, 3]"
    assert _score_cell({"score": {"iqm": -11.2, "iqm_low": -14.0, "iqm_high": -8.4}}) == (
        "-11 [-14, -8]"
    )
