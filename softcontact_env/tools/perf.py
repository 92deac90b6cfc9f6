"""Performance benchmarks, one JSON line per figure.

Run as ``python -m softcontact_env.perf core|reduced|pybullet|render|train|all [--seconds S]
[--quick]`` (``--quick``: short timings, ``all`` in about 15 s, 5 of them ``train``'s, 3 s
of it torch's import, for the CI log). Each figure
is measured on one thread (BLAS limited to one thread with threadpoolctl) and printed as
``{"name": ..., "value": ..., "unit": ..., "N": ...}``. Figures measured side by side in one
run are comparable (the machine may be shared and noisy); compare ratios, not absolutes
across runs.

* ``core``: one 1 kHz tick of tissue (tool + probe contact) + sensor + both FIR filters, with
  the step's loop-independent work (surface motion, probe command, tissue field along the
  path for the step's 20 ticks) amortised over its ticks; and, for comparison, the same tick
  with the tissue field evaluated every tick.
* ``reduced``: the reduced vector env stepped with a constant action at N = 1, 16, 64, 1024;
  at N = 1 the default (the compiled step, :mod:`softcontact_env.kernels`), the plain-float
  step and the batched loop (``step_path`` ``"float"``, ``"reference"``), and the ratios; at
  N = 16 the default (the compiled rows, up to ``ReducedBackend.ROWS_MAX`` environments) and
  the batched loop; at N = 1024 the default (the batched loop) and the compiled rows.
* ``pybullet``: the PyBullet env stepped with a constant action, and a bare
  ``stepSimulation`` loop of the same URDF, and their ratio; the same with the tick loop of
  the plain-float step (``step_path="float"``: through ``_arm_tick`` and ``_measure``); and
  the env's tick split into the time inside its ``stepSimulation`` and the rest.
* ``render``: one ``render()`` frame of the PyBullet env (``rgb_array``), in contact.
* ``train`` (a plugin, :mod:`agents.perf`): training env-steps/s including the learner (SB3
  PPO with the shipped ``ppo`` settings at n_envs N = 64, 256, 1 024; ``--quick``: 64; and
  SAC at its 16) beside the bare ``BatchedVecEnv``'s steps/s at the same N over the same
  steps, and their ratio, training / bare (target >= 0.25: the learner costs at most 3x
  the env).

Plugins: softcontact_env may not import the packages above it (``agents``), so their figures
are entry points of the group ``softcontact_env.perf`` (:data:`PLUGIN_GROUP`, declared in
``pyproject.toml``), listed by :func:`plugins`, loaded only to run, part of ``all``. A new
entry point needs the package re-installed (``pip install -e .``) to be found.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from softcontact_env.config import load_scenario
from softcontact_env.envs import SoftContactEnv, SoftContactVectorEnv

__all__ = [
    "main",
    "emit",
    "plugins",
    "PLUGIN_GROUP",
    "best_time",
    "bench_core",
    "bench_reduced",
    "bench_env_tick",
    "bench_render",
]


def emit(name: str, value: float, unit: str, n: int | None = None, **extra) -> dict:
    row = {"name": name, "value": float(f"{value:.6g}"), "unit": unit, "N": n, **extra}
    print(json.dumps(row), flush=True)
    return row


def best_time(fn: Callable[[], None], min_seconds: float, repeats: int = 5) -> float:
    """Best-of-``repeats`` seconds per call of ``fn``, each repeat lasting ``min_seconds``."""
    fn()  # warm-up
    best = np.inf
    for _ in range(repeats):
        calls, t0 = 0, time.perf_counter()
        while True:
            fn()
            calls += 1
            dt = time.perf_counter() - t0
            if dt >= min_seconds:
                break
        best = min(best, dt / calls)
    return best


def _core_inputs(n: int, ticks: int) -> dict:
    """The benchmark's inputs: the tool 2 mm deep, sliding across the patches."""
    x = np.linspace(0.0, 0.08, n)[:, None] + 1e-5 * np.arange(ticks)[None]
    return {
        "start": np.zeros(n),
        "x": x,
        "y": np.zeros_like(x),
        "z": np.full(n, -2e-3),
        "v": np.zeros(n),
        "raw": np.empty((n, ticks)),
    }


