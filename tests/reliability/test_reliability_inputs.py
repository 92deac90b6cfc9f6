"""Reliability of the library's inputs (issue 14): typed config validation with dotted paths,
hostile YAML, estimators that recover from bad samples, raw envs used out of order."""

import dataclasses
import re

import gymnasium as gym
import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from baselines.estimators import (
    BatchLeastSquares,
    KalmanRandomWalk,
    RLSAdaptiveForgetting,
    RLSExponentialForgetting,
    estimate_record,
)
from softcontact_env.config import ScenarioConfig, load_scenario, load_yaml, to_dict

PATCH = {"shape": "rectangle", "center_m": [0.02, 0.0], "size_m": [0.01, 0.01]}


# -- 6: overrides -----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("overrides", "check"),
    [
        ({"sensor.noise_std_n": np.float32(0.25)}, lambda c: c.sensor.noise_std_n == 0.25),
        ({"task.decision_ticks": np.int64(10)}, lambda c: c.task.decision_ticks == 10),
        ({"tissue": {"poisson_ratio": 0.45}}, lambda c: c.tissue.poisson_ratio == 0.45),
        (
            {"tissue.patches": [{**PATCH, "youngs_modulus_pa": 1e5}]},
            lambda c: c.tissue.patches[0].youngs_modulus_pa == 1e5,
        ),
        (
            {"tissue": {"patches": [{**PATCH, "youngs_modulus_pa": 2e5}]}, "task.duration_s": 2},
            lambda c: len(c.tissue.patches) == 1 and c.task.duration_s == 2.0,
        ),
    ],
)
def test_numpy_scalars_and_nested_overrides_are_supported(overrides, check):
    cfg = load_scenario("cardiac", **overrides)
    assert check(cfg)
    assert isinstance(cfg.task.decision_ticks, int)
    # every other value is left as it was
    base = to_dict(load_scenario("cardiac"))
    assert to_dict(cfg)["probe"] == base["probe"]


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"sensor.noise_std_n": True}, "sensor.noise_std_n=True: must be a number"),
        ({"task.decision_ticks": np.float32(2.5)}, "task.decision_ticks"),
        ({"task.duration_s.x": 5}, "'task.duration_s.x': task.duration_s holds a value"),
        ({"tissue": {"no_such": 1}}, "'tissue.no_such'"),
        ({"tissue": 5}, "tissue=5: must be a mapping"),
        ({"tissue.patches": [{"youngs_modulus_pa": 1e5}]}, r"tissue\.patches\[0\]\.shape"),
        (
            {
                "tissue.patches": [
                    {k: v for k, v in PATCH.items() if k != "size_m"} | {"youngs_modulus_pa": 1e5}
                ]
            },
            r"tissue\.patches\[0\]\.size_m: missing",
        ),
        ({"tissue.background_youngs_modulus_pa": 1e300}, "background_youngs_modulus_pa=1e\\+300"),
        ({"tissue.patches": [{**PATCH, "youngs_modulus_pa": 5e9}]}, r"patches\[0\]\.youngs_mod"),
        ({"motion.amplitude_m": 1.0}, "motion.amplitude_m=1.0: must be <= 0.05"),
        ({"probe.amplitude_m": 0.1}, "probe.amplitude_m"),
        ({"tissue": {3: 1}}, "override key 3"),
    ],
)
def test_bad_overrides_raise_value_error_naming_the_dotted_path(overrides, match):
    with pytest.raises(ValueError, match=match):
        load_scenario("cardiac", **overrides)


def test_booleans_are_not_numbers_in_direct_construction_either():
    from softcontact_env.config import SensorConfig

    with pytest.raises(ValueError, match="sensor.noise_std_n=True"):
        ScenarioConfig(sensor=SensorConfig(noise_std_n=True))


# -- 6: YAML files ----------------------------------------------------------------------------
def test_duplicate_yaml_keys_are_refused_with_the_line():
    with pytest.raises(ValueError, match="line 3: duplicate key 'b'"):
        load_yaml("a: 1\nb: {c: 1}\nb: 2\n")
    with pytest.raises(ValueError, match="duplicate key 'c'"):
        load_yaml("a: {c: 1, c: 2}\n")


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"\x00\x01\x02binary", "binary file"),
        (b"name: caf\xe9\n", "not UTF-8 text"),
        (b"task: {duration_s: 1.0}\ntask: {duration_s: 2.0}\n", "duplicate key 'task'"),
        (b"- a\n- b\n", "must hold a mapping"),
        (b"task: [1\n", "scenario="),
    ],
)
def test_scenario_files_that_are_not_yaml_mappings_raise_value_error(tmp_path, content, match):
    path = tmp_path / "s.yaml"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=match):
        load_scenario(str(path))


