"""Per-reset variation of a scenario: the procedural tissue of ``random_tissue``.

:func:`draw_tissue` turns a scenario with a ``random_tissue`` block into the concrete tissue
and motion of one episode, drawing everything from the environment's generator. Patch shapes
cycle rectangle, ellipse, gaussian by index so that a batch shares one shape per patch slot.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from softcontact_env.config import (
    LayerConfig,
    MotionConfig,
    NoduleConfig,
    PatchConfig,
    ScenarioConfig,
    TissueConfig,
)

__all__ = ["draw_tissue", "SHAPE_CYCLE"]

SHAPE_CYCLE = ("rectangle", "ellipse", "gaussian")


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def draw_tissue(
    scenario: ScenarioConfig, rng: np.random.Generator
) -> tuple[TissueConfig, MotionConfig]:
    """The tissue and motion of one episode (the scenario's own if it is not procedural)."""
    rt = scenario.random_tissue
    if rt is None:
        return scenario.tissue, scenario.motion
    e_lo, e_hi = rt.youngs_modulus_range_pa
    start = np.asarray(scenario.task.path_start_m)
    end = np.asarray(scenario.task.path_end_m)
    background = _log_uniform(rng, e_lo, e_hi)
    ratio = rt.patch_ratio_max
    n = int(rng.integers(rt.num_patches[0], rt.num_patches[1] + 1))
    patches = []
    for i in range(n):
        shape = SHAPE_CYCLE[i % len(SHAPE_CYCLE)]
        # centre somewhere along the path, a little off it
        along = rng.uniform(0.1, 0.9)
        center = start + along * (end - start) + rng.uniform(-0.005, 0.005, size=2)
        size = rng.uniform(*rt.patch_size_range_m, size=2)
        if shape == "gaussian":
            size = size / 2.5  # sigma, so the blob is about as wide as the other shapes
        # within patch_ratio_max of the background either way (and within the modulus range)
        modulus = float(np.clip(background * _log_uniform(rng, 1 / ratio, ratio), e_lo, e_hi))
        patches.append(
            PatchConfig(
                shape=shape,
                center_m=(float(center[0]), float(center[1])),
                size_m=(float(size[0]), float(size[1])),
                youngs_modulus_pa=modulus,
                edge_width_m=float(rng.uniform(*rt.edge_width_range_m)),
                name=f"P{i + 1}",
            )
        )
    layers: tuple[LayerConfig, ...] = ()
    nodules: tuple[NoduleConfig, ...] = ()
    layer_depth = float(rng.uniform(0.006, 0.012))
    if rng.uniform() < rt.layer_probability:
        modulus = background * float(rng.uniform(1.5, 3.0))
        layers = (LayerConfig(depth_m=layer_depth, youngs_modulus_pa=modulus),)
    if rng.uniform() < rt.nodule_probability:
        c = start + rng.uniform(0.2, 0.8) * (end - start)
        nodules = (
            NoduleConfig(
                center_m=(float(c[0]), float(c[1])),
                radius_m=float(rng.uniform(0.003, 0.008)),
                depth_m=float(rng.uniform(0.5, 0.9) * layer_depth),
                youngs_modulus_pa=background * float(rng.uniform(1.5, 3.0)),
                edge_width_m=0.004,
            ),
        )
    # dataclasses.replace, not the config codec's: every value is already of its field's
    # type (Python floats, tuples of configs), which the codec's round trip through plain
    # dicts only re-converted (it validates types, not ranges: the sections' ranges are
    # checked by ScenarioConfig); it cost most of a reset, 0.5-1 ms per environment. The
    # configs are equal (tests/physics/test_tissue.py checks against the codec's replace)
    tissue = dataclasses.replace(
        scenario.tissue,
        background_youngs_modulus_pa=background,
        patches=tuple(patches),
        layers=layers,
        nodules=nodules,
    )
    kind = rt.motion_kinds[int(rng.integers(len(rt.motion_kinds)))]
    motion = dataclasses.replace(scenario.motion, kind=kind)
    return tissue, motion
