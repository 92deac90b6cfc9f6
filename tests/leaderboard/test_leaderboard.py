"""The leaderboard: settings, aggregation, ranking, and a quick end-to-end run."""

import csv
import json

import numpy as np
import pytest
from scipy import stats

from leaderboard.cli import aggregate, main, ranking
from leaderboard.suite import BenchmarkConfig, episode_seeds, load_benchmark


def _cfg(**kw):
    base = dict(
        scenarios=["static_cubes"],
        backends={"reduced": {"seeds": 2}},
        policies=["fixed"],
    )
    base.update(kw)
    return BenchmarkConfig(**base)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"scenarios": ["nope"]}, "scenarios"),
        ({"backends": {"mujoco": {"seeds": 1}}}, "backends"),
        ({"backends": {"reduced": {"seeds": 0}}}, "backends.reduced"),
        ({"policies": ["random"]}, "policies"),
        ({"policies": ["no_such_module:Policy"]}, "cannot be imported"),
        ({"policies": ["baselines.policies:NoSuchClass"]}, "cannot be imported"),
        ({"agents": {"algos": ["a2c"]}}, "agents.algos"),
        ({"agents": {"algo": ["sac"]}}, "agents"),
        ({"scenario_overrides": {"task.no_such_key": 1}}, "no_such_key"),
        ({"settle_s": -1.0}, "settle_s"),
    ],
)
def test_bad_settings_raise_naming_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        _cfg(**kw)


def test_shipped_configs_load_and_unknown_keys_raise(tmp_path):
    for name in ("default", "quick"):
        assert load_benchmark(name).tasks(tmp_path)
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "scenarios: [static_cubes]\nbackends: {reduced: {seeds: 1}}\npolicies: []\nx: 1\n"
    )
    with pytest.raises(ValueError, match="unknown key 'x' for BenchmarkConfig"):
        load_benchmark(str(bad))
    with pytest.raises(ValueError, match="shipped"):
        load_benchmark("nope")


def test_procedural_scenarios_are_evaluated_on_their_test_seeds():
    assert episode_seeds("static_cubes", 3) == [0, 1, 2]
    seeds = episode_seeds("random_tissue", 3)
    assert seeds == [1_000_000, 1_000_001, 1_000_002]


def _row(policy, scenario, rmse, unsafe=False, kind="reference", backend="reduced"):
    return {
        "policy": policy,
        "kind": kind,
        "scenario": scenario,
        "backend": backend,
        "seed": 0,
        "rmse_n": rmse,
        "mae_n": rmse,
        "max_overshoot_n": 0.0,
        "time_in_band": 0.5,
        "ripple_n": 0.01,
        "k_hat_error": float("nan"),
        "score": float("nan"),  # a per-episode column since the normalised score
        "return": -1.0,
        "unsafe": unsafe,
    }


def test_aggregate_and_rank():
    rows = [
        _row("a", "s1", 1.0),
        _row("a", "s1", 2.0),
        _row("a", "s2", 0.5),
        # lower RMSE but one unsafe episode: ranked after every safe entry
        _row("b", "s1", 0.1, unsafe=True),
        _row("b", "s2", 0.1),
        # agents: training seeds pooled under the algorithm's name
        _row("sac-seed0", "s1", 0.8, kind="learned"),
        _row("sac-seed1", "s1", 1.2, kind="learned"),
        _row("sac-seed0", "s2", 0.6, kind="learned"),
        _row("oracle", "s1", 0.0, kind="privileged"),
    ]
    summary = aggregate(rows)
    a1 = next(g for g in summary if (g["policy"], g["scenario"]) == ("a", "s1"))
    assert a1["episodes"] == 2 and a1["rmse_n_mean"] == pytest.approx(1.5)
    half = stats.t.ppf(0.975, 1) * np.std([1.0, 2.0], ddof=1) / np.sqrt(2)
    assert a1["rmse_n_ci95"] == pytest.approx(half)
    sac = next(g for g in summary if (g["policy"], g["scenario"]) == ("sac", "s1"))
    assert sac["episodes"] == 2
    rank = ranking(summary, "reduced", ["s1", "s2"])
    assert [e["policy"] for e in rank] == ["sac", "a", "b", "oracle"]
    assert [e.get("rank") for e in rank] == [1, 2, 3, None]
    assert rank[0]["mean_rmse_n"] == pytest.approx((1.0 + 0.6) / 2)


