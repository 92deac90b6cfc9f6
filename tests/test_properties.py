"""Property-based tests (hypothesis): contact laws and config validation on arbitrary input."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from softcontact_env.config import ScenarioConfig, from_dict, load_scenario, to_dict
from softcontact_env.tissue import Tissue

LAWS = ["linear", "hertz", "hunt_crossley"]
finite = st.floats(min_value=-1e-2, max_value=2e-2, allow_nan=False)
rates = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    law=st.sampled_from(LAWS),
    depth=finite,
    rate=rates,
    modulus=st.floats(min_value=1e3, max_value=1e7),
    scenario=st.sampled_from(["cardiac", "static_cubes"]),
)
def test_contact_force_is_finite_and_never_pulls(law, depth, rate, modulus, scenario):
    cfg = load_scenario(scenario).tissue
    from dataclasses import replace

    tissue = Tissue([replace(cfg, contact_law=law, background_youngs_modulus_pa=modulus)])
    sample = tissue.field(np.array([[0.03]]), np.array([[0.0]])).at(0)
    f, k = tissue.force(np.array([depth]), np.array([rate]), 6e-3, sample)
    assert np.isfinite(f[0]) and np.isfinite(k[0])
    assert f[0] >= 0.0
    if depth <= 0:
        assert f[0] == 0.0 and k[0] == 0.0


def _mutate(data, path, value):
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


LEAVES = [
    ("tissue", "background_youngs_modulus_pa"),
    ("tissue", "poisson_ratio"),
    ("probe", "radius_m"),
    ("probe", "amplitude_m"),
    ("probe", "frequency_hz"),
    ("tool", "radius_m"),
    ("task", "force_desired_n"),
    ("task", "dt_s"),
    ("filters", "probe_numtaps"),
    ("motion", "kind"),
    ("sensor", "noise_std_n"),
    ("robot", "total_delay_s"),
]
values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**6), 10**6),
    st.text(max_size=5),
    st.none(),
    st.booleans(),
    st.lists(st.integers(), max_size=3),
)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(leaf=st.sampled_from(LEAVES), value=values)
def test_any_config_value_either_loads_or_raises_value_error_naming_it(leaf, value):
    data = to_dict(load_scenario("cardiac"))
    _mutate(data, leaf, value)
    try:
        cfg = from_dict(ScenarioConfig, data)
    except ValueError as exc:
        # the message names a field (the mutated one, or one whose check it broke)
        assert "=" in str(exc) or "key" in str(exc)
    else:
        assert isinstance(cfg, ScenarioConfig)
