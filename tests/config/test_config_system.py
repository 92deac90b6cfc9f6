"""One config system: scenarios, benchmark settings and training hyperparameters go through
the same strict typed loader (softcontact_env.config.from_dict): unknown keys and bad types
raise ValueError naming the dotted field and the value, ``1e-3`` is a float everywhere, and
``--set key=value`` on softcontact-train and softcontact-bench is a YAML value typed by its
field."""

import copy
import dataclasses
import json
from importlib import resources
from pathlib import Path

import pytest
import yaml

from agents.train import NON_AGENT_BLOCKS, _parse_set, load_hyperparams
from agents.train import main as train_main
from leaderboard.cli import main as bench_main
from leaderboard.cli import parallel_map
from leaderboard.suite import AgentsConfig, BackendRuns, BenchmarkConfig, load_benchmark
from softcontact_env.config import ScenarioConfig, from_dict, load_scenario, parse_set, to_dict

BASE = "scenarios: [static_cubes]\nbackends: {reduced: {seeds: 1}}\npolicies: [fixed]\n"
TRAINING = Path(str(resources.files("softcontact_env.configs") / "training" / "agents.yaml"))
BENCHMARKS = Path(str(resources.files("softcontact_env.configs") / "benchmark"))


def _bench(tmp_path, text: str, name: str = "b.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _hyperparams(tmp_path, block: str) -> Path:
    """The shipped hyperparameter file with ``block`` (YAML text) appended to ``sac``."""
    text = TRAINING.read_text().replace("\nsac:\n", f"\nsac:\n{block}\n", 1)
    path = tmp_path / "hp.yaml"
    path.write_text(text)
    return path


# -- unknown keys, by their dotted name -------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("nope: 1\n", "unknown key 'nope' for BenchmarkConfig"),
        ("agents: {algoz: [ppo]}\n", "unknown key 'agents.algoz' for AgentsConfig"),
        ("backends: {reduced: {seedz: 1}}\n", "unknown key 'backends.reduced.seedz'"),
        ("backends: {mujoco: {seeds: 1}}\n", "backends.mujoco: unknown backend"),
    ],
)
def test_unknown_benchmark_keys_are_named(tmp_path, text, match):
    keys = {line.split(":")[0] for line in text.splitlines()}
    kept = "".join(ln + "\n" for ln in BASE.splitlines() if ln.split(":")[0] not in keys)
    with pytest.raises(ValueError, match=match):
        load_benchmark(str(_bench(tmp_path, kept + text)))


def test_unknown_hyperparameter_keys_are_named(tmp_path):
    with pytest.raises(ValueError, match="unknown key 'sac.gradient_stepz' for HyperparamBlock"):
        load_hyperparams("sac", _hyperparams(tmp_path, "  gradient_stepz: 4"))
    with pytest.raises(ValueError, match="unknown key 'sac.normalize.clip' for NormalizeArgs"):
        load_hyperparams("sac", _hyperparams(tmp_path, "  normalize: {clip: 1.0}"))
    with pytest.raises(ValueError, match="unknown key 'no_such_key' for HyperparamBlock"):
        load_hyperparams("sac", overrides={"no_such_key": 1})


# -- bad types, by their dotted name and value ------------------------------------------------
@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("agents: {algos: [ppo], seeds: [0, x]}\n", "agents.seeds[1]='x': must be an integer"),
        ("agents: {algos: [ppo], seeds: [0.5]}\n", "agents.seeds[0]=0.5: must be an integer"),
        ("agents: {hyperparams: 3}\n", "agents.hyperparams=3: must be a string"),
        ("backends: {reduced: {seeds: 1.5}}\n", "backends.reduced.seeds=1.5: must be an integer"),
        ("settle_s: [1]\n", "settle_s=[1]: must be a number"),
        ("stress: 5\n", "stress=5: must be a string"),
    ],
)
def test_bad_benchmark_types_are_named(tmp_path, text, match):
    keys = {line.split(":")[0] for line in text.splitlines()}
    kept = "".join(ln + "\n" for ln in BASE.splitlines() if ln.split(":")[0] not in keys)
    with pytest.raises(ValueError) as err:
        load_benchmark(str(_bench(tmp_path, kept + text)))
    assert match in str(err.value)


@pytest.mark.parametrize(
    ("block", "match"),
    [
        ("  learning_rate: fast", "sac.learning_rate='fast': must be a number"),
        ("  n_steps: 256.5", "sac.n_steps=256.5: must be an integer"),
        ("  normalize: {norm_obs: 1}", "sac.normalize.norm_obs=1: must be a bool"),
        ("  policy_kwargs: [64, 64]", "sac.policy_kwargs=[64, 64]: must be a mapping"),
        (
            "  domain_randomization: {sensor.bias_n: {offset: [a, 1]}}",
            "sac.domain_randomization.sensor.bias_n.offset[0]='a': must be a number",
        ),
    ],
)
def test_bad_hyperparameter_types_are_named(tmp_path, block, match):
    with pytest.raises(ValueError) as err:
        load_hyperparams("sac", _hyperparams(tmp_path, block))
    assert match in str(err.value)