# -- one property test over nested overrides and YAML documents -------------------------------
SECTIONS = {
    f.name: [g.name for g in dataclasses.fields(type(getattr(ScenarioConfig(), f.name)))]
    for f in dataclasses.fields(ScenarioConfig)
    if dataclasses.is_dataclass(getattr(ScenarioConfig(), f.name))
}
KEYS = (
    [f"{s}.{k}" for s, ks in SECTIONS.items() for k in ks]
    + list(SECTIONS)
    + ["random_tissue", "random_tissue.patch_ratio_max", "name", "no_such", "task.dt_s.x"]
    + ["tissue.patches", "tissue.no_such"]
)
scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**12), 10**12),
    st.booleans(),
    st.none(),
    st.text(max_size=4),
    st.floats(width=32).map(np.float32),
    st.integers(-100, 100).map(np.int64),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3),
        st.dictionaries(
            st.one_of(
                st.sampled_from(
                    ["shape", "size_m", "center_m", "youngs_modulus_pa", "depth_m", "kind"]
                ),
                st.text(max_size=3),
                st.integers(0, 3),
            ),
            inner,
            max_size=3,
        ),
    ),
    max_leaves=6,
)
# mostly numbers (hypothesis favours extremes: 5e-324, 1e308, nan, -0.0), then anything
EXTREMES = [0.0, -1.0, 5e-324, 1e-300, 1e-9, 1e9, 1e300, 1.7e308, float("inf"), float("nan")]
EXTREMES += [2**63, 10**12, -(2**63), True, np.float32(1e-30), np.int64(2**40)]
leaf_values = st.one_of(
    st.sampled_from(EXTREMES),
    st.sampled_from(EXTREMES),
    st.floats(),
    st.integers(-(10**20), 10**20),
    values,
)
overrides = st.dictionaries(st.sampled_from(KEYS), leaf_values, min_size=1, max_size=2)


def _names_a_field(message: str, keys) -> bool:
    fields = set(KEYS) | {k.split(".")[-1] for k in KEYS} | {"scenario", "YAML"}
    fields |= {str(k) for k in keys}
    return any(re.search(rf"\b{re.escape(f)}\b", message) for f in fields if f)


@pytest.mark.slow  # ~17 s: hypothesis over documents (make test-all)
@settings(max_examples=600, deadline=None, derandomize=True)
@given(ov=overrides, as_yaml=st.booleans())
def test_any_overrides_or_yaml_document_loads_or_raises_value_error_naming_a_field(
    tmp_path_factory, ov, as_yaml
):
    try:
        if as_yaml:
            # the same content as a scenario file (numpy scalars as plain numbers)
            data = to_dict(load_scenario("cardiac"))
            for key, value in _plain(ov).items():
                _put(data, key.split("."), value)
            path = tmp_path_factory.mktemp("y") / "s.yaml"
            path.write_text(yaml.safe_dump(data))
            cfg = load_scenario(str(path))
        else:
            cfg = load_scenario("cardiac", **ov)
    except ValueError as exc:
        assert _names_a_field(str(exc), ov), str(exc)
    else:
        assert isinstance(cfg, ScenarioConfig)


def _put(data, parts, value):
    for part in parts[:-1]:
        if not isinstance(data.get(part), dict):
            data[part] = {}
        data = data[part]
    data[parts[-1]] = value


def _plain(v):
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    text=st.one_of(st.text(max_size=60), st.binary(max_size=60).map(lambda b: b.decode("latin-1")))
)
def test_any_yaml_text_loads_or_raises_value_error(text):
    try:
        load_yaml(text)
    except ValueError as exc:
        assert str(exc).startswith("YAML")


# -- 7: estimators that recover ---------------------------------------------------------------
def _probe(n=4000, dt=1e-3, k=2000.0):
    t = np.arange(n) * dt
    d = 5e-5 * np.sin(2 * np.pi * 20 * t)
    return d, k * d + 0.004 * np.gradient(d, dt)


@pytest.mark.parametrize(
    "cls", [RLSAdaptiveForgetting, RLSExponentialForgetting, KalmanRandomWalk, BatchLeastSquares]
)
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_sample_is_skipped_and_counted(cls, bad):
    d, f = _probe()
    est = cls(1e-3)
    for i in range(d.size):
        est.update(bad if i == 2000 else d[i], f[i])
    assert np.isfinite(est.stiffness) and est.stiffness == pytest.approx(2000.0, rel=1e-3)
    assert int(est.n_skipped) == 1


