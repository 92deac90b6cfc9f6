"""The stiffness map (baselines.mapping): a known step field recovered from noiseless
samples, its 95 % band's coverage on noisy ones, the sample placement, the metrics and the
checks of the input."""

import numpy as np
import pytest

from baselines.mapping import (
    StiffnessMap,
    calibration,
    edge_position_error_mm,
    median_relative_error,
    path_coordinate,
    place_samples,
    restart_edges,
    window_average,
)
from baselines.studies.map_study import true_edges_m
from softcontact_env.config import load_scenario
from softcontact_env.physics.tissue import smoothstep

#: a static_cubes-like field along the path: edges (m) and levels (N/m)
EDGES = np.array([0.015, 0.035, 0.055])
LEVELS = np.array([800.0, 1600.0, 3200.0, 1200.0])
LENGTH = 0.07
#: the tolerance stated for noiseless samples: levels within 0.5 %, edges within 0.05 mm
#: of the truth from windowed samples (they pin an edge down), within half the spacing
#: from point samples (an edge between two points is anywhere between them)
LEVEL_TOL = 0.005
EDGE_TOL_M = 5e-5


def field(s, width=0.0):
    """The step field at ``s`` (m), N/m (smoothstep edges of ``width`` m)."""
    k = np.full(np.shape(s), LEVELS[0])
    for j, b in enumerate(EDGES):
        k = k + (LEVELS[j + 1] - LEVELS[j]) * smoothstep(np.asarray(s) - b, width)
    return k


def windowed(s, window):
    """``field`` averaged over windows of ``window`` m centred on ``s`` (fine quadrature)."""
    offsets = (np.arange(2001) / 2000 - 0.5) * window
    return field(np.asarray(s)[:, None] + offsets[None, :]).mean(axis=1)


def test_window_average_is_the_smoothstep_averaged_over_the_window():
    x = np.linspace(-4e-3, 4e-3, 81)
    offsets = (np.arange(4001) / 4000 - 0.5) * 2e-3
    for width in (0.0, 1e-3, 3e-3):
        direct = smoothstep(x[:, None] + offsets[None, :], width).mean(axis=1)
        np.testing.assert_allclose(window_average(x, width, 2e-3), direct, atol=1e-3)
    # a window of 0 is the smoothstep itself; a step is 0.5 on the edge
    np.testing.assert_allclose(window_average(x, 3e-3, 0.0), smoothstep(x, 3e-3))
    assert window_average(0.0, 0.0, 0.0) == 0.5


def test_noiseless_point_samples_recover_the_step_field():
    s = np.linspace(0.0, LENGTH, 141)  # every 0.5 mm
    smap = StiffnessMap(s, field(s), max_edges=5)
    edges = smap.edges()
    assert len(edges) == 3
    np.testing.assert_allclose(smap.levels_n_per_m, LEVELS, rtol=LEVEL_TOL)
    spacing = s[1] - s[0]
    for edge, truth in zip(edges, EDGES, strict=True):
        # the truth's step is at s >= b: the samples put it in (b - spacing, b]
        assert abs(edge.position_m - truth) <= spacing / 2 + 1e-9
        assert edge.std_m <= spacing
    assert edge_position_error_mm(smap, EDGES) <= 1e3 * spacing / 2 + 1e-6
    grid = np.linspace(0.0, LENGTH, 701)
    assert median_relative_error(smap, grid, field(grid)) < 1e-3


def test_noiseless_windowed_samples_pin_the_edges_down():
    # a lock-in's full 4 mm window every 0.2 mm (0.4 s at 10 mm/s, read every 20 ms)
    s = np.linspace(0.002, LENGTH - 0.002, 331)
    window = np.full(s.size, 0.004)
    smap = StiffnessMap(s, windowed(s, 0.004), window_m=window, max_edges=5)
    np.testing.assert_allclose([e.position_m for e in smap.edges()], EDGES, atol=EDGE_TOL_M)
    np.testing.assert_allclose(smap.levels_n_per_m, LEVELS, rtol=LEVEL_TOL)
    assert smap.edge_width_m < 2e-4


