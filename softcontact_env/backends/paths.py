"""The step paths and the one place that chooses among them.

A step runs on one of these paths, all giving the same numbers bit for bit (each fast path
has an ``==`` test against ``"reference"``); :func:`choose_step_path` picks it, once, at
construction (``step_path="auto"``, the default) or checks the one asked for:

* ``"reference"``: the batched loop, tick by tick over the N environments in numpy
  (:meth:`~softcontact_env.backends.base.Backend._ticks`,
  :meth:`~softcontact_env.backends.base.Backend._finish_step`): what every fast path is
  checked against, and ``"auto"`` beyond ``ROWS_MAX`` environments or where the command
  latency is shorter than the step;
* ``"float"``: N = 1, the robot and the contact in plain floats, the rest once per step
  (:mod:`softcontact_env.backends.float_step`): ``"auto"`` at N = 1 where the compiled step
  cannot run;
* ``"compiled"``: the numba kernels (:mod:`softcontact_env.backends.compiled`,
  :mod:`softcontact_env.kernels`): the whole step of the reduced robot's N <= ``ROWS_MAX``
  environments in one call (each row its single environment's numbers), or the PyBullet
  arm's ticks and then the compiled rest of the step.
"""

from __future__ import annotations

__all__ = ["STEP_PATHS", "choose_step_path", "compiled_unusable"]

#: the values of the backends' ``step_path`` option
STEP_PATHS = ("auto", "reference", "float", "compiled")

#: the compiled step's checks of numba's BLAS against numpy's, by FIR shapes
_BLAS_CHECKS: dict[tuple, bool] = {}


def compiled_unusable(backend) -> str | None:
    """Why the compiled step of ``backend`` (a :class:`~softcontact_env.backends.base.Backend`)
    cannot reproduce the batched loop here, or None where it can: numba importable, a step of
    at most 128 ticks and a tissue of at most 128 depth terms (numpy's pairwise sums,
    reproduced up to 128 terms) and numba's BLAS giving numpy's bits on the step's two FIR
    products."""
    if backend.ticks > 128:
        return f"a step of {backend.ticks} ticks (numpy's sums reproduced up to 128)"
    terms = len(backend.physics.tissue._terms[0])
    if terms > 128:
        return f"a tissue of {terms} depth terms (numpy's sums reproduced up to 128)"
    try:
        from softcontact_env.kernels import blas_agrees, notice_if_cold
    except ImportError:
        return "numba missing"
    notice_if_cold(backend.name)  # one line on stderr when numba's cache is cold
    lp, bp = backend.physics.control_filter, backend.physics.probe_filter
    rows = -(-backend.ticks // 8) * 8
    key = (rows, lp._h.tobytes(), bp._H.shape, bp._H.tobytes())
    if key not in _BLAS_CHECKS:
        _BLAS_CHECKS[key] = blas_agrees(rows, lp._h, bp._H)
    if not _BLAS_CHECKS[key]:
        return "numba's BLAS does not sum as numpy's on the step's FIR products"
    return None


def choose_step_path(backend, requested: str = "auto") -> tuple[str, str]:
    """The step path of ``backend`` for the option ``step_path=requested`` (one of
    :data:`STEP_PATHS`), and the reason, e.g. ``("compiled", "compiled: numba available,
    N=1")``. ``"auto"`` takes the fastest path that runs here; a path asked for that cannot
    run raises ``ValueError`` saying why."""
    if requested not in STEP_PATHS:
        raise ValueError(f"step_path={requested!r}: must be one of {STEP_PATHS}")
    if backend.scenario.task.passes != 1:
        # the fast paths run one pass; the batched loop runs both (Backend.lateral_distance)
        if requested in ("float", "compiled"):
            raise ValueError(f"step_path={requested!r}: task.passes=2 runs the batched loop only")
        return "reference", "reference: task.passes=2 (the fast paths run one pass)"
    n, L, T, rows_max = backend.n_envs, backend.latency, backend.ticks, backend.ROWS_MAX
    if requested == "reference":
        return "reference", "reference: requested (the batched numpy loop)"
    covers = L >= T
    short = f"the command latency ({L} ticks) is shorter than the step ({T} ticks)"
    if requested == "float":
        if n != 1 or not covers:
            why = f"N={n} (it steps one environment)" if n != 1 else short
            raise ValueError(f"step_path='float': {why}")
        return "float", "float: requested, N=1"
    why_not = compiled_unusable(backend)
    if requested == "compiled":
        if why_not is not None:
            raise ValueError(f"step_path='compiled': {why_not}")
        if not covers:
            raise ValueError(f"step_path='compiled': {short}")
        if n > 1 and rows_max <= 1:
            raise ValueError(f"step_path='compiled': N={n} ({backend.name} compiles N = 1 only)")
        return "compiled", f"compiled: requested, numba available, N={n}"
    # auto
    if why_not is None and covers and n <= rows_max:
        more = "" if n == 1 else f" <= ROWS_MAX={rows_max}"
        return "compiled", f"compiled: numba available, N={n}{more}"
    if n == 1 and covers:
        return "float", f"float: {why_not}, N=1"
    if not covers:
        why = short
    elif n > rows_max:
        why = f"N={n} > ROWS_MAX={rows_max}"
    else:
        why = why_not
    return "reference", f"reference: {why}"
