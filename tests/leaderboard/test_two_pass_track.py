"""A benchmark's own score zero (``score_low``, for the two-pass track): validated, left out of
the settings digest, used by the scores, the CLI's anchors and the report's texts."""

from __future__ import annotations

import math

import pytest

from leaderboard.cli import with_cli_entries
from leaderboard.episodes import COLUMNS
from leaderboard.report import aggregate, markdown, ranking, robustness_lines, score_figure
from leaderboard.score import episode_scores
from leaderboard.suite import BenchmarkConfig, load_benchmark

#: the track's protocol
TWO = (("task.first_pass_speed_m_s", 0.005), ("task.passes", 2))


def _cfg(**kw) -> BenchmarkConfig:
    base = dict(
        scenarios=["static_cubes"],
        backends={"reduced": {"seeds": 2}},
        policies=["fixed", "adaptive_rls", "mapped_ff", "clairvoyant"],
    )
    base.update(kw)
    return BenchmarkConfig(**base)


def test_score_low_is_fixed_by_default():
    assert _cfg().score_low == "fixed"
    assert load_benchmark("default").score_low == "fixed"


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


def _report(cfg: BenchmarkConfig, rows: list[dict]) -> str:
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


def test_a_score_that_rounds_to_zero_is_never_minus_zero():
    from leaderboard.report import _score_cell

    cell = _score_cell({"score": {"iqm": -0.3, "iqm_low": -0.4, "iqm_high": 2.6}})
    assert cell == "0 [0, 3]"
    assert _score_cell({"score": {"iqm": -11.2, "iqm_low": -14.0, "iqm_high": -8.4}}) == (
        "-11 [-14, -8]"
    )
