"""The robustness splits (issue 27): their configs and their episodes."""

import dataclasses

import pytest

from leaderboard.cli import with_cli_entries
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
        assert set(split.backends) == {"reduced", "pybullet"}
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
    seeds = {b: episode_seeds("random_tissue", n) for b, n in (("reduced", 5), ("pybullet", 2))}
    rest = tasks[len(plain) :]
    assert len(rest) == len(SPLITS) * len(entries) * (5 + 2)
    for name in SPLITS:
        mine = [t for t in rest if t.label == f"random_tissue@{name}"]
        assert len(mine) == len(entries) * (5 + 2)
        overrides = tuple(sorted(load_split(name).scenario_overrides.items()))
        assert all(t.scenario_overrides == overrides for t in mine)
        assert {t.scenario for t in mine} == {"random_tissue"}
        for b in ("reduced", "pybullet"):
            got = {(t.policy, t.seed) for t in mine if t.backend == b}
            assert got == {(p, s) for p in entries for s in seeds[b]}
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
