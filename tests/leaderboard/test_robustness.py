"""The robustness splits (issue 27): their configs, their episodes, and the Robustness table
(each split's score and its drop from the nominal) in summary.json and LEADERBOARD.md."""

import dataclasses
import json
from pathlib import Path

import pytest
from test_leaderboard import _row as _episode_row

from leaderboard.cli import main as bench_main
from leaderboard.cli import with_cli_entries
from leaderboard.report import aggregate, markdown, robustness, robustness_lines
from leaderboard.score import episode_scores
from leaderboard.suite import (
    BenchmarkConfig,
    episode_seeds,
    load_benchmark,
    load_split,
    shipped_splits,
)
from softcontact_env.config import load_scenario

SPLITS = ["heart_rate_+30", "heart_rate_-30", "arrhythmic", "loop_delay", "sensor_noise_x3"]
#: the beat-to-beat options of arrhythmic_heart.yaml that the arrhythmic split applies
BEAT_TO_BEAT = (
    "rr_sd_fraction",
    "rr_lf_hf_ratio",
    "ectopic_rate_per_min",
    "ectopic_prematurity",
    "respiration_interval_sd_fraction",
    "respiration_depth_sd_fraction",
)


BASE = "scenarios: [random_tissue]\nbackends: {reduced: {seeds: 2}}\npolicies: []\n"


def _split(tmp_path, text: str, name: str = "delay") -> str:
    """A split YAML ``name.yaml`` in ``tmp_path``: :data:`BASE` (random_tissue, 2 reduced
    seeds, no policies) with the top-level keys of ``text`` added or replaced."""
    keys = {line.split(":")[0] for line in text.splitlines()}
    kept = "".join(ln + "\n" for ln in BASE.splitlines() if ln.split(":")[0] not in keys)
    path = tmp_path / f"{name}.yaml"
    path.write_text(kept + text)
    return str(path)


def _cfg(**kw) -> BenchmarkConfig:
    base = dict(
        scenarios=["random_tissue"],
        backends={"reduced": {"seeds": 5}, "pybullet": {"seeds": 2}},
        policies=["fixed", "clairvoyant"],
    )
    return BenchmarkConfig(**{**base, **kw})


# -- the shipped splits -----------------------------------------------------------------------
def test_shipped_splits_load_validate_and_move_what_they_say():
    assert set(shipped_splits()) == set(SPLITS)
    assert load_benchmark("default").robustness == SPLITS
    default = load_benchmark("default")
    nominal = load_scenario("random_tissue")
    for name in SPLITS:
        split = load_split(name)
        assert split.name == name and split.scenarios == ["random_tissue"]
        assert split.policies == [] and split.agents.algos == [] and split.stress is None
        # fewer seeds than the nominal on both backends
        # the reduced backend only (the arm's seeds would cost 2.5 min of make benchmark)
        assert set(split.backends) == {"reduced"}
        for b, spec in split.backends.items():
            assert spec.seeds < default.backends[b].seeds
        load_scenario("random_tissue", **split.scenario_overrides)  # validates
    motion = nominal.motion
    for name, factor in (("heart_rate_+30", 1.3), ("heart_rate_-30", 0.7)):
        ov = load_split(name).scenario_overrides
        assert ov == {
            "motion.cardiac_rate_hz": pytest.approx(factor * motion.cardiac_rate_hz),
            "motion.frequency_hz": pytest.approx(factor * motion.frequency_hz),
        }
    ov = load_split("arrhythmic").scenario_overrides
    heart = load_scenario("arrhythmic_heart").motion
    assert ov.pop("random_tissue.motion_kinds") == ["physiological"]
    assert ov == {f"motion.{k}": getattr(heart, k) for k in BEAT_TO_BEAT}
    moved = load_scenario("random_tissue", **load_split("arrhythmic").scenario_overrides)
    # every reset draws the physiological kind, which then varies from beat to beat
    assert moved.random_tissue.motion_kinds == ("physiological",)
    assert dataclasses.replace(moved.motion, kind="physiological").beat_to_beat
    (delay,) = load_split("loop_delay").scenario_overrides.items()
    assert delay[0] == "robot.total_delay_s" and nominal.robot.total_delay_s < delay[1]
    assert 0.10 <= delay[1] <= 0.25
    assert load_split("sensor_noise_x3").scenario_overrides == {
        "sensor.noise_std_n": pytest.approx(3 * nominal.sensor.noise_std_n)
    }