def test_agents_overrides_of_a_benchmark_are_checked_when_it_loads(tmp_path):
    text = BASE + "agents: {algos: [ppo], seeds: [0], overrides: {learning_rate: fast}}\n"
    with pytest.raises(ValueError, match="agents \\(ppo\\): learning_rate='fast'"):
        load_benchmark(str(_bench(tmp_path, text)))


# -- 1e-3 is a float everywhere ---------------------------------------------------------------
def test_exponent_without_a_dot_is_a_float_in_every_file(tmp_path):
    hp = load_hyperparams("sac", _hyperparams(tmp_path, "  learning_rate: 1e-3\n  ent_coef: 5E-3"))
    assert hp["learning_rate"] == 1e-3 and isinstance(hp["learning_rate"], float)
    assert hp["ent_coef"] == 5e-3 and isinstance(hp["ent_coef"], float)
    cfg = load_benchmark(str(_bench(tmp_path, BASE + "settle_s: 5e-1\n")))
    assert cfg.settle_s == 0.5 and isinstance(cfg.settle_s, float)
    text = BASE + "scenario_overrides: {sensor.noise_std_n: 2e-2}\n"
    cfg = load_benchmark(str(_bench(tmp_path, text)))
    assert cfg.scenario_overrides == {"sensor.noise_std_n": 0.02}


def test_a_float_field_takes_the_string_pyyaml_makes_of_1e_3():
    # PyYAML (YAML 1.1) reads `1e-3` as the string '1e-3': a float field converts it
    assert yaml.safe_load("x: 1e-3")["x"] == "1e-3"
    data = {"sensor": {"noise_std_n": "1e-3"}, "description": "1e-3"}
    cfg = from_dict(ScenarioConfig, data)
    assert cfg.sensor.noise_std_n == 1e-3 and isinstance(cfg.sensor.noise_std_n, float)
    assert cfg.description == "1e-3"  # a string field keeps it
    hp = load_hyperparams("sac", overrides={"learning_rate": "1e-3", "ent_coef": "2e-2"})
    assert hp["learning_rate"] == 1e-3 and hp["ent_coef"] == 0.02
    assert load_hyperparams("sac", overrides={"ent_coef": "auto_0.1"})["ent_coef"] == "auto_0.1"
    cfg = BenchmarkConfig(["static_cubes"], {"reduced": {"seeds": 1}}, ["fixed"], settle_s="2e-1")
    assert cfg.settle_s == 0.2
    with pytest.raises(ValueError, match="settle_s='1e-3x': must be a number"):
        BenchmarkConfig(["static_cubes"], {"reduced": {"seeds": 1}}, ["fixed"], settle_s="1e-3x")


def test_numbers_inside_free_form_mappings_are_numbers():
    sets = _parse_set(["policy_kwargs={net_arch: [32, 32], optimizer_kwargs: {eps: 1e-5}}"])
    hp = load_hyperparams("sac", overrides=sets)
    assert hp["policy_kwargs"]["optimizer_kwargs"]["eps"] == 1e-5
    assert isinstance(hp["policy_kwargs"]["optimizer_kwargs"]["eps"], float)
    assert hp["policy_kwargs"]["net_arch"] == [32, 32]


# -- --set, typed by the field ----------------------------------------------------------------
def test_train_set_values_are_typed_and_dotted():
    hp = load_hyperparams(
        "sac",
        overrides=parse_set(["learning_rate=1e-3", "gamma=1", "normalize.clip_obs=5"]),
    )
    assert hp["learning_rate"] == 1e-3 and isinstance(hp["learning_rate"], float)
    assert hp["gamma"] == 1.0 and isinstance(hp["gamma"], float)
    # a dotted key changes one entry of its section, the others stay the file's
    assert hp["normalize"]["clip_obs"] == 5.0 and isinstance(hp["normalize"]["clip_obs"], float)
    assert hp["normalize"]["norm_reward"] is load_hyperparams("sac")["normalize"]["norm_reward"]