def test_a_skipped_sample_in_a_batch_leaves_the_other_estimators_untouched():
    d, f = _probe(1000)
    est = RLSAdaptiveForgetting(1e-3, batch_shape=(3,))
    ref = RLSAdaptiveForgetting(1e-3, batch_shape=(3,))
    for i in range(d.size):
        x = np.full(3, d[i])
        if i == 500:
            x[1] = np.nan
        est.update(x, np.full(3, f[i]))
        ref.update(np.full(3, d[i]), np.full(3, f[i]))
    assert list(est.n_skipped) == [0, 1, 0]
    assert np.array_equal(est.stiffness[[0, 2]], ref.stiffness[[0, 2]])
    assert est.stiffness[1] == pytest.approx(2000.0, rel=1e-3)


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan"), float("inf"), "1e-3", True])
def test_estimate_record_validates_dt_naming_it(dt):
    d, f = _probe(300)
    with pytest.raises(ValueError, match=r"^dt="):
        estimate_record(d, f, dt)


@pytest.mark.parametrize(
    ("d", "f", "match"),
    [
        ([], [], "at least 2 samples"),
        ([0.0], [0.0], "at least 2 samples"),
        (np.zeros(10), np.zeros(9), "must be equal 1-D shapes"),
        (np.zeros((2, 5)), np.zeros((2, 5)), "must be equal 1-D shapes"),
        (["a", "b"], [1.0, 2.0], "arrays of numbers"),
    ],
)
def test_estimate_record_refuses_empty_and_mismatched_records(d, f, match):
    with pytest.raises(ValueError, match=match):
        estimate_record(d, f, 1e-3)


# -- 8: raw envs ------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["reduced", "pybullet"])
def test_raw_env_step_before_reset_raises_like_gym_make(backend):
    from softcontact_env import ENV_IDS
    from softcontact_env.envs import SoftContactEnv

    made = gym.make(ENV_IDS[0], backend=backend)
    with pytest.raises(gym.error.ResetNeeded) as through_make:
        made.step(made.action_space.sample())
    made.close()
    raw = SoftContactEnv("static_cubes", backend=backend)
    with pytest.raises(gym.error.ResetNeeded) as direct:
        raw.step(np.zeros(3, dtype=np.float32))
    assert str(direct.value) == str(through_make.value)
    raw.reset(seed=0)
    raw.step(np.zeros(3, dtype=np.float32))  # fine once reset
    raw.close()


def test_batched_vec_env_refuses_actions_of_another_shape():
    from agents.vec_env import BatchedVecEnv

    venv = BatchedVecEnv("static_cubes", num_envs=4, overrides={"task.duration_s": 0.2})
    venv.reset()
    good = np.zeros((4, 3), dtype=np.float32)
    venv.step(good)
    for bad in (np.zeros((3, 4)), good.reshape(-1), np.zeros((4, 4))):
        with pytest.raises(ValueError, match=r"actions.shape=.*\(num_envs, dim\) = \(4, 3\)"):
            venv.step(bad)


@pytest.mark.slow  # ~19 s: every field x every extreme value (make test-all)
def test_every_field_with_every_extreme_value_loads_or_raises_value_error_naming_it():
    # exhaustive boundary values on every leaf of every section (the property test above
    # samples structure; this sweep is complete on values)
    leaves = [k for k in KEYS if "." in k and k.split(".")[0] in SECTIONS]
    problems = []
    for key in leaves + ["random_tissue.num_patches", "random_tissue.youngs_modulus_range_pa"]:
        for value in EXTREMES + [[v, v] for v in EXTREMES[:10]]:
            scenario = "random_tissue" if key.startswith("random_tissue") else "cardiac"
            try:
                load_scenario(scenario, **{key: value})
            except ValueError as exc:
                if not re.search(r"[a-z_]+(\[\d\])?\.[a-z_]+", str(exc)):
                    problems.append(f"{key}={value!r}: names no dotted field: {exc}")
            except Exception as exc:  # noqa: BLE001 - the point of the test
                problems.append(f"{key}={value!r}: {type(exc).__name__}: {exc}")
    assert not problems, "\n".join(problems[:20])


def test_override_keys_that_are_not_strings_are_a_value_error_naming_them():
    from softcontact_env.envs import SoftContactEnv

    with pytest.raises(ValueError, match="key 1 must be a dotted string"):
        SoftContactEnv("static_cubes", backend="reduced", overrides={1: 2})
