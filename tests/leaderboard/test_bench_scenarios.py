"""Your own tissue on the leaderboard: scenario YAML paths in a benchmark config, and
``softcontact-bench --scenario FILE --policy NAME`` without a config file."""

import csv
import json

import pytest

from leaderboard.cli import main, run_episode, with_cli_entries
from leaderboard.suite import BenchmarkConfig, EpisodeTask, load_benchmark
from softcontact_env.config import scenario_dir


@pytest.fixture
def my_tissue(tmp_path):
    """A user's scenario file: a copy of static_cubes under another name."""
    path = tmp_path / "my_tissue.yaml"
    path.write_text((scenario_dir() / "static_cubes.yaml").read_text())
    return path


def test_a_yaml_path_is_a_scenario_reported_under_its_stem(my_tissue, tmp_path):
    cfg = BenchmarkConfig(
        scenarios=[str(my_tissue), "static_cubes"],
        backends={"reduced": {"seeds": 2}},
        policies=["fixed"],
    )
    assert cfg.scenario_labels == ["my_tissue", "static_cubes"]
    tasks = cfg.tasks(tmp_path)
    assert {t.reported_scenario for t in tasks} == {"my_tissue", "static_cubes"}
    assert {t.scenario for t in tasks if t.reported_scenario == "my_tissue"} == {str(my_tissue)}
    with pytest.raises(ValueError, match="no such file"):
        BenchmarkConfig(["nowhere.yaml"], {"reduced": {"seeds": 1}}, ["fixed"])
    other = tmp_path / "sub"
    other.mkdir()
    twin = other / "my_tissue.yaml"
    twin.write_text(my_tissue.read_text())
    with pytest.raises(ValueError, match="reported as 'my_tissue'"):
        BenchmarkConfig([str(my_tissue), str(twin)], {"reduced": {"seeds": 1}}, ["fixed"])


def test_a_benchmark_yaml_may_list_scenario_files(my_tissue, tmp_path):
    yaml = tmp_path / "mine.yaml"
    yaml.write_text(
        f"scenarios: [{my_tissue}]\nbackends: {{reduced: {{seeds: 1}}}}\npolicies: [fixed]\n"
    )
    assert load_benchmark(str(yaml)).scenario_labels == ["my_tissue"]


def test_cli_entries_replace_scenarios_and_keep_the_score_anchors(my_tissue):
    quick = load_benchmark("quick")
    cfg = with_cli_entries(quick, [str(my_tissue)], ["adaptive_rls_ff"], ["reduced"])
    assert cfg.scenarios == [str(my_tissue)] and cfg.agents.algos == [] and cfg.stress is None
    assert cfg.policies == ["fixed", "adaptive_rls", "clairvoyant", "adaptive_rls_ff"]
    assert cfg.backends == {"reduced": quick.backends["reduced"]}
    # without --scenario, --policy adds to the config's entries
    assert with_cli_entries(quick, [], ["adaptive_rls_ff"]).policies == [
        *quick.policies,
        "adaptive_rls_ff",
    ]
    with pytest.raises(ValueError, match="--backend"):
        with_cli_entries(load_benchmark(str(_only_reduced(my_tissue))), [], [], ["pybullet"])


def _only_reduced(my_tissue):
    path = my_tissue.with_name("reduced_only.yaml")
    path.write_text(
        "scenarios: [static_cubes]\nbackends: {reduced: {seeds: 1}}\npolicies: [fixed]\n"
    )
    return path


@pytest.mark.slow
def test_bench_ranks_on_a_scenario_file_without_a_config(my_tissue, tmp_path):
    out = tmp_path / "lb"
    argv = ["--config", "quick", "--scenario", str(my_tissue), "--policy", "adaptive_rls_ff"]
    argv += ["--backend", "reduced", "--out", str(out), "--markdown", "", "--figures", ""]
    assert main([*argv, "--jobs", "1", "--no-progress"]) == 0
    with open(out / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["scenario"] for r in rows} == {"my_tissue"}
    assert {r["backend"] for r in rows} == {"reduced"}
    summary = json.loads((out / "summary.json").read_text())
    ranked = {e["policy"] for e in summary["ranking"]["reduced"]}
    assert {"adaptive_rls_ff", "adaptive_rls", "fixed"} <= ranked
    assert "my_tissue" in (out / "LEADERBOARD.md").read_text()
    # the file plays the same episodes as the shipped scenario it copies
    quick = load_benchmark("quick")
    overrides = tuple(sorted(quick.scenario_overrides.items()))
    r = next(r for r in rows if r["policy"] == "adaptive_rls_ff")
    task = EpisodeTask(
        "adaptive_rls_ff", "static_cubes", "reduced", int(r["seed"]), None, overrides,
        quick.settle_s,
    )  # fmt: skip
    assert float(r["rmse_n"]) == run_episode(task)["rmse_n"]
