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
(about 10-25 s, see docs/performance.md), later processes load them.

Modules, by job: :mod:`~softcontact_env.kernels.law` (the contact law, :func:`pairwise_sum`),
:mod:`~softcontact_env.kernels.step` (the reduced step, :func:`finish_step`,
:func:`blas_agrees`), :mod:`~softcontact_env.kernels.arm` (the PyBullet arm's tick),
:mod:`~softcontact_env.kernels.args` (the argument bundles :class:`StepConsts` and
:class:`StepRows`).
"""

from softcontact_env.kernels.args import StepConsts, StepRows
from softcontact_env.kernels.arm import contact_one, resolved_rate, resolved_rate_into
from softcontact_env.kernels.law import LAW_CODES, _law, _modulus_at, pairwise_sum
from softcontact_env.kernels.step import blas_agrees, finish_step, reduced_step, reduced_step_rows

__all__ = [
    "LAW_CODES",
    "StepConsts",
    "StepRows",
    "blas_agrees",
    "contact_one",
    "finish_step",
    "pairwise_sum",
    "reduced_step",
    "reduced_step_rows",
    "resolved_rate",
    "resolved_rate_into",
    "_law",
    "_modulus_at",
]
