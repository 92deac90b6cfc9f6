"""Config validation: every bad input raises ValueError naming the field."""

import dataclasses

import pytest

from softcontact_env.config import (
    ScenarioConfig,
    from_dict,
    load_scenario,
    load_yaml,
    scenario_dir,
    scenario_names,
    to_dict,
)


def _base():
    return to_dict(load_scenario("cardiac"))


def _with(path, value):
    data = _base()
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    last = keys[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return data


BAD = [
    ("tool.radius_m", 0.0, "tool.radius_m"),
    ("probe.radius_m", -1e-3, "probe.radius_m"),
    ("probe.radius_m", 0.01, "probe.radius_m"),  # r >= R
    ("tissue.background_youngs_modulus_pa", 0.0, "tissue.background_youngs_modulus_pa"),
    ("tissue.patches.0.youngs_modulus_pa", -5.0, "tissue.patches[0].youngs_modulus_pa"),
    ("tissue.poisson_ratio", 0.0, "tissue.poisson_ratio"),
    ("tissue.poisson_ratio", 0.6, "tissue.poisson_ratio"),
    ("probe.amplitude_m", -1e-5, "probe.amplitude_m"),
    ("motion.cardiac_amplitude_m", -1e-3, "motion.cardiac_amplitude_m"),
    ("probe.frequency_hz", 500.0, "probe.frequency_hz"),  # Nyquist at dt = 1 ms
    ("filters.control_cutoff_hz", 600.0, "filters.control_cutoff_hz"),
    ("tissue.contact_law", "spring", "tissue.contact_law"),
    ("tissue.nodules.0.depth_m", 0.02, "tissue.nodules[0].depth_m"),  # below the layer
    ("task.force_max_n", 4.0, "task.force_max_n"),
    ("sensor.noise_std_n", float("nan"), "sensor.noise_std_n"),
    ("filters.probe_numtaps", 200, "filters.probe_numtaps"),
    ("task.decision_ticks", 2.5, "task.decision_ticks"),
]


@pytest.mark.parametrize("path,value,field", BAD, ids=[b[0] + "=" + repr(b[1]) for b in BAD])
def test_bad_value_names_the_field(path, value, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        from_dict(ScenarioConfig, _with(path, value))


def test_overlapping_layers_rejected():
    data = _base()
    data["tissue"]["layers"] = [
        {"depth_m": 0.010, "youngs_modulus_pa": 2e5},
        {"depth_m": 0.008, "youngs_modulus_pa": 3e5},
    ]
    with pytest.raises(ValueError, match=r"tissue\.layers\[1\]\.depth_m"):
        from_dict(ScenarioConfig, data)


def test_unknown_key_rejected_with_its_path():
    data = _base()
    data["tissue"]["youngs_modulus"] = 1e5
    with pytest.raises(ValueError, match="tissue.youngs_modulus"):
        from_dict(ScenarioConfig, data)
    data = _base()
    data["tissue"]["patches"][0]["colour"] = "red"
    with pytest.raises(ValueError, match="colour"):
        from_dict(ScenarioConfig, data)


def test_nyquist_depends_on_dt():
    data = _base()
    data["task"]["dt_s"] = 0.04  # Nyquist 12.5 Hz: the 20 Hz probe lies above it
    with pytest.raises(ValueError, match="probe.frequency_hz"):
        from_dict(ScenarioConfig, data)


def test_delay_shorter_than_filter_rejected():
    with pytest.raises(ValueError, match="robot.total_delay_s"):
        from_dict(ScenarioConfig, _with("robot.total_delay_s", 0.01))


def test_every_shipped_scenario_loads_and_round_trips():
    names = scenario_names()
    assert {"static_cubes", "pulsating_membrane", "cardiac", "random_tissue"} <= set(names)
    for name in names:
        cfg = load_scenario(name)
        assert cfg.name == name
        again = from_dict(ScenarioConfig, to_dict(cfg))
        assert again == cfg
        assert dataclasses.is_dataclass(cfg)


def test_scenario_by_path_and_unknown_name(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text((scenario_dir() / "static_cubes.yaml").read_text())
    assert load_scenario(str(path)).tissue == load_scenario("static_cubes").tissue
    with pytest.raises(ValueError, match="no_such_scenario"):
        load_scenario("no_such_scenario")


def test_configs_are_frozen():
    cfg = load_scenario("static_cubes")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.task.dt_s = 0.5  # type: ignore[misc]


def test_yaml_exponents_are_floats():
    assert load_yaml("a: 5e3\nb: 1.0e-3") == {"a": 5000.0, "b": 0.001}