def _noisy_calibration(draws: int, correlated: bool, seed: int = 7) -> list[float]:
    """The 95 % band's coverage of the truth on ``draws`` noisy sample sets: 5 % white
    noise (its variance given), or white plus a 4 % Ornstein-Uhlenbeck error correlated
    over 5 samples (the lock-in's kind, its variance not given)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, LENGTH, 176)
    grid = np.linspace(0.0, LENGTH, 701)
    out = []
    for d in range(draws):
        noise = 0.05 * rng.standard_normal(s.size)
        if correlated:
            phi = np.exp(-1.0 / 5.0)
            g = np.empty(s.size)
            g[0] = 0.04 * rng.standard_normal()
            for i in range(1, s.size):
                g[i] = phi * g[i - 1] + 0.04 * np.sqrt(1 - phi**2) * rng.standard_normal()
            noise = 0.02 * rng.standard_normal(s.size) + g
        k = field(s) * np.exp(noise)
        var = None if correlated else (0.05 * k) ** 2
        smap = StiffnessMap(s, k, variance=var, max_edges=5, seed=d)
        out.append(calibration(smap, grid, field(grid)))
    return out


@pytest.mark.slow
def test_the_band_covers_the_truth_on_noisy_samples():
    cover = _noisy_calibration(draws=3, correlated=False)
    assert 0.85 <= np.mean(cover) <= 1.0


@pytest.mark.slow
@pytest.mark.parametrize("correlated", [False, True], ids=["white", "correlated"])
def test_the_band_covers_the_truth_at_its_stated_rate(correlated):
    # the stated rate: 90-99 % of the truth inside the 95 % band, over 30 draws
    cover = _noisy_calibration(draws=30, correlated=correlated)
    assert 0.90 <= np.mean(cover) <= 0.99, np.round(cover, 3)


@pytest.mark.slow
def test_a_second_pass_narrows_the_edges():
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, LENGTH, 141)

    def noisy():
        return field(s) * np.exp(0.05 * rng.standard_normal(s.size))

    smap = StiffnessMap(s, noisy(), max_edges=4)
    first = [e.std_m for e in smap.edges()]
    smap.update(s + 0.25e-3, noisy())
    assert smap.n_samples == 2 * s.size
    assert len(smap.edges()) == 3
    assert np.mean([e.std_m for e in smap.edges()]) < np.mean(first)


def wave(s):
    """A smooth field (N/m) no patch describes: two periods of a +-30 % wave in log stiffness
    over the path, about 700 N/m (cardiac's Gaussian patch and nodule felt through the
    surface are of this kind)."""
    return 700.0 * np.exp(0.3 * np.sin(2 * np.pi * np.asarray(s) / 0.035))


def _smooth_against_plain(seed: int) -> dict[str, tuple]:
    """The map with and without its smooth part on one noisy sample set of :func:`wave`:
    there and back along the path, as pass 1 runs, a sample every 20 ms, 5 % white noise.
    Per variant: (has a smooth part, median error, calibration, fitted noise)."""
    rng = np.random.default_rng(seed)
    there = np.linspace(0.0, LENGTH, 200)
    s = np.concatenate([there, there[::-1]])
    t = 0.02 * np.arange(s.size)
    k = wave(s) * np.exp(0.05 * rng.standard_normal(s.size))
    grid = np.linspace(0.0, LENGTH, 701)
    out = {}
    for name, smooth in (("smooth", True), ("plain", False)):
        smap = StiffnessMap(s, k, time_s=t, smooth=smooth)
        out[name] = (
            smap.has_smooth_part,
            median_relative_error(smap, grid, wave(grid)),
            calibration(smap, grid, wave(grid)),
            smap.noise,
        )
    return out


@pytest.mark.slow
def test_the_smooth_part_maps_a_field_the_patches_cannot():
    # the patches alone make a staircase of it (8 edges); the BIC picks the smooth part, no
    # edge, which follows it
    out = _smooth_against_plain(seed=6)
    assert out["smooth"][0] and not out["plain"][0]
    names = {"sigma_0", "sigma_g", "ell"}
    assert set(out["smooth"][3]) == names | {"sigma_h", "lambda_m"}
    assert 5e-3 <= out["smooth"][3]["lambda_m"] <= 3e-2
    assert set(out["plain"][3]) == names
    assert out["smooth"][1] < 0.8 * out["plain"][1], out
    assert 0.90 <= out["smooth"][2] <= 1.0, out


@pytest.mark.slow
def test_the_smooth_part_maps_smooth_fields_over_seeds():
    # measured on seeds 6-9: median error 0.6-0.7 % against the staircase's 0.9-3.7 %,
    # calibration 0.82-1.00 against 0.84-1.00
    runs = [_smooth_against_plain(seed) for seed in (6, 7, 8, 9)]
    assert all(r["smooth"][0] for r in runs)
    smooth, plain = (np.mean([r[name][1] for r in runs]) for name in ("smooth", "plain"))
    assert smooth < 0.01 and smooth < 0.7 * plain, (smooth, plain)
    assert 0.85 <= np.mean([r["smooth"][2] for r in runs]) <= 1.0


@pytest.mark.slow
def test_the_reml_gradient_is_the_likelihoods():
    # the analytic gradient the noise's fit descends (R&W eq. 5.9 with REML's projection)
    # against central differences, for all five parameters, windowed samples, two passes
    rng = np.random.default_rng(9)
    s = np.linspace(0.002, LENGTH - 0.002, 120)
    k = wave(s) * np.exp(0.04 * rng.standard_normal(s.size))
    smap = StiffnessMap(s, k, window_m=np.full(s.size, 0.003), time_s=0.02 * np.arange(s.size))
    smap.update(s[::-1], k[::-1] * 1.01, window_m=np.full(s.size, 0.004))
    m = smap._model.edges.size
    mu, jac = smap._mu_jac(smap._model.theta, m)
    args = (smap._y - mu, jac[:, : m + 1], smap._matrices())
    x = np.log([0.03, 0.02, 5.0, 0.1, 0.01])
    _, grad = smap._reml(x, *args)
    h = 1e-6
    numeric = [
        (smap._reml(x + h * e, *args)[0] - smap._reml(x - h * e, *args)[0]) / (2 * h)
        for e in np.eye(x.size)
    ]
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_the_smooth_part_leaves_sharp_edges_to_the_patches():
    # the step field there and back with 3 % noise: the edges are still found, where they are
    rng = np.random.default_rng(6)
    there = np.linspace(0.0, LENGTH, 200)
    s = np.concatenate([there, there[::-1]])
    k = field(s) * np.exp(0.03 * rng.standard_normal(s.size))
    smap = StiffnessMap(s, k, time_s=0.02 * np.arange(s.size))
    assert len(smap.edges()) == 3
    assert edge_position_error_mm(smap, EDGES) < 0.5
    grid = np.linspace(0.0, LENGTH, 701)
    assert median_relative_error(smap, grid, field(grid)) < 0.01


def test_the_estimators_bias_widens_the_band_not_the_map():
    # samples 3 % below the truth (the lock-in's kind of bias): no fit can see it, so the band
    # holds the truth only once the bias's spread is given
    rng = np.random.default_rng(8)
    s = np.linspace(0.0, LENGTH, 176)
    k = 0.97 * field(s) * np.exp(0.02 * rng.standard_normal(s.size))
    grid = np.linspace(0.0, LENGTH, 701)
    blind = StiffnessMap(s, k, max_edges=5, smooth=False)
    told = StiffnessMap(s, k, max_edges=5, smooth=False, bias_sd=0.03)
    # (a common offset of every level is in the model's tangent space: the fit moves only
    # within the least-squares solver's tolerance)
    np.testing.assert_allclose(told.mean(grid), blind.mean(grid), rtol=5e-3)
    assert calibration(blind, grid, field(grid)) < 0.5
    assert calibration(told, grid, field(grid)) > 0.9
    lo, hi = told.band(grid)
    # about +-2 bias_sd wider in log than the data's own band
    widening = np.median(np.log(hi / lo) - np.log(np.divide(*blind.band(grid)[::-1])))
    assert 2 * 1.5 * 0.03 < widening < 2 * 3.0 * 0.03


def test_restart_edges_solve_out_the_detection_lag():
    # a gate restarting D after the probe crosses each edge, forward at 5 mm/s and back at
    # 10 mm/s: the pair gives the edge whatever D is; an unpaired restart gives nothing
    edges, lag = np.array([0.015, 0.035]), np.array([0.04, 0.07])
    forward = edges + 0.005 * lag
    back = np.concatenate([edges - 0.01 * lag, [0.050]])
    found, sd = restart_edges(forward, back, 0.005, 0.01, step_s=0.02)
    np.testing.assert_allclose(found, edges, atol=1e-12)
    # one step's timing of either restart: v_f v_b dt / (v_f + v_b)
    np.testing.assert_allclose(sd, 0.005 * 0.01 * 0.02 / 0.015)
    assert restart_edges([0.01], [0.02], 0.005, 0.01, step_s=0.02)[0].size == 0  # > 2 mm apart
    with pytest.raises(ValueError, match="speed"):
        restart_edges([0.01], [0.01], 0.0, 0.01, step_s=0.02)


@pytest.mark.slow
def test_an_edge_hint_places_an_edge_the_samples_leave_in_a_gap():
    # no sample within 1.5 mm of the first edge (the lock-in's restart gap): the samples
    # leave it anywhere in the gap; a hint of 0.1 mm puts it there
    rng = np.random.default_rng(4)
    s = np.linspace(0.0, LENGTH, 281)
    s = s[np.abs(s - 0.0155) > 0.0015]
    k = field(s) * np.exp(0.02 * rng.standard_normal(s.size))
    blind = StiffnessMap(s, k, max_edges=5, smooth=False)
    told = StiffnessMap(s, k, max_edges=5, smooth=False, edge_hints_m=[0.015], edge_hint_sd_m=1e-4)
    first = [m.edges()[0] for m in (blind, told)]
    assert first[0].std_m > 5e-4  # the gap: ~3 mm wide, uniform
    assert abs(first[1].position_m - 0.015) < 1.5e-4 and first[1].std_m < 1.5e-4
    # the other edges have no hint between their neighbours: they stay where their samples
    # put them (within their grid's new cells, about the samples' 0.25 mm spacing)
    for a, b in zip(blind.edges()[1:], told.edges()[1:], strict=True):
        assert abs(a.position_m - b.position_m) < 3e-4
    with pytest.raises(ValueError, match="edge_hint_sd_m"):
        StiffnessMap(s, k, edge_hints_m=[0.015], edge_hint_sd_m=0.0)


def test_place_samples_undoes_the_band_pass_delay_and_the_window():
    # the probe still until 1 s, then 10 mm/s
    time_s = np.linspace(0.0, 9.0, 451)
    path = 0.01 * np.clip(time_s - 1.0, 0.0, None)
    t = np.array([3.0, 5.0, 1.3])
    centre, length = place_samples(t, [0.4, 0.1, 0.4], 0.1, time_s, path)
    # the window [t - 0.1 - W, t - 0.1] on the path (the last one starts while still)
    np.testing.assert_allclose(centre, [0.01 * 1.7, 0.01 * 3.85, 0.01 * 0.2 / 2], atol=1e-12)
    np.testing.assert_allclose(length, [0.004, 0.001, 0.002], atol=1e-12)


def test_path_coordinate_projects_on_the_path():
    s = path_coordinate([0.005, 0.045], [0.0, 0.0], (0.005, 0.0), (0.075, 0.0))
    np.testing.assert_allclose(s, [0.0, 0.04])
    with pytest.raises(ValueError, match="off the path"):
        path_coordinate([0.01], [0.01], (0.0, 0.0), (0.08, 0.0))


def test_true_edges_of_the_shipped_scenarios():
    cubes = load_scenario("static_cubes")
    edges = true_edges_m(cubes.tissue, cubes.task.path_start_m, cubes.task.path_end_m)
    # C1 is the background's modulus: its left side is no edge; C4 ends past the path
    np.testing.assert_allclose(edges, [0.015, 0.035, 0.055], atol=2e-6)
    mem = load_scenario("pulsating_membrane")
    edges = true_edges_m(mem.tissue, mem.task.path_start_m, mem.task.path_end_m)
    # S5's left edge and S8's right edge sit on the path's ends
    np.testing.assert_allclose(edges, [0.016, 0.020, 0.036, 0.040, 0.056, 0.060], atol=2e-6)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(s_m=[0.0, 0.01], k_n_per_m=[1.0, 2.0, 3.0]), "k_n_per_m"),
        (dict(s_m=[0.0, 0.01, 0.02], k_n_per_m=[1.0, -2.0, 3.0]), "k_n_per_m"),
        (dict(s_m=[0.0, np.nan, 0.02], k_n_per_m=[1.0, 2.0, 3.0]), "s_m"),
        (dict(s_m=[0.0, 0.01], k_n_per_m=[1.0, 2.0]), "s_m"),
        (dict(s_m=[0.0, 0.01, 0.02], k_n_per_m=[1.0, 2.0, 3.0], variance=[1, -1, 1]), "variance"),
        (dict(s_m=[0.0, 0.01, 0.02], k_n_per_m=[1.0, 2.0, 3.0], window_m=[0, 1]), "window_m"),
        (dict(s_m=[0.0, 0.01, 0.02], k_n_per_m=[1.0, 2.0, 3.0], time_s=[0, 2, 1]), "time_s"),
        (dict(s_m=[0.0, 0.01, 0.02], k_n_per_m=[1.0, 2.0, 3.0], max_edges=-1), "max_edges"),
        (dict(s_m=[0.0, 0.01, 0.02], k_n_per_m=[1.0, 2.0, 3.0], min_jump=-0.1), "min_jump"),
        (dict(s_m=[[0.0, 0.01, 0.02]], k_n_per_m=[1.0, 2.0, 3.0]), "s_m"),
        (
            dict(s_m=[0.0, 0.01, 0.02], k_n_per_m=[1.0, 2.0, 3.0], smooth_length_m=(0.02, 0.01)),
            "smooth_length_m",
        ),
        (
            dict(s_m=[0.0, 0.01, 0.02], k_n_per_m=[1.0, 2.0, 3.0], smooth_length_m=0.01),
            "smooth_length_m",
        ),
        (dict(s_m=[0.0, 0.01, 0.02], k_n_per_m=[1.0, 2.0, 3.0], bias_sd=-0.01), "bias_sd"),
    ],
)
def test_bad_input_names_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        StiffnessMap(**kwargs)


def test_bad_metric_and_placement_input_names_the_argument():
    s = np.linspace(0.0, LENGTH, 41)
    smap = StiffnessMap(s, field(s), max_edges=3)
    with pytest.raises(ValueError, match="k_true_n_per_m"):
        median_relative_error(smap, s, field(s)[:-1])
    with pytest.raises(ValueError, match="k_true_n_per_m"):
        calibration(smap, s, -field(s))
    with pytest.raises(ValueError, match="level"):
        smap.band(s, level=1.5)
    with pytest.raises(ValueError, match="true_edges_m"):
        edge_position_error_mm(smap, [[0.01]])
    with pytest.raises(ValueError, match="window_s"):
        place_samples([1.0], [-0.1], 0.1, [0.0, 2.0], [0.0, 0.01])
    with pytest.raises(ValueError, match="time_s"):
        place_samples([1.0], [0.1], 0.1, [2.0, 0.0], [0.0, 0.01])
    with pytest.raises(ValueError, match="delay_s"):
        place_samples([1.0], [0.1], -0.1, [0.0, 2.0], [0.0, 0.01])


def test_edge_error_is_infinite_when_the_map_misses_an_edge():
    s = np.linspace(0.0, LENGTH, 141)
    smap = StiffnessMap(s, field(s), max_edges=5)
    assert edge_position_error_mm(smap, [*EDGES, 0.065]) == np.inf
    assert edge_position_error_mm(smap, []) == 0.0


@pytest.mark.slow
def test_map_study_on_one_static_cubes_episode():
    from baselines.studies.map_study import evaluate, record_samples

    rec = record_samples("static_cubes", "adaptive_lockin", seed=0)
    # the samples lie on the path, behind the probe by the band-pass delay and half a window
    assert rec["s_m"].min() >= 0.0 and rec["s_m"].max() <= rec["path_length_m"] + 1e-12
    np.testing.assert_allclose(rec["true_edges_m"], EDGES, atol=2e-6)
    out = evaluate(rec)
    assert out["edges"] >= 3
    assert out["median_error"] < 0.05
    assert out["edge_error_mm"] < 1.5


@pytest.mark.slow
def test_the_bic_search_stops_early_with_the_same_map(monkeypatch):
    # a step field with two edges: patience 3 stops after 5 edges, and picks what fitting
    # every number up to max_edges picks
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 0.06, 300)
    truth = np.where(s < 0.02, 300.0, np.where(s < 0.04, 900.0, 450.0))
    k = truth * np.exp(0.03 * rng.standard_normal(s.size))
    calls = []
    fit_model = StiffnessMap._fit_model
    monkeypatch.setattr(
        StiffnessMap,
        "_fit_model",
        lambda self, th, m, chol, **kw: calls.append(m) or fit_model(self, th, m, chol, **kw),
    )
    full = StiffnessMap(s, k, bic_patience=0, max_edges=8)
    n_full = len(calls)
    early = StiffnessMap(s, k, bic_patience=3, max_edges=8)
    assert max(calls[n_full:]) <= 5 < max(calls[:n_full]) == 8
    assert len(early.edges()) == len(full.edges()) == 2
    np.testing.assert_array_equal(early.mean(s), full.mean(s))
    with pytest.raises(ValueError, match="bic_patience"):
        StiffnessMap(s, k, bic_patience=-1)