def test_train_cli_bad_set_is_one_line_naming_the_field(capsys, tmp_path):
    out = tmp_path / "run"
    assert train_main(["--algo", "sac", "--out", str(out), "--set", "batch_size=1e2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["softcontact-train: batch_size=100.0: must be an integer"]
    assert not out.exists()


def test_bench_set_overrides_typed_dotted_settings(tmp_path):
    path = _bench(tmp_path, BASE + "scenario_overrides: {task.duration_s: 2.0}\n")
    sets = parse_set(
        [
            "backends.reduced.seeds=3",
            "settle_s=2e-1",
            "scenario_overrides.task.duration_s=1",
            "agents={algos: [ppo], seeds: [0]}",
            "agents.overrides.learning_rate=1e-3",
        ]
    )
    cfg = load_benchmark(str(path), **sets)
    assert cfg.backends == {"reduced": BackendRuns(seeds=3)}
    assert cfg.settle_s == 0.2 and isinstance(cfg.settle_s, float)
    assert cfg.scenario_overrides == {"task.duration_s": 1}
    assert cfg.agents == AgentsConfig(["ppo"], [0], None, {"learning_rate": 1e-3})
    assert cfg.name == "b"
    with pytest.raises(ValueError, match="backends.reduced.seeds='x': must be an integer"):
        load_benchmark(str(path), **parse_set(["backends.reduced.seeds=x"]))
    with pytest.raises(ValueError, match="unknown key 'agents.budgets' for AgentsConfig"):
        load_benchmark(str(path), **parse_set(["agents.budgets=full"]))


@pytest.mark.parametrize(
    ("item", "match"),
    [
        ("settle_s=abc", "settle_s='abc': must be a number"),
        ("backends.reduced.seeds=0", "backends.reduced.seeds=0: must be an integer >= 1"),
        ("nope=1", "unknown key 'nope' for BenchmarkConfig"),
        ("settle_s", "--set 'settle_s': expected key=value"),
        ("policies=[fixed", "not a YAML value"),
    ],
)
def test_bench_cli_bad_set_is_one_line_naming_the_field(tmp_path, capsys, item, match):
    out = tmp_path / "lb"
    args = ["--config", str(_bench(tmp_path, BASE)), "--out", str(out), "--set", item]
    assert bench_main([*args, "--markdown", "", "--figures", ""]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softcontact-bench:") and match in err[0], err
    assert not out.exists()


def test_bench_cli_runs_with_the_set_settings(tmp_path):
    path = _bench(tmp_path, BASE + "scenario_overrides: {task.duration_s: 2.0}\n")
    out = tmp_path / "lb"
    args = ["--config", str(path), "--out", str(out), "--markdown", "", "--figures", ""]
    sets = ["--set", "scenario_overrides.task.duration_s=5e-1", "--set", "settle_s=1e-1"]
    assert bench_main([*args, "--no-progress", "--jobs", "1", *sets]) == 0
    config = json.loads((out / "summary.json").read_text())["config"]
    assert config["settle_s"] == 0.1
    assert config["scenario_overrides"] == {"task.duration_s": 0.5}
    assert config["backends"] == {"reduced": {"seeds": 1}}
    assert "--set settle_s=1e-1" in json.loads((out / "summary.json").read_text())["command"]


# -- the shipped configs load to what their YAML says -----------------------------------------
@pytest.mark.parametrize("name", ["default", "quick", "full", "stress", "two_pass"])
def test_shipped_benchmarks_load_to_their_yaml_values(name):
    raw = yaml.safe_load((BENCHMARKS / f"{name}.yaml").read_text())  # plain PyYAML
    cfg = to_dict(load_benchmark(name))
    assert cfg.pop("name") == name
    agents = cfg.pop("agents")
    for key, value in raw.pop("agents", {}).items():
        assert agents[key] == value, key
    for key, value in raw.items():
        assert cfg[key] == value, key
        assert type(cfg[key]) is type(value), key
    # what the file leaves out is the dataclass default
    for key in set(cfg) - set(raw):
        assert cfg[key] == _default(BenchmarkConfig, key), key
    for key in set(agents) - set(
        yaml.safe_load((BENCHMARKS / f"{name}.yaml").read_text()).get("agents", {})
    ):
        assert agents[key] == _default(AgentsConfig, key), key


def _default(cls, name):
    (f,) = [f for f in dataclasses.fields(cls) if f.name == name]
    return to_dict(f.default if f.default is not dataclasses.MISSING else f.default_factory())


@pytest.mark.parametrize("budget", ["default", "full"])
def test_shipped_hyperparameters_load_to_their_yaml_values(budget):
    raw = yaml.safe_load(TRAINING.read_text())  # plain PyYAML: every float there has a dot
    factor = raw["budgets"][budget]["timesteps_factor"]
    for agent in (k for k in raw if k not in NON_AGENT_BLOCKS):
        expected = {**copy.deepcopy(raw["default"]), **copy.deepcopy(raw[agent])}
        expected.setdefault("algo", agent)
        for key, value in {"frame_stack": 1, "residual": "none", "residual_scale": 1.0}.items():
            expected.setdefault(key, value)
        expected.setdefault("domain_randomization", {})
        for key in ("total_timesteps", "eval_freq"):
            expected[key] = max(1, int(round(expected[key] * factor)))
        hp = load_hyperparams(agent, budget=budget)
        assert hp == expected, agent
        for key, value in expected.items():
            assert type(hp[key]) is type(value), (agent, key)


def test_shipped_scenarios_still_load():
    from softcontact_env.config import scenario_names

    for name in scenario_names():
        assert load_scenario(name).name == name


# -- library functions leave the caller's process settings alone ------------------------------
def _threads() -> int:
    import torch

    return torch.get_num_threads()


def test_in_process_parallel_map_restores_the_callers_thread_counts():
    import torch
    from threadpoolctl import threadpool_info

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    pools = [p["num_threads"] for p in threadpool_info()]
    try:
        assert parallel_map(_threads, [()], jobs=1, progress=False) == [1]
        assert torch.get_num_threads() == 2
        assert [p["num_threads"] for p in threadpool_info()] == pools
    finally:
        torch.set_num_threads(before)