@pytest.mark.slow  # ~55 s: the quick benchmark end to end, twice (make test-all)
def test_quick_benchmark_end_to_end_and_resume(tmp_path, capsys):
    out, agents = tmp_path / "lb", tmp_path / "agents"
    md, figs = tmp_path / "LB.md", tmp_path / "figs"
    args = [
        "--config",
        "quick",
        "--out",
        str(out),
        "--agents-dir",
        str(agents),
        "--markdown",
        str(md),
        "--figures",
        str(figs),
        "--jobs",
        "2",
        "--no-progress",
    ]
    assert main(args) == 0
    cfg = load_benchmark("quick")
    n_entries = len(cfg.policies) + len(cfg.agent_runs)
    n_seeds = sum(b.seeds for b in cfg.backends.values())
    with open(out / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == n_entries * n_seeds * len(cfg.scenarios)
    assert {r["backend"] for r in rows} == {"reduced", "pybullet"}
    assert all(np.isfinite(float(r["rmse_n"])) for r in rows)
    text = md.read_text()
    assert "## Backend `reduced`" in text and "## Backend `pybullet`" in text
    assert "`ppo`" in text and "(figs/rmse.png)" in text
    assert (figs / "rmse.png").stat().st_size > 10_000
    assert (agents / "ppo-seed0" / "model.zip").is_file()
    capsys.readouterr()
    # a second run reuses every episode and the trained agent, and writes the same tables
    assert main(args + ["--resume"]) == 0
    assert f"({len(rows)} reused)" in capsys.readouterr().out
    assert md.read_text() == text  # the command shown leaves out --resume, --jobs, ...


def test_cli_user_error_is_one_line(capsys):
    assert main(["--config", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcontact-bench:")


TINY = (
    "scenarios: [static_cubes]\nbackends: {{reduced: {{seeds: {seeds}}}}}\n"
    "policies: [{policies}]\nscenario_overrides: {{task.duration_s: 1.0}}\nsettle_s: 0.2\n"
)


def _tiny_run(tmp_path, name, *extra, seeds=1, policies="fixed"):
    """Run a one-scenario, one-second benchmark into ``tmp_path/name``; returns its
    episodes.csv rows and the output folder."""
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(TINY.format(seeds=seeds, policies=policies))
    out = tmp_path / name
    args = ["--config", str(cfg), "--out", str(out), "--markdown", "", "--figures", ""]
    assert main([*args, "--no-progress", *extra]) == 0
    with open(out / "episodes.csv", newline="") as f:
        return list(csv.DictReader(f)), out


def test_your_own_policy_class_joins_the_run(tmp_path):
    # any importable class taking the env, with reset/act, is ranked beside the others
    rows, out = _tiny_run(
        tmp_path, "mine", "--jobs", "1", "--policy", "baselines.policies:FixedGains"
    )
    rows = {r["policy"]: r for r in rows}
    assert rows["FixedGains"]["kind"] == "user"
    # the same controller as `fixed`, so the same episode
    assert rows["FixedGains"]["rmse_n"] == rows["fixed"]["rmse_n"]
    assert "`FixedGains` | user" in (out / "LEADERBOARD.md").read_text()


PEEKING = """
from baselines.policies import Oracle


class Peeking(Oracle):
    \"\"\"A user's policy that reads the true stiffness from info, and says so.\"\"\"

    privileged = True
"""


def test_a_privileged_user_policy_is_listed_but_not_ranked(tmp_path, monkeypatch):
    (tmp_path / "peeking_policy.py").write_text(PEEKING)
    monkeypatch.syspath_prepend(str(tmp_path))
    rows, out = _tiny_run(
        tmp_path, "peek", "--jobs", "1", "--policy", "peeking_policy:Peeking", seeds=2
    )
    kinds = {r["policy"]: r["kind"] for r in rows}
    assert kinds == {"fixed": "reference", "Peeking": "privileged"}
    # it tracks better than `fixed`, so ranked it would come first
    rmse = {p: np.mean([float(r["rmse_n"]) for r in rows if r["policy"] == p]) for p in kinds}
    assert rmse["Peeking"] < rmse["fixed"]
    rank = ranking(aggregate(rows), "reduced", ["static_cubes"])
    assert [(e["policy"], e.get("rank")) for e in rank] == [("fixed", 1), ("Peeking", None)]
    table = (out / "LEADERBOARD.md").read_text()
    assert "| 1 | `fixed` | reference |" in table
    assert "| † | `Peeking` | privileged |" in table


@pytest.mark.slow  # ~28 s (starts a local Ray cluster): make test stays under 10 minutes
def test_runs_on_a_local_ray_cluster_like_in_processes(tmp_path):
    ray = pytest.importorskip("ray")
    tables = {}
    for name, how in (("jobs", ["--jobs", "2"]), ("ray", ["--ray", "local"])):
        rows, _ = _tiny_run(tmp_path, name, *how, seeds=2, policies="fixed, adaptive_rls")
        tables[name] = [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]
    ray.shutdown()
    assert tables["ray"] == tables["jobs"]


def test_agents_trained_with_other_hyperparameters_are_stale(tmp_path):
    from agents.train import TrainArgs, hyperparams_digest, load_hyperparams
    from leaderboard.cli import agent_is_stale

    args = TrainArgs("ppo", 0, tmp_path / "ppo-seed0", None, {"total_timesteps": 64})
    assert agent_is_stale(args)  # no run yet
    args.out.mkdir()
    for name in ("model.zip", "vecnormalize.npz", "config.yaml"):
        (args.out / name).touch()
    digest = hyperparams_digest("ppo", 0, load_hyperparams("ppo", None, args.overrides))
    (args.out / "train.json").write_text(json.dumps({"hyperparams_digest": digest}))
    assert not agent_is_stale(args)
    args.overrides["total_timesteps"] = 128  # the YAML or an override changed
    assert agent_is_stale(args)


def test_randomization_lines_pair_each_dr_agent_with_its_plain_twin():
    from leaderboard.report import randomization_lines

    def e(name, iqm, unsafe):
        return {
            "policy": name,
            "unsafe": unsafe,
            "episodes": 12,
            "stress_unsafe": 1,
            "stress_episodes": 3,
            "mean_rmse_n": 1.0,
            "score": {"iqm": iqm, "iqm_low": iqm - 2, "iqm_high": iqm + 2},
        }

    ranks = {
        "reduced": [e("sac", 10, 0), e("sac_dr", 12, 0), e("td3_dr", 5, 0)],
        "pybullet": [e("sac", 4, 2), e("sac_dr", 9, 0)],
    }
    lines = randomization_lines(ranks)
    assert lines[0] == "## Domain randomisation (sim-to-sim)"
    rows = [ln for ln in lines if ln.startswith("| `")]
    # td3_dr has no plain twin on the board: not listed
    assert [r.split("`")[1] for r in rows] == ["sac", "sac_dr"]
    assert "4 [2, 6], unsafe 2/12, stress unsafe 1/3" in rows[0]
    assert "9 [7, 11], unsafe 0/12" in rows[1]
    assert randomization_lines({"reduced": [e("sac", 1, 0)]}) == []


def test_the_stress_setting_is_read_once_per_config(monkeypatch):
    """A run reports under the stress settings it evaluated: the stress benchmark (which
    reads the agents' hyperparameter file too) is read when the config is, not again at the
    report, where an edit of that file during a 56-min run once crashed it."""
    from leaderboard import suite

    cfg = load_benchmark("default")
    labels = cfg.stress_scenarios
    assert labels and all(s.endswith("@stress") for s in labels)

    def read_again(*args, **kwargs):
        raise AssertionError("the stress benchmark was read again")

    monkeypatch.setattr(suite, "load_benchmark", read_again)
    assert cfg.stress_scenarios == labels
    assert cfg.stress_config() is cfg.stress_config()
    cfg.stress = None  # another setting: nothing cached for it
    assert cfg.stress_scenarios == [] and cfg.stress_config() is None