def _core_step(phys, per_tick_field: bool, inp: dict) -> None:
    """One step of the physics core: plan, T ticks of contact + sensor + control filter, and
    the step's probe channel."""
    x, y, z, v, raw = inp["x"], inp["y"], inp["z"], inp["v"], inp["raw"]
    plan = phys.prepare(inp["start"], x, y)
    for k in range(raw.shape[1]):
        field = phys.tissue.field(x[:, k], y[:, k]) if per_tick_field else None
        c = phys.contact(plan, k, z, v, field)
        raw[:, k] = phys.sense(plan, k, c.force_n)[0]
    phys.probe_channel(plan, raw)


def bench_core(
    seconds: float = 1.0, scenario: str = "static_cubes", repeats: int = 5
) -> list[dict]:
    from softcontact_env.physics.contact import ContactPhysics

    scen = load_scenario(scenario)
    T = scen.task.decision_ticks
    rows = []
    for n in (1, 1024):
        phys = ContactPhysics(scen, n)
        rng = np.random.default_rng(0)
        for i in range(n):
            phys.reset(i, rng)
        inp = _core_inputs(n, T)
        per_step = best_time(
            lambda phys=phys, inp=inp: _core_step(phys, False, inp), seconds, repeats
        )
        per_step_field = best_time(
            lambda phys=phys, inp=inp: _core_step(phys, True, inp), seconds, repeats
        )
        if n == 1:
            rows.append(emit("core_tick", per_step / T * 1e6, "us/tick", n, target="<= 25"))
        target = {"target": ">= 5e6 (aim 1e7)"} if n == 1024 else {}
        rows.append(emit("core_env_ticks_per_s", n * T / per_step, "env-ticks/s", n, **target))
        rows.append(emit("core_tick_field_every_tick", per_step_field / T * 1e6, "us/tick", n))
    return rows


def bench_reduced(
    seconds: float = 1.0, scenario: str = "static_cubes", repeats: int = 5
) -> list[dict]:

    def per_step_s(n: int, step_path: str = "auto") -> float:
        env = SoftContactVectorEnv(
            num_envs=n, scenario=scenario, backend="reduced", step_path=step_path
        )
        env.reset(seed=0)
        action = np.tile(env.mapper.from_params(530.0), (n, 1))
        return best_time(lambda: env.step(action), seconds, repeats)

    rows = []
    ticks = load_scenario(scenario).task.decision_ticks
    for n in (1, 16, 64, 1024):
        per_step = per_step_s(n)
        rows.append(
            emit(
                "reduced_env_ticks_per_s",
                n * ticks / per_step,
                "env-ticks/s",
                n,
                **({"target": ">= 3e6 (aim 1e7)"} if n == 1024 else {}),
            )
        )
        rows.append(emit("reduced_step", per_step * 1e3, "ms/step", n))
        if n == 1:
            # the earlier paths of N = 1, timed right after the default (the compiled step;
            # figures of one run compare, the machine may be noisy): the plain-float step
            # and the batched tick-by-tick loop
            floats = per_step_s(1, "float")
            rows.append(emit("reduced_step_float_loop", floats * 1e3, "ms/step", 1))
            batched = per_step_s(1, "reference")
            rows.append(emit("reduced_step_batched_loop", batched * 1e3, "ms/step", 1))
            # the default single-env step (compiled where numba is there) over the batched loop
            rows.append(
                emit("reduced_float_loop_speedup", batched / per_step, "x", 1, target=">= 10")
            )
            rows.append(emit("reduced_compiled_over_float_loop", floats / per_step, "x", 1))
        if n == 16:
            # N <= ReducedBackend.ROWS_MAX: the compiled rows (the default) against the
            # batched loop, timed right after
            loop = per_step_s(16, "reference")
            rows.append(emit("reduced_step_batched_loop", loop * 1e3, "ms/step", 16))
            rows.append(emit("reduced_compiled_rows_speedup", loop / per_step, "x", 16))
        if n == 1024:
            # beyond ROWS_MAX the batched loop (the default) against the compiled rows,
            # timed right after
            other = per_step_s(n, "compiled")
            rows.append(emit("reduced_step_compiled", other * 1e3, "ms/step", n))
    return rows