# -- bad entries, by their field --------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "robust", "match"),
    [
        ("", ["nope"], r"robustness\[0\]='nope': not a shipped split \(arrhythmic, "),
        ("policies: [fixed]\n", None, "lists policies or agents"),
        ("stress: stress\n", None, "no stress or robustness of its own"),
        ("name: stress\n", None, "reported as 'stress'"),
        ("", "twice", r"robustness\[1\]=.*reported as 'delay' like .* another split"),
        ("scenarios: [static_cubes]\n", None, "scenario 'static_cubes' is not one of"),
        ("backends: {reduced: {seeds: 6}}\n", None, "backends.reduced.seeds=6 is more than"),
        ("", "disagree", r"robustness\[1\]=.*runs \['random_tissue'\] with 5 .*must agree"),
        ("scenario_overrides: {motion.rr_sd_fraction: 0.5}\n", None, "motion.rr_sd_fraction"),
    ],
)
def test_bad_splits_raise_naming_the_entry(tmp_path, text, robust, match):
    path = _split(tmp_path, text)
    if robust is None:
        entries = [path]
    elif robust == "twice":
        entries = [path, path]
    elif robust == "disagree":
        entries = [path, "loop_delay"]
    else:
        entries = robust
    with pytest.raises(ValueError, match=match):
        _cfg(robustness=entries)


def test_robustness_must_be_a_list_of_strings():
    with pytest.raises(ValueError, match="robustness=5: must be a list"):
        _cfg(robustness=5)
    with pytest.raises(ValueError, match=r"robustness\[0\]=3: must be a string"):
        _cfg(robustness=[3])


# -- the episodes -----------------------------------------------------------------------------
def test_tasks_run_every_entry_on_each_split_with_its_label_and_overrides(tmp_path):
    agents = {"algos": ["ppo"], "seeds": [0, 1]}
    plain = _cfg(agents=agents).tasks(tmp_path)
    cfg = _cfg(agents=agents, robustness=SPLITS)
    tasks = cfg.tasks(tmp_path)
    # the nominal episodes first, as without splits
    assert tasks[: len(plain)] == plain
    entries = ["fixed", "clairvoyant", "ppo-seed0", "ppo-seed1"]
    seeds = {"reduced": episode_seeds("random_tissue", 5)}
    rest = tasks[len(plain) :]
    assert len(rest) == len(SPLITS) * len(entries) * 5
    for name in SPLITS:
        mine = [t for t in rest if t.label == f"random_tissue@{name}"]
        assert len(mine) == len(entries) * 5
        overrides = tuple(sorted(load_split(name).scenario_overrides.items()))
        assert all(t.scenario_overrides == overrides for t in mine)
        assert {t.scenario for t in mine} == {"random_tissue"}
        assert {t.backend for t in mine} == {"reduced"}
        got = {(t.policy, t.seed) for t in mine}
        assert got == {(p, s) for p in entries for s in seeds["reduced"]}
        assert {t.agent_dir for t in mine if t.policy == "ppo-seed1"} == {
            str(tmp_path / "ppo-seed1")
        }
        assert {t.key[1] for t in mine} == {f"random_tissue@{name}"}
    assert cfg.robustness_splits == {name: ["random_tissue"] for name in SPLITS}
    # a split is the nominal setting with its overrides on top
    short = _cfg(scenario_overrides={"task.duration_s": 2.0}, robustness=["loop_delay"])
    split_tasks = [t for t in short.tasks(tmp_path) if t.label == "random_tissue@loop_delay"]
    assert split_tasks and all(
        t.scenario_overrides == (("robot.total_delay_s", 0.2), ("task.duration_s", 2.0))
        for t in split_tasks
    )
    # a backend left out of the run is left out of the splits too; --scenario drops them
    reduced = with_cli_entries(cfg, [], [], ["reduced"]).tasks(tmp_path)
    assert {t.backend for t in reduced} == {"reduced"}
    assert with_cli_entries(cfg, ["cardiac"], []).robustness == []


