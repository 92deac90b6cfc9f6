"""Property-based tests (hypothesis): contact laws and config validation on arbitrary input."""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from softcontact_env.config import (
    ScenarioConfig,
    from_dict,
    load_scenario,
    to_dict,
)
from softcontact_env.config.schema import MOTION_KINDS
from softcontact_env.physics.tissue import Tissue

LAWS = ["linear", "hertz", "hunt_crossley"]
finite = st.floats(min_value=-1e-2, max_value=2e-2, allow_nan=False)
rates = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False)


@pytest.mark.slow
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


def _number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


# each leaf's documented domain on its own (the dataclass docstrings); a value outside it must
# never load, whatever the other fields hold
LEAVES = {
    ("tissue", "background_youngs_modulus_pa"): lambda v: _number(v) and v > 0,
    ("tissue", "poisson_ratio"): lambda v: _number(v) and 0 < v <= 0.5,
    ("probe", "radius_m"): lambda v: _number(v) and v > 0,
    ("probe", "amplitude_m"): lambda v: _number(v) and v >= 0,
    ("probe", "frequency_hz"): lambda v: _number(v) and v > 0,
    ("tool", "radius_m"): lambda v: _number(v) and v > 0,
    ("task", "force_desired_n"): lambda v: _number(v) and v > 0,
    ("task", "dt_s"): lambda v: _number(v) and v > 0,
    ("filters", "probe_numtaps"): lambda v: (
        isinstance(v, int) and not isinstance(v, bool) and v >= 3 and v % 2 == 1
    ),
    ("motion", "kind"): lambda v: v in MOTION_KINDS,
    ("sensor", "noise_std_n"): lambda v: _number(v) and v >= 0,
    ("robot", "total_delay_s"): lambda v: _number(v) and v >= 0,
}
# A valid value of one field can break a cross-field rule that the loader reports under the
# other field of the rule (the one whose check runs); those pairs, each with its rule:
DEPENDENT = {
    # force_max_n must exceed force_desired_n (task.force_max_n's check)
    "task.force_desired_n": ("task.force_max_n",),
    # the probe is narrower than the tool, r < R (probe.radius_m's check)
    "tool.radius_m": ("probe.radius_m",),
    # a large dt: the episode must cover one decision of decision_ticks x dt; every frequency
    # below the Nyquist 1/(2 dt); the command latency total_delay / dt - (numtaps - 1) / 2 >= 0
    "task.dt_s": (
        "task.duration_s",
        "probe.frequency_hz",
        "filters.probe_band_hz[1]",
        "filters.control_cutoff_hz",
        "motion.frequency_hz",
        "robot.total_delay_s",
    ),
}
values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=1e-6, max_value=1.0),
    st.integers(-(10**6), 10**6),
    st.text(max_size=5),
    st.sampled_from(MOTION_KINDS),
    st.none(),
    st.booleans(),
    st.lists(st.integers(), max_size=3),
)


def _names(message, dotted):
    """The message is about ``dotted``: ``dotted=<value>: ...`` or ``dotted[i]=...``."""
    return message.startswith((f"{dotted}=", f"{dotted}["))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(leaf=st.sampled_from(sorted(LEAVES)), value=values)
@example(leaf=("task", "dt_s"), value=2.225073858507e-311)  # total_delay / dt overflowed
def test_any_config_value_either_loads_or_raises_value_error_naming_it(leaf, value):
    data = to_dict(load_scenario("cardiac"))
    _mutate(data, leaf, value)
    dotted = ".".join(leaf)
    try:
        cfg = from_dict(ScenarioConfig, data)
    except ValueError as exc:
        message = str(exc)
        if not _names(message, dotted):
            # only a valid value may be reported under the other field of a cross-field rule
            partners = DEPENDENT.get(dotted, ())
            assert LEAVES[leaf](value) and any(_names(message, p) for p in partners), message
    else:
        # loaded: the value is kept as given and lies in the field's documented domain
        loaded = getattr(getattr(cfg, leaf[0]), leaf[1])
        assert loaded == value and type(loaded) is not bool
        assert LEAVES[leaf](loaded), (dotted, value)