def bench_env_tick(
    scenario: str = "static_cubes",
    seconds: float = 2.0,
    repeats: int = 3,
    split: bool = False,
    step_path: str = "auto",
) -> float | tuple[float, float]:
    """Microseconds per 1 kHz tick of the whole env stepped with a constant action on
    ``step_path`` (``"auto"``: the compiled step's inline tick loop; ``"float"``: the
    tick-by-tick loop through ``_arm_tick`` and ``_measure``, same results bit for bit); with
    ``split``, also the microseconds of it spent inside ``stepSimulation`` (timed per call,
    which adds its own small cost to the first figure)."""
    env = SoftContactEnv(scenario, backend="pybullet", step_path=step_path)
    inside = [0.0]
    if split:
        step = env.sim._step_simulation

        def timed(**kwargs):
            t0 = time.perf_counter()
            step(**kwargs)
            inside[0] += time.perf_counter() - t0

        env.sim._step_simulation = timed
    env.reset(seed=0)
    action = env.mapper.from_params(530.0)
    ticks = env.scenario.task.decision_ticks
    for _ in range(25):  # make contact first
        env.step(action)
    best = (np.inf, np.inf)
    for _ in range(repeats):
        n, inside[0], t0 = 0, 0.0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            _, _, term, trunc, _ = env.step(action)
            n += 1
            if term or trunc:  # not timed: a reset runs the inverse kinematics and the tare
                pause = time.perf_counter()
                env.reset(seed=0)
                t0 += time.perf_counter() - pause
        best = min(best, ((time.perf_counter() - t0) / (n * ticks), inside[0] / (n * ticks)))
    env.close()
    return (best[0] * 1e6, best[1] * 1e6) if split else best[0] * 1e6


def bench_pybullet(
    seconds: float = 2.0, scenario: str = "static_cubes", repeats: int = 3
) -> list[dict]:
    from softcontact_env.backends.pybullet import bench_bare_step

    env_us = bench_env_tick(scenario, seconds, repeats)
    bare_us = bench_bare_step(seconds, repeats)
    # the plain-float step's tick loop (through _arm_tick and _measure), timed right after
    # the default
    float_us = bench_env_tick(scenario, seconds, repeats, step_path="float")
    timed_us, inside_us = bench_env_tick(scenario, seconds, repeats, split=True)
    return [
        emit("pybullet_env_tick", env_us, "us/tick", 1, target="<= 66"),
        emit("pybullet_bare_step", bare_us, "us/tick", 1),
        emit("pybullet_ratio_to_bare", env_us / bare_us, "x", 1, target="<= 1.5"),
        emit("pybullet_env_tick_float", float_us, "us/tick", 1),
        emit("pybullet_ratio_to_bare_float", float_us / bare_us, "x", 1),
        emit("pybullet_real_time_factor", 1e3 / env_us, "x real time", 1, target=">= 15"),
        # what the ratio is made of: the env's own stepSimulation (8 position motors and the
        # contact forces make it dearer than the bare one) and everything else in a tick
        emit("pybullet_env_in_step_simulation", inside_us, "us/tick", 1),
        emit("pybullet_env_outside_step_simulation", timed_us - inside_us, "us/tick", 1),
    ]


