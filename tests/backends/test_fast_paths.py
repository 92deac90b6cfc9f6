"""The single-environment fast paths give exactly what the batched, tick-by-tick loop gives.

``ReducedBackend._step_compiled`` (N = 1, the default: the whole step in one numba kernel)
and ``Backend._step_one`` (N = 1: the robot and the contact in plain floats, sensor, low-pass
and admittance law once per step) must reproduce the batched loop bit for bit: rollouts are
compared with ``==``, not a tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

from softcontact_env.envs import SoftContactEnv, SoftContactVectorEnv
from softcontact_env.physics.filters import StreamingFIR, lowpass_taps
from softcontact_env.physics.tissue import _numpy_sum

SCENARIOS = ["static_cubes", "pulsating_membrane", "cardiac", "random_tissue"]


def _actions(mode: str, rng: np.random.Generator, k: int, episode: int) -> np.ndarray:
    """Step ``k`` of an episode: random gains until contact and along the slide; with
    feed-forward, then lifting off (even episodes: contact lost) or pushing in (odd ones:
    overforce)."""
    dim = 4 if mode == "gains_ff" else 3
    a = rng.uniform(-1.0, 1.0, dim) * 0.5
    if dim == 4 and episode % 2 == 0 and k >= 60:
        a[3] = 1.0  # away from the tissue
    elif dim == 4 and k >= 40:
        a[:] = (1.0, 1.0, 1.0, -1.0)  # into it, with the stiffest estimate and high gains
    return a


def _rollout(scenario: str, mode: str, seed: int, path: str, steps: int, **kw):
    """A rollout on ``step_path=path``: "auto", "compiled", "float", "reference"."""
    env = SoftContactEnv(scenario, backend="reduced", action_mode=mode, step_path=path, **kw)
    # numba is a dependency: the compiled step is the default at N = 1
    assert env.sim.step_path == ("compiled" if path == "auto" else path)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [("reset", obs)]
    k = episode = 0
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(_actions(mode, rng, k, episode))
        out.append((obs, r, term, trunc, info))
        k += 1
        if term or trunc:
            obs, _ = env.reset()
            out.append(("reset", obs))
            k, episode = 0, episode + 1
    return out


def _assert_identical(fast, slow):
    assert len(fast) == len(slow)
    for a, b in zip(fast, slow, strict=True):
        if isinstance(a[0], str) or isinstance(b[0], str):
            assert a[0] == b[0] == "reset"
            assert a[1].dtype == b[1].dtype and np.array_equal(a[1], b[1])
            continue
        (oa, ra, ta, ua, ia), (ob, rb, tb, ub, ib) = a, b
        assert oa.dtype == ob.dtype and np.array_equal(oa, ob)
        assert (ra, ta, ua) == (rb, tb, ub)
        assert ia.keys() == ib.keys()
        for key in ia:
            assert type(ia[key]) is type(ib[key]), key
            assert np.array_equal(ia[key], ib[key]), key


@pytest.mark.parametrize("mode", ["gains", "gains_ff"])
@pytest.mark.parametrize(
    # random_tissue's three seeds (3-4 s a mode) run in the slow tier
    "scenario",
    [s if s != "random_tissue" else pytest.param(s, marks=pytest.mark.slow) for s in SCENARIOS],
)
def test_single_reduced_env_fast_path_equals_the_batched_loop_bit_for_bit(scenario, mode):
    seeds = [0, 7, 1_000_003] if scenario == "random_tissue" else [0]
    ends = set()
    for seed in seeds:
        slow = _rollout(scenario, mode, seed, "reference", 300, duration_s=2.4)
        for path in ("compiled", "float"):
            fast = _rollout(scenario, mode, seed, path, 300, duration_s=2.4)
            _assert_identical(fast, slow)
        for row in fast:
            if not isinstance(row[0], str):
                info = row[4]
                if info["unsafe_overforce"]:
                    ends.add("overforce")
                if info["unsafe_contact_loss"]:
                    ends.add("contact_loss")
                if row[3]:
                    ends.add("truncated")
                if info["in_contact"]:
                    ends.add("contact")
    # the rollouts went through contact and ended episodes in the ways the schedule aims at
    if mode == "gains_ff":
        assert {"contact", "overforce"} <= ends
        if scenario in ("static_cubes", "pulsating_membrane"):
            assert "contact_loss" in ends
    else:
        assert {"contact", "truncated"} <= ends


def test_beat_to_beat_motion_and_sensing_channels_are_the_same_on_every_path():
    # the warped phases are evaluated per step on the batched loop and for 100 steps at
    # once on the N = 1 paths; the channels are read after the step on all of them
    kw = {
        "duration_s": 1.2,
        "overrides": {"sensor.imaging": {}, "sensor.ecg": {}, "motion.rate_jitter": 0.1},
    }
    slow = _rollout("arrhythmic_heart", "gains_ff", 3, "reference", 150, **kw)
    for path in ("compiled", "float"):
        _assert_identical(_rollout("arrhythmic_heart", "gains_ff", 3, path, 150, **kw), slow)


@pytest.mark.parametrize("ticks", [7, 50])
def test_fast_path_equals_the_batched_loop_for_other_step_lengths(ticks):
    # 7 ticks: low-pass windows that are no multiple of 8; 50: the step as long as the latency
    slow = _rollout(
        "cardiac", "gains_ff", 1, "reference", 150, duration_s=1.5, decision_ticks=ticks
    )
    for path in ("compiled", "float"):
        fast = _rollout("cardiac", "gains_ff", 1, path, 150, duration_s=1.5, decision_ticks=ticks)
        _assert_identical(fast, slow)


def test_a_step_longer_than_the_latency_runs_the_batched_loop():
    sim = SoftContactEnv("static_cubes", backend="reduced", decision_ticks=60).sim
    assert sim.step_path == "reference"
    assert "latency (50 ticks) is shorter than the step (60 ticks)" in sim.step_path_reason
    with pytest.raises(ValueError, match="step_path='compiled': the command latency"):
        SoftContactEnv("static_cubes", backend="reduced", decision_ticks=60, step_path="compiled")


@pytest.mark.parametrize(
    ("n", "path", "reason"),
    [
        (1, "compiled", "compiled: numba available, N=1"),
        (3, "compiled", "compiled: numba available, N=3 <= ROWS_MAX=256"),
        (257, "reference", "reference: N=257 > ROWS_MAX=256"),
    ],
)
def test_auto_chooses_one_path_and_says_why(n, path, reason):
    sim = SoftContactVectorEnv(num_envs=n, scenario="static_cubes").sim
    assert (sim.step_path, sim.step_path_reason) == (path, reason)


def test_step_path_is_set_through_gym_make_and_checked():
    import gymnasium as gym

    env = gym.make("SoftContact/StaticCubes-v0", backend="reduced", step_path="reference")
    assert env.unwrapped.sim.step_path == "reference"
    assert env.unwrapped.sim.step_path_reason.startswith("reference: requested")
    with pytest.raises(ValueError, match="step_path='fast'"):
        SoftContactEnv("static_cubes", backend="reduced", step_path="fast")
    with pytest.raises(ValueError, match="step_path='float': N=2"):
        SoftContactVectorEnv(num_envs=2, scenario="static_cubes", step_path="float")


@pytest.mark.slow
def test_perf_quick_prints_both_single_env_paths():
    import json
    import subprocess
    import sys

    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "softcontact_env.tools.perf",
            "reduced",
            "--quick",
            "--seconds",
            "0.05",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    rows = {r["name"]: r for r in map(json.loads, proc.stdout.splitlines())}
    names = {
        "reduced_step",
        "reduced_step_float_loop",
        "reduced_step_batched_loop",
        "reduced_float_loop_speedup",
        "reduced_compiled_over_float_loop",
        "reduced_compiled_rows_speedup",
    }
    assert names <= set(rows)
    assert rows["reduced_float_loop_speedup"]["value"] > 0


@pytest.mark.parametrize("path", ["compiled", "reference"])
def test_vector_env_of_one_takes_the_fast_path_and_matches_a_batch(path):
    # sub-environment 0 of a batch of 3 (the compiled rows, or the batched loop) equals a
    # vector env of 1 (the compiled step), so the vector env keeps its batch-equals-singles
    # guarantee
    actions = np.random.default_rng(2).uniform(-0.5, 0.5, (60, 3, 3))
    one = SoftContactVectorEnv(num_envs=1, scenario="cardiac")
    three = SoftContactVectorEnv(num_envs=3, scenario="cardiac", step_path=path)
    assert one.sim.step_path == "compiled" and three.sim.step_path == path
    o1, _ = one.reset(seed=4)
    o3, _ = three.reset(seed=4)
    assert np.array_equal(o1[0], o3[0])
    for a in actions:
        r1 = one.step(a[:1])
        r3 = three.step(a)
        assert np.array_equal(r1[0][0], r3[0][0])
        assert r1[1][0] == r3[1][0]
        assert np.array_equal(r1[4]["force_true_ticks"][0], r3[4]["force_true_ticks"][0])


@pytest.mark.parametrize(("channels", "n", "block"), [(1, 3, 20), (2, 3, 20), (1, 1, 7), (1, 3, 7)])
def test_streaming_fir_run_block_equals_step_bit_for_bit(channels, n, block):
    # also for window counts that are no multiple of 8 (then the padding rows matter)
    taps = lowpass_taps(101, 8.0, 1000.0)
    one, blk = StreamingFIR(taps, n, channels), StreamingFIR(taps, n, channels)
    start = np.arange(1.0, 1.0 + n * channels).reshape(channels, n)
    for f in (one, blk):
        f.reset(start)
    x = 5.0 * np.random.default_rng(0).normal(size=(channels, n, 7 * block)) + 3.0
    ticks = np.stack([one.step(x[:, :, k]) for k in range(x.shape[2])], axis=-1)
    blocks = np.concatenate(
        [blk.run_block(x[:, :, s : s + block]) for s in range(0, x.shape[2], block)], -1
    )
    assert np.array_equal(blocks, ticks)
    nxt = np.ones((channels, n))
    assert np.array_equal(blk.step(nxt), one.step(nxt))


@pytest.mark.parametrize("n", [1, 3, 7, 8, 9, 20, 23, 128, 200])
def test_numpy_sum_in_floats_is_numpys_sum(n):
    rng = np.random.default_rng(n)
    for _ in range(200):
        a = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6, n)
        assert _numpy_sum(a.tolist()) == np.sum(a)


def test_noise_stream_of_one_equals_the_general_streams():
    # the single-stream shortcut of NoiseStream.take gives what the batched code gives the
    # same stream, across refills and with inactive steps
    from softcontact_env.physics.sensor import NoiseStream

    one = NoiseStream([np.random.default_rng(5)], block=50)
    two = NoiseStream([np.random.default_rng(5), np.random.default_rng(6)], block=50)
    for k in range(40):
        on = k % 7 != 3
        got = one.take(20, np.array([on]))
        want = two.take(20, np.array([on, True]))[0]
        assert np.array_equal(got[0], want)


def test_block_fir_of_one_environment_equals_its_row_in_a_batch():
    # BlockFIR's one-environment product (its rows only) sums as the padded 64-row chunks do
    from softcontact_env.physics.filters import BlockFIR, bandpass_taps

    taps = bandpass_taps(201, (8.0, 18.0), 1000.0)
    one, three = BlockFIR(taps, 1, channels=2), BlockFIR(taps, 3, channels=2)
    one.reset(np.array([1.0, 0.0]))
    three.reset(np.array([1.0, 0.0]))
    x = np.random.default_rng(3).normal(size=(2, 3, 20 * 40))
    for s in range(0, x.shape[2], 20):
        got = one.run(x[:, :1, s : s + 20])
        want = three.run(x[:, :, s : s + 20])[:, :1]
        assert np.array_equal(got, want)


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 20, 23, 128])
def test_compiled_pairwise_sum_is_numpys_sum(n):
    from softcontact_env.kernels import pairwise_sum

    rng = np.random.default_rng(n)
    for _ in range(200):
        a = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6, n)
        assert pairwise_sum(a, n) == np.sum(a)


def test_compiled_step_needs_numbas_blas_to_agree_with_numpys(monkeypatch):
    # the kernel's two FIR products go through scipy's BLAS: where it does not sum as numpy's
    # does (checked on the step's shapes), the plain-float step runs instead
    import softcontact_env.backends.paths as backend
    import softcontact_env.kernels as compiled

    assert SoftContactEnv("cardiac", backend="reduced").sim.step_path == "compiled"
    monkeypatch.setattr(backend, "_BLAS_CHECKS", {})
    monkeypatch.setattr(compiled, "blas_agrees", lambda *args: False)
    env = SoftContactEnv("cardiac", backend="reduced")
    assert env.sim.step_path == "float" and "BLAS" in env.sim.step_path_reason
    with pytest.raises(ValueError, match="step_path='compiled': numba's BLAS"):
        SoftContactEnv("cardiac", backend="reduced", step_path="compiled")
    env.reset(seed=0)
    assert np.isfinite(env.step(env.action_space.sample())[1])


def test_a_step_of_more_than_128_ticks_is_not_compiled():
    # numpy's pairwise sums are reproduced up to 128 terms
    kw = {"decision_ticks": 129, "duration_s": 2.58, "overrides": {"robot.total_delay_s": 0.2}}
    env = SoftContactEnv("static_cubes", backend="reduced", **kw)
    assert env.sim.step_path == "float" and "129 ticks" in env.sim.step_path_reason


def _nodules(scenario: str, radius_m: float, depth_m: float, modulus) -> list[dict]:
    """9 overlapping nodules under the path's start, 1 mm apart (overrides' form)."""
    return [
        {
            "center_m": [0.004 + 0.001 * i, 0.001 * (i % 3)],
            "radius_m": radius_m,
            "depth_m": depth_m + 0.0004 * i,
            "youngs_modulus_pa": modulus(i),
            "edge_width_m": 0.003,
        }
        for i in range(9)
    ]


def _binds(scenario: str, nodules: list[dict]) -> bool:
    """Whether E_min <= E_eff <= E_max binds anywhere on the first 20 mm of the path, for
    the tool or the probe at 0.01-20 mm (softcontact_env.physics.tissue_bound)."""
    from softcontact_env.config import NoduleConfig, load_scenario, replace
    from softcontact_env.physics.tissue import Tissue
    from softcontact_env.physics.tissue_bound import effective_moduli

    nods = tuple(
        NoduleConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in n.items()})
        for n in nodules
    )
    tissue = Tissue([replace(load_scenario(scenario).tissue, nodules=nods)])
    d = np.geomspace(1e-5, 0.02, 40)[:, None]
    return any(
        np.any(m["bounded"] != m["unbounded"])
        for x in np.arange(0.0, 0.02, 0.0005)
        for radius in (6e-3, 2e-3)
        for m in [effective_moduli(tissue, float(x), 0.0, d, radius)]
    )


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["cardiac", "static_cubes"])
def test_fast_paths_sum_many_depth_terms_in_numpys_order(scenario):
    # 1 layer + 9 overlapping nodules under the path's start: the batched loop sums the
    # depth terms with numpy's pairwise sum (8 partial sums from 8 terms on), which a plain
    # left-to-right sum does not reproduce (it changes force_true on both scenarios);
    # static_cubes: the flat punch (linear law). Small, deep nodules (radius 3 mm, 4-7.2 mm
    # deep): the bound E_min <= E_eff <= E_max never binds, so the sum's order shows; stiff
    # ones under the Hertz contact, soft and stiff ones under the punch
    modulus = (lambda i: 200e3 + 30e3 * i) if scenario == "cardiac" else (lambda i: 30e3 + 3e3 * i)
    nodules = _nodules(scenario, 0.003, 0.004, modulus)
    assert not _binds(scenario, nodules)
    ov = {"tissue.nodules": nodules}
    slow = _rollout(scenario, "gains", 0, "reference", 300, duration_s=2.4, overrides=ov)
    for path in ("compiled", "float"):
        fast = _rollout(scenario, "gains", 0, path, 300, duration_s=2.4, overrides=ov)
        _assert_identical(fast, slow)
    assert any(row[4]["in_contact"] for row in slow if not isinstance(row[0], str))


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["cardiac", "static_cubes"])
def test_fast_paths_agree_where_overlapping_stiff_nodules_hit_the_bound(scenario):
    # 9 wide (12 mm), shallow (2-5.2 mm), stiff (200-440 kPa) nodules overlapping under the
    # path's start: their compliance steps add up past 1 / E_s, the law alone gives a negative
    # E_eff (the tool never touched static_cubes' punch), the bound E_eff = E_max binds; the
    # three paths agree on it bit for bit and the contact pushes, finite
    nodules = _nodules(scenario, 0.012, 0.002, lambda i: 200e3 + 30e3 * i)
    assert _binds(scenario, nodules)
    ov = {"tissue.nodules": nodules}
    slow = _rollout(scenario, "gains", 0, "reference", 300, duration_s=2.4, overrides=ov)
    for path in ("compiled", "float"):
        fast = _rollout(scenario, "gains", 0, path, 300, duration_s=2.4, overrides=ov)
        _assert_identical(fast, slow)
    force = np.concatenate(
        [row[4]["force_true_ticks"].ravel() for row in slow if not isinstance(row[0], str)]
    )
    assert np.all(np.isfinite(force)) and np.any(force > 0.0)
    assert any(row[4]["in_contact"] for row in slow if not isinstance(row[0], str))