def test_the_digest_covers_the_splits_contents(tmp_path):
    path = _split(tmp_path, "scenario_overrides: {robot.total_delay_s: 0.2}\n")
    before = _cfg(robustness=[path]).digest()
    assert before != _cfg().digest()
    _split(tmp_path, "scenario_overrides: {robot.total_delay_s: 0.25}\n")
    assert _cfg(robustness=[path]).digest() != before


# -- the table --------------------------------------------------------------------------------
def _row(policy, scenario, seed, rmse, kind="reference", unsafe=False, backend="reduced"):
    # test_leaderboard's episode row, at an episode seed
    return {**_episode_row(policy, scenario, rmse, unsafe, kind, backend), "seed": seed}


NOM, SPLIT = "random_tissue", "random_tissue@delay"
#: the fixed gains' RMSE per seed (clairvoyant: 0 everywhere), nominal and on the split
FIXED = {NOM: {0: 1.0, 1: 2.0, 2: 1.0}, SPLIT: {0: 2.0, 1: 4.0}}


def _at(scenario, seed, score):
    """The RMSE that scores ``score`` on this cell: fixed (1 - score / 100)."""
    return FIXED[scenario][seed] * (1 - score / 100)


def _rows() -> list[dict]:
    """Nominal seeds 0-2 and the split ``delay`` on seeds 0-1: the anchors, a reference ``ref``
    and an agent ``ag`` of four training seeds; every score is given per cell (_at)."""
    rows = []
    for scenario, seeds in FIXED.items():
        for seed, rmse in seeds.items():
            rows += [_row("fixed", scenario, seed, rmse)]
            rows += [_row("clairvoyant", scenario, seed, 0.0, "privileged")]
    # ref: 50 on the nominal seeds 0 and 1 (100 on seed 2: not a seed of the split), 25 on
    # the split, where seed 1 is unsafe
    rows += [_row("ref", NOM, s, _at(NOM, s, score)) for s, score in ((0, 50), (1, 50), (2, 100))]
    rows += [_row("ref", SPLIT, s, _at(SPLIT, s, 25), unsafe=s == 1) for s in (0, 1)]
    # ag: per training seed the same score on both episodes; IQM over 4 training seeds = the
    # mean of the middle two
    for k, (nominal, split) in enumerate(((80, 50), (40, 20), (60, 30), (0, 10))):
        policy = f"ag-seed{k}"
        rows += [_row(policy, NOM, s, _at(NOM, s, nominal), "learned") for s in (0, 1)]
        rows += [_row(policy, NOM, 2, _at(NOM, 2, 0), "learned")]
        rows += [_row(policy, SPLIT, s, _at(SPLIT, s, split), "learned") for s in (0, 1)]
    for r, score in zip(rows, episode_scores(rows), strict=True):
        r["score"] = score
    return rows


def test_robustness_scores_and_drops_by_hand():
    table = robustness(_rows(), "reduced", {"delay": ["random_tissue"]}, ["ag", "ref", "fixed"])
    assert table["splits"] == ["delay"]
    assert table["scenarios"] == ["random_tissue"] and table["seeds"] == [0, 1]
    by = {e["policy"]: e for e in table["entries"]}
    assert list(by) == ["ag", "ref", "fixed"]
    # ref: nominal mean(50, 50) on the split's seeds, not with seed 2's 100; on the split 25
    # with the split's own anchors (fixed 2 and 4 N: the nominal's 1 and 2 N would give -50)
    ref = by["ref"]
    assert ref["kind"] == "reference" and ref["nominal"] == pytest.approx(50.0)
    assert ref["splits"]["delay"] == {
        "score": pytest.approx(25.0),
        "drop": pytest.approx(25.0),
        "unsafe": 1,
        "episodes": 2,
    }
    # ag: seed means 80, 40, 60, 0 -> IQM (40 + 60) / 2 = 50; split 50, 20, 30, 10 -> 25
    ag = by["ag"]
    assert ag["kind"] == "learned" and ag["nominal"] == pytest.approx(50.0)
    assert ag["splits"]["delay"]["score"] == pytest.approx(25.0)
    assert ag["splits"]["delay"]["drop"] == pytest.approx(25.0)
    assert ag["splits"]["delay"]["unsafe"] == 0 and ag["splits"]["delay"]["episodes"] == 8
    assert by["fixed"]["nominal"] == 0.0 and by["fixed"]["splits"]["delay"]["drop"] == 0.0
    # no split episodes on a backend: an empty table
    empty = robustness(_rows(), "pybullet", {"delay": ["random_tissue"]}, ["ref"])
    assert empty == {"splits": [], "scenarios": [], "seeds": [], "entries": []}


