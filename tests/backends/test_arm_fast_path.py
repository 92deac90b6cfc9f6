"""The PyBullet arm's fast paths give exactly what its batched loop gives.

``PyBulletBackend._inline_ticks`` (the compiled step, the default) runs a step's ticks in
one loop with the arm's state in local variables; the plain-float step (``step_path=
"float"``) runs them through ``_arm_tick`` / ``_command`` / ``_read_state`` / ``_measure``,
and so does the batched loop of ``Backend`` (``"reference"``) tick by tick. All make the
same PyBullet calls with the same floats, so rollouts must agree bit for bit: compared
with ``==``, not a tolerance, together with the arm's state after every step.
"""

from __future__ import annotations

import numpy as np
import pybullet
import pytest

from softcontact_env.envs import SoftContactEnv

#: (scenario, options): the shipped scenarios, sliding friction, the measured tissue field
#: on every tick (a tolerance no tick stays within), a Jacobian refresh inside the step
CASES = [
    ("static_cubes", {}),
    ("pulsating_membrane", {}),
    ("cardiac", {}),
    ("random_tissue", {}),
    ("pulsating_membrane", {"overrides": {"tissue.friction_coefficient": 0.5}}),
    ("cardiac", {"backend_options": {"lateral_tolerance_m": 0.0}}),
    ("static_cubes", {"backend_options": {"jacobian_every": 7}}),
]


def _actions(mode: str, rng: np.random.Generator, k: int) -> np.ndarray:
    """Step ``k``: random gains; with feed-forward, pushing in from step 10 on and lifting
    off from step 25 on (contact lost)."""
    a = rng.uniform(-1.0, 1.0, 4 if mode == "gains_ff" else 3) * 0.5
    if mode == "gains_ff" and k >= 10:
        a[3] = -1.0 if k < 25 else 1.0
    return a


def _arm_state(env) -> list:
    """What the next step starts from: joint states, motor references, held references."""
    sim = env.sim
    joints = pybullet.getJointStates(sim.robot, sim.movable, physicsClientId=sim._cid)
    return [
        [s[:2] for s in joints],
        sim._q_cmd.tolist(),
        sim._face,
        sim._face_vel,
        sim._q7,
        sim._qd7,
        sim._wrist_n,
        sim._pending,
        sim._x_ref_prev,
        sim._tick,
        sim._face_rot.tolist(),
    ]


def _rollout(scenario: str, mode: str, path: str, steps: int, **kw) -> list:
    """A rollout on ``step_path=path`` and the number of the ticks' tissue-field calls (at
    the measured face: 1-D positions; a step's plan asks for (N, T) ones)."""
    env = SoftContactEnv(
        scenario, backend="pybullet", action_mode=mode, duration_s=0.6, step_path=path, **kw
    )
    # the inline loop is the default
    assert env.sim.step_path == ("compiled" if path == "auto" else path)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    out, k, field_calls = [("reset", obs, _arm_state(env))], 0, 0
    tissue = env.sim.physics.tissue
    field = tissue.field

    def counted(*args):
        nonlocal field_calls
        field_calls += np.ndim(args[0]) == 1
        return field(*args)

    tissue.field = counted
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(_actions(mode, rng, k))
        out.append((obs, r, term, trunc, info, _arm_state(env)))
        k += 1
        if term or trunc:
            obs, _ = env.reset()
            out.append(("reset", obs, _arm_state(env)))
            k = 0
    env.close()
    return out, field_calls


@pytest.mark.parametrize("mode", ["gains", "gains_ff"])
@pytest.mark.parametrize(("scenario", "options"), CASES)
@pytest.mark.parametrize("path", ["auto", "float"])
def test_inline_ticks_equal_the_batched_loop_bit_for_bit(scenario, options, mode, path):
    # 40 steps of 20 ticks: through the approach, contact, an episode end (0.6 s) and a reset
    fast, fast_fields = _rollout(scenario, mode, path, 40, **options)
    slow, slow_fields = _rollout(scenario, mode, "reference", 40, **options)
    assert len(fast) == len(slow)
    assert fast_fields == slow_fields
    contact = resets = 0
    for a, b in zip(fast, slow, strict=True):
        if isinstance(a[0], str) or isinstance(b[0], str):
            assert a[0] == b[0] == "reset"
            assert np.array_equal(a[1], b[1]) and a[2] == b[2]
            resets += 1
            continue
        (oa, ra, ta, ua, ia, sa), (ob, rb, tb, ub, ib, sb) = a, b
        assert oa.dtype == ob.dtype and np.array_equal(oa, ob)
        assert (ra, ta, ua) == (rb, tb, ub)
        assert sa == sb
        assert ia.keys() == ib.keys()
        for key in ia:
            assert type(ia[key]) is type(ib[key]), key
            assert np.array_equal(ia[key], ib[key]), key
        contact += bool(ia["in_contact"])
    assert contact >= 5 and resets >= 2  # the rollouts reached the tissue and ended episodes
    if options.get("backend_options", {}).get("lateral_tolerance_m") == 0.0:
        assert fast_fields >= 40 * 20  # the tissue field at the measured position every tick


def test_inline_ticks_need_the_compiled_step():
    # the plain-float step runs the earlier loop, inline or not
    env = SoftContactEnv("static_cubes", backend="pybullet", step_path="float")
    calls = []
    env.sim._inline_ticks = lambda *args: calls.append(args)
    env.reset(seed=0)
    env.step(env.mapper.from_params(530.0))
    env.close()
    assert calls == []


def test_perf_prints_the_inline_and_the_float_loop():
    from softcontact_env.tools.perf import bench_pybullet

    rows = {r["name"]: r for r in bench_pybullet(0.05, repeats=1)}
    for name in ("pybullet_env_tick", "pybullet_env_tick_float"):
        assert rows[name]["value"] > 0 and rows[name]["unit"] == "us/tick"
    bare = rows["pybullet_bare_step"]["value"]
    ratio = rows["pybullet_env_tick_float"]["value"] / bare
    assert rows["pybullet_ratio_to_bare_float"]["value"] == pytest.approx(ratio, rel=1e-4)
