"""Sliding friction (``tissue.friction_coefficient``) on the PyBullet arm."""

from __future__ import annotations

import numpy as np
import pytest

from softcontact_env.envs import SoftContactEnv


def _slide(mu: float) -> np.ndarray:
    """Rows (|wrist tangential|, F_true, lateral face speed) over the steps 1.8-2.4 s of a
    slide (it starts 1 s after the first contact) on ``pulsating_membrane``."""
    env = SoftContactEnv(
        "pulsating_membrane",
        backend="pybullet",
        duration_s=2.5,
        overrides={"tissue.friction_coefficient": mu},
    )
    env.reset(seed=0)
    sim = env.unwrapped.sim
    action = env.mapper.from_params(1500.0)
    rows = []
    for k in range(120):
        _, _, term, trunc, info = env.step(action)
        assert not (term or trunc)
        if k >= 90:
            rows.append(
                (
                    np.hypot(*sim.wrist_tangential_n),
                    float(np.ravel(info["force_true"])[0]),
                    np.hypot(*sim._face_vel[:2]),
                )
            )
    env.close()
    return np.array(rows)


def test_sliding_friction_is_felt_tangentially_by_the_wrist():
    plain, rough = _slide(0.0), _slide(0.4)
    assert (plain[:, 2] > 5e-3).all() and (rough[:, 2] > 5e-3).all()  # sliding
    assert (plain[:, 1] > 1.0).all()  # in contact, pushing
    # frictionless: the tangential channel carries only the arm's inertia (small); with
    # mu = 0.4 it reads mu F_n (regularised: 98 % at 10 mm/s) within the sensor's dynamics
    assert np.median(plain[:, 0]) < 0.05 * np.median(rough[:, 0])
    # the tangential load leaves the normal contact force practically unchanged (< 0.01 %)
    assert np.allclose(rough[:, 1], plain[:, 1], rtol=1e-4)
    ratio = rough[:, 0] / (0.4 * rough[:, 1])
    assert np.median(ratio) == pytest.approx(1.0, abs=0.1)


def test_friction_coefficient_must_be_non_negative():
    with pytest.raises(ValueError, match="friction_coefficient"):
        SoftContactEnv("pulsating_membrane", overrides={"tissue.friction_coefficient": -0.1})