def test_robustness_section_by_hand(tmp_path):
    path = _split(tmp_path, "scenario_overrides: {robot.total_delay_s: 0.2}\n")
    cfg = _cfg(backends={"reduced": {"seeds": 3}}, robustness=[path])
    rows = _rows()
    rows[-1]["score"] = float("nan")  # a failed episode of ag-seed3 on the split
    tables = {"reduced": robustness(rows, "reduced", cfg.robustness_splits, ["ref", "ag"])}
    lines = robustness_lines(cfg, tables)
    assert lines[0] == "## Robustness"
    assert "- `delay` (random_tissue): `robot.total_delay_s: 0.2`" in lines
    assert "Robustness on `reduced` (random_tissue, 2 episode seeds per split: 0-1):" in lines
    i = lines.index("| policy | kind | nominal | `delay` |")
    assert lines[i + 1 : i + 4] == [
        "|---|---|---|---|",
        "| `ref` | reference | 50 | 25 (25), unsafe 1/2 |",
        "| `ag` | learned | 50 | – (–) |",
    ]
    assert robustness_lines(cfg, {"reduced": robustness(rows, "reduced", {}, ["ref"])}) == []


def _sections(md: str) -> dict[str, str]:
    """The Markdown's ``## `` sections by heading (the text before the first: ``""``)."""
    out, head = {}, ""
    for line in md.splitlines(keepends=True):
        if line.startswith("## "):
            head = line.strip()
        out[head] = out.get(head, "") + line
    return out


def test_the_nominal_tables_do_not_change_with_splits(tmp_path):
    path = _split(tmp_path, "scenario_overrides: {robot.total_delay_s: 0.2}\n")
    rows = _rows()
    nominal_rows = [r for r in rows if r["scenario"] == NOM]
    plain = _cfg(backends={"reduced": {"seeds": 3}})
    cfg = _cfg(backends={"reduced": {"seeds": 3}}, robustness=[path])
    entries = ["ref", "ag", "fixed", "clairvoyant"]
    tables = {"reduced": robustness(rows, "reduced", cfg.robustness_splits, entries)}
    without = markdown(plain, aggregate(nominal_rows), [], "cmd", None, "d")
    with_splits = markdown(cfg, aggregate(rows), [], "cmd", None, "d", None, True, tables)
    sections = _sections(with_splits)
    assert "## Robustness" in sections and "`ref` | reference | 50 | 25 (25)" in with_splits
    del sections["## Robustness"]
    assert "".join(sections.values()) == without
    # and no section without tables
    assert markdown(cfg, aggregate(rows), [], "cmd", None, "d") == without


@pytest.mark.slow  # ~6 s: a benchmark of 3 policies x 2 settings end to end
def test_bench_writes_the_robustness_table(tmp_path):
    split = _split(
        tmp_path,
        "backends: {reduced: {seeds: 1}}\nscenario_overrides: {sensor.noise_std_n: 0.03}\n",
        "noisy",
    )
    config = tmp_path / "b.yaml"
    config.write_text(
        "scenarios: [random_tissue]\nbackends: {reduced: {seeds: 1}}\n"
        "policies: [fixed, adaptive_rls, clairvoyant]\n"
        f"scenario_overrides: {{task.duration_s: 2.0}}\nrobustness: [{split}]\n"
    )
    out = tmp_path / "lb"
    args = ["--config", str(config), "--out", str(out), "--figures", "", "--markdown", ""]
    assert bench_main([*args, "--jobs", "1", "--no-progress"]) == 0
    result = json.loads((out / "summary.json").read_text())
    assert result["config"]["robustness"] == [split]
    table = result["robustness"]["reduced"]
    assert table["splits"] == ["noisy"] and table["seeds"] == [1_000_000]
    by = {e["policy"]: e for e in table["entries"]}
    assert by["clairvoyant"]["splits"]["noisy"]["score"] == pytest.approx(100.0)
    md = Path(out / "LEADERBOARD.md").read_text()
    assert "## Robustness" in md and "| `adaptive_rls` | reference |" in md
    rows = (out / "episodes.csv").read_text()
    assert "random_tissue@noisy" in rows
