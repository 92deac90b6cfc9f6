"""What every estimator shares: the discrete model, its two outputs and the input checks.

The model is the bilinear (Tustin) transform of ``F = K d + D d'`` at the tick ``T = dt`` (s),

    F_k + F_{k-1} = A d_k + B d_{k-1},   A = (2D + T K) / T,   B = (-2D + T K) / T
    =>  K = (A + B) / 2,   D = T (A - B) / 4

in regressor form ``y_k = phi_k theta`` with ``phi_k = [d_k, d_{k-1}]`` (m), ``y_k = F_k +
F_{k-1}`` (N) and ``theta = [A, B]`` (N/m): :func:`theta_to_kd` maps ``theta`` to ``K`` and
``D``, and :class:`_Estimator` gives every estimator its ``stiffness`` and ``damping`` from
its ``theta``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["theta_to_kd", "scale_to_tool"]


def theta_to_kd(theta: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``K = (A + B) / 2`` (N/m) and ``D = T (A - B) / 4`` (N s/m) from ``theta = [A, B]``."""
    a, b = theta[..., 0], theta[..., 1]
    return (a + b) / 2.0, dt * (a - b) / 4.0


def scale_to_tool(stiffness_probe_n_per_m, tool_radius_m: float, probe_radius_m: float):
    """The paper's scaling of the probe's stiffness to the tool: ``K_tool = (R / r) K_probe``
    (exact for the linear law; for Hertz the ratio is ``sqrt(R / r)`` at equal depth)."""
    _check_positive("tool_radius_m", tool_radius_m)
    _check_positive("probe_radius_m", probe_radius_m)
    return np.asarray(stiffness_probe_n_per_m) * (tool_radius_m / probe_radius_m)


def _check_positive(name: str, value: float) -> None:
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )
    if not (number and np.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value!r}: must be a finite number > 0")


def _compiled_ticks() -> bool:
    """The switch ``baselines.estimators.COMPILED_TICKS``, read when called: the package's
    attribute is the one switch, so that setting it there (``leaderboard.timing``, the
    tests' ``monkeypatch``) reaches every module of the package."""
    import baselines.estimators as package

    return bool(package.COMPILED_TICKS)


class _Estimator:
    """``K`` and ``D`` from ``theta = [A, B]`` (every estimator here defines ``theta``, SI)."""

    dt: float

    @property
    def stiffness(self) -> np.ndarray:
        """Estimated probe stiffness ``K = (A + B) / 2`` (N/m)."""
        return np.asarray(theta_to_kd(self.theta, self.dt)[0])

    @property
    def damping(self) -> np.ndarray:
        """Estimated probe damping ``D = T (A - B) / 4`` (N s/m)."""
        return np.asarray(theta_to_kd(self.theta, self.dt)[1])

    def update_ticks(self, delta, force) -> float:
        """``update`` on each tick of a step in turn (``delta`` (m), ``force`` (N): equal-length
        sequences; ``ValueError`` before any update otherwise); returns the largest
        ``|error|`` of the step (N), NaN residuals ignored (Python's ``max``)."""
        _check_ticks(delta, force)
        worst = 0.0
        for d, f in zip(delta, force, strict=True):
            self.update(d, f)
            worst = max(worst, abs(float(self.error)))
        return worst


def _check_ticks(delta, force) -> None:
    """``ValueError`` naming both lengths unless a step's ``delta`` and ``force`` have as many
    samples (checked before any update, so nothing is half done)."""
    nd, nf = np.size(delta), np.size(force)
    if nd != nf:
        raise ValueError(
            f"delta has {nd} samples and force {nf}: a step's samples must be equal in number"
        )
