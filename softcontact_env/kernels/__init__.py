"""The compiled steps, in numba: bit for bit the batched loop. A leaf of the package.

``step_path="compiled"`` (:mod:`softcontact_env.backends.compiled`) hands a decision step of
the reduced robot's N environments (a command latency that covers the step) to
:func:`reduced_step_rows` (each row :func:`reduced_step`): the 2nd-order robot and the
contact law tick by tick, the sensor model, the control low-pass, the admittance law, the
probe band-pass, the step's bookkeeping, reward and observation, in one call; the PyBullet
arm runs its own ticks (with :func:`resolved_rate_into` and :func:`contact_one`) and then
:func:`finish_step`. Every operation is the one of the batched loop (``Backend._ticks`` and
``_finish_step``), in its rounding order:

* element-wise arithmetic is IEEE double, compiled without fast-math (no reassociation, no
  fused multiply-add), ``sqrt`` correctly rounded, ``rint`` half to even as numpy's;
* numpy's sums of fewer than 129 terms are reproduced term for term (:func:`pairwise_sum`,
  numpy's ``pairwise_sum``);
* the two FIR products go through BLAS as in the batched loop: numba's ``np.dot`` calls the
  ``dgemv`` / ``dgemm`` of scipy's BLAS on matrices of the same shapes (the low-pass windows
  padded to a multiple of 8 rows, as :meth:`~softcontact_env.physics.filters.StreamingFIR.run_block`
  does), which sum as numpy's OpenBLAS does. :func:`blas_agrees` checks this on the shapes in
  use before the compiled step is taken (else the plain-float step runs).

The kernels are cached on disk (``cache=True``): the first use on a machine compiles them
(about 10-25 s, see docs/performance.md), later processes load them. The first compiled step of a
process prints one line on stderr, :data:`COMPILE_NOTICE`, when the cache is cold
(:func:`notice_if_cold`).

Modules, by job: :mod:`~softcontact_env.kernels.law` (the contact law, :func:`pairwise_sum`),
:mod:`~softcontact_env.kernels.step` (the reduced step, :func:`finish_step`,
:func:`blas_agrees`), :mod:`~softcontact_env.kernels.arm` (the PyBullet arm's tick),
:mod:`~softcontact_env.kernels.args` (the argument bundles :class:`StepConsts` and
:class:`StepRows`).
"""

import sys
from typing import Any

from softcontact_env.kernels.args import StepConsts, StepRows
from softcontact_env.kernels.arm import contact_one, resolved_rate, resolved_rate_into
from softcontact_env.kernels.law import LAW_CODES, _law, _modulus_at, pairwise_sum
from softcontact_env.kernels.step import (
    _dot,
    _dot2,
    blas_agrees,
    finish_step,
    reduced_step,
    reduced_step_rows,
)

#: the one line on stderr when numba's on-disk cache is cold (:func:`notice_if_cold`)
COMPILE_NOTICE = "softcontact: compiling kernels (first use, ~20 s)"
#: the kernels each backend's first compiled step calls (the others are inlined into them)
ENTRY_KERNELS: dict[str, tuple[Any, ...]] = {
    "reduced": (reduced_step_rows, finish_step, _dot, _dot2),
    "pybullet": (finish_step, resolved_rate, resolved_rate_into, contact_one, _dot, _dot2),
}


def cache_is_cold(backend: str = "reduced") -> bool:
    """Whether numba's on-disk cache lacks a valid entry for one of ``backend``'s entry
    kernels (:data:`ENTRY_KERNELS`: this process will compile it on first use). An unreadable
    cache counts as warm: the notice is a courtesy, never an error."""
    try:
        for kernel in ENTRY_KERNELS[backend]:
            if kernel.signatures:
                continue  # compiled or loaded in this process already
            # the index is empty when missing or stale (numba checks the source's stamp)
            if not kernel._cache._cache_file._load_index():
                return True
    except Exception:
        return False
    return False


_noticed = False


def notice_if_cold(backend: str = "reduced", stream=None) -> bool:
    """Print :data:`COMPILE_NOTICE` on stderr (or ``stream``), once per process, when
    :func:`cache_is_cold` for ``backend``; returns whether it printed. The step path's choice
    (:func:`softcontact_env.backends.paths.compiled_unusable`) calls it before the first
    compiled call."""
    global _noticed
    if _noticed or not cache_is_cold(backend):
        return False
    _noticed = True
    print(COMPILE_NOTICE, file=sys.stderr if stream is None else stream, flush=True)
    return True


__all__ = [
    "COMPILE_NOTICE",
    "ENTRY_KERNELS",
    "LAW_CODES",
    "StepConsts",
    "StepRows",
    "blas_agrees",
    "cache_is_cold",
    "contact_one",
    "finish_step",
    "notice_if_cold",
    "pairwise_sum",
    "reduced_step",
    "reduced_step_rows",
    "resolved_rate",
    "resolved_rate_into",
    "_law",
    "_modulus_at",
]