def bench_render(
    seconds: float = 1.0, scenario: str = "static_cubes", repeats: int = 3
) -> list[dict]:
    """Milliseconds per ``render()`` frame of the PyBullet env (480 x 360, TinyRenderer: the
    arm, the deforming surface mesh and the close-up), best of ``repeats`` timings of at least
    ``seconds`` each, a step between frames, in contact."""
    env = SoftContactEnv(scenario, backend="pybullet", render_mode="rgb_array")
    env.reset(seed=0)
    action = env.mapper.from_params(530.0)
    for _ in range(25):  # make contact first
        env.step(action)

    def frame():
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset(seed=0)
        env.render()

    # a step costs ~20 ms of the ~100-300 ms frame; timed apart and subtracted
    per_call = best_time(frame, seconds, repeats)
    per_step = best_time(lambda: env.step(action), seconds, repeats)
    env.close()
    return [emit("pybullet_render_frame", (per_call - per_step) * 1e3, "ms/frame", 1)]


BENCHES = {
    "core": bench_core,
    "reduced": bench_reduced,
    "pybullet": bench_pybullet,
    "render": bench_render,
}

#: the entry-point group of the figures other packages add (``[project.entry-points
#: ."softcontact_env.perf"]`` of ``pyproject.toml``: ``train = "agents.perf:bench_train"``);
#: softcontact_env may not import them (its layers), it finds them by name
PLUGIN_GROUP = "softcontact_env.perf"


def plugins(entry_points=None) -> dict[str, Any]:
    """The figures of the other packages, ``{name: entry point}``, not loaded yet: the
    entry points of :data:`PLUGIN_GROUP` (``entry_points``: an iterable of objects with
    ``name`` and ``load()`` given instead, for tests). :func:`main` loads a plugin only to
    run it and calls it ``bench(seconds, repeats=R, quick=Q)``, plus ``scenario=S`` when
    ``--scenario`` is given; it returns the rows it emitted (:func:`emit`).

    Raises
    ------
    ValueError
        When a plugin's name is one of :data:`BENCHES` or ``all``.
    """
    if entry_points is None:
        from importlib.metadata import entry_points as installed

        entry_points = installed(group=PLUGIN_GROUP)
    out = {}
    for ep in entry_points:
        if ep.name in BENCHES or ep.name == "all":
            raise ValueError(f"perf plugin name={ep.name!r}: taken by a built-in figure")
        out[ep.name] = ep
    return out


def main(argv: list[str] | None = None, plugin_benches: dict | None = None) -> int:
    """The command line; ``plugin_benches`` (``{name: bench or entry point}``) replaces the
    installed plugins (:func:`plugins`), for tests."""
    extra = plugins() if plugin_benches is None else dict(plugin_benches)
    parser = argparse.ArgumentParser(
        prog="python -m softcontact_env.perf", description=__doc__.splitlines()[0]
    )
    parser.add_argument("which", nargs="?", default="all", choices=[*BENCHES, *extra, "all"])
    parser.add_argument(
        "--seconds", type=float, default=None, help="seconds per timing repeat (default 1)"
    )
    parser.add_argument(
        "--scenario", default=None, help="scenario (default: each figure's, static_cubes)"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="short timings (0.25 s per repeat unless --seconds is given, 2 repeats): "
        "`all` in about 15 s, noisier figures",
    )
    args = parser.parse_args(argv)
    seconds = args.seconds if args.seconds is not None else (0.25 if args.quick else 1.0)
    if seconds <= 0:
        print(f"perf: --seconds={seconds}: must be > 0", file=sys.stderr)
        return 2
    from threadpoolctl import threadpool_limits

    kwargs = {} if args.scenario is None else {"scenario": args.scenario}
    with threadpool_limits(limits=1):
        for name, bench in BENCHES.items():
            if args.which in (name, "all"):
                if args.quick:
                    bench(seconds, repeats=2, **kwargs)
                else:
                    bench(seconds, **kwargs)
        for name, plugin in extra.items():
            if args.which in (name, "all"):
                bench = plugin.load() if hasattr(plugin, "load") else plugin
                bench(seconds, repeats=2 if args.quick else 5, quick=args.quick, **kwargs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
