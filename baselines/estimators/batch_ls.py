"""Least squares of the bilinear model (:mod:`baselines.estimators.base`) over a sliding
window, or over a whole record (:meth:`BatchLeastSquares.fit`): the paper's ground-truth
method."""

from __future__ import annotations

from collections import deque

import numpy as np

from baselines.estimators.base import _check_positive, _Estimator, theta_to_kd

__all__ = ["BatchLeastSquares"]


class BatchLeastSquares(_Estimator):
    """Least squares over a sliding window of ``window`` samples -- the paper's ground-truth
    method (least squares on a recorded cyclic-indentation record).

    ``update`` stores a sample and refits every ``refit_every`` ticks; :meth:`fit` fits a
    whole record at once. With a rank-deficient window (no excitation) the last estimate is
    kept. Non-finite samples are counted in ``n_skipped`` and the regressor rows that touch
    them left out of the fit.
    """

    def __init__(self, dt: float, window: int = 500, refit_every: int = 20):
        _check_positive("dt", dt)
        if not (isinstance(window, int) and window >= 3):
            raise ValueError(f"window={window!r}: must be an integer >= 3")
        if not (isinstance(refit_every, int) and refit_every >= 1):
            raise ValueError(f"refit_every={refit_every!r}: must be an integer >= 1")
        self.dt = float(dt)
        self.window = window
        self.refit_every = refit_every
        self.batch_shape = ()
        self.reset()

    def reset(self) -> None:
        self._d = deque(maxlen=self.window + 1)
        self._f = deque(maxlen=self.window + 1)
        self._theta = np.zeros(2)
        self._cov = np.full((2, 2), np.inf)
        self.error = np.zeros(())
        self.forgetting = np.ones(())
        self.n_updates = 0
        self.n_skipped = 0

    @staticmethod
    def regress(delta: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The regressor rows ``[d_k, d_{k-1}]`` and targets ``F_k + F_{k-1}`` of a record."""
        d = np.asarray(delta, dtype=float)
        f = np.asarray(force, dtype=float)
        # phi_k = [d_k, d_{k-1}] ;  y_k = F_k + F_{k-1}   (the rows k = 1 .. N-1)
        return np.column_stack((d[1:], d[:-1])), f[1:] + f[:-1]

    @classmethod
    def fit(cls, delta: np.ndarray, force: np.ndarray, dt: float) -> dict[str, float]:
        """Least-squares ``K`` (N/m), ``D`` (N s/m), ``theta`` and its covariance on a record."""
        phi, y = cls.regress(delta, force)
        # theta = argmin |y - phi theta|^2
        theta, *_ = np.linalg.lstsq(phi, y, rcond=None)
        resid = y - phi @ theta
        dof = max(len(y) - 2, 1)
        # cov(theta) = (phi^T phi)^+ |y - phi theta|^2 / (N - 2)
        cov = np.linalg.pinv(phi.T @ phi) * (resid @ resid) / dof
        k, d = theta_to_kd(theta, dt)
        w = np.array([0.5, 0.5])
        return {
            "stiffness": float(k),
            "damping": float(d),
            "theta": theta,
            "covariance": cov,
            "stiffness_std": float(np.sqrt(max(w @ cov @ w, 0.0))),
        }

    def update(self, delta, force):
        delta, force = float(delta), float(force)
        if not (np.isfinite(delta) and np.isfinite(force)):
            self.n_skipped += 1
            delta = force = float("nan")  # kept in the window so that pairs stay consecutive
        self._d.append(delta)
        self._f.append(force)
        self.n_updates += 1
        if len(self._d) >= 3 and self.n_updates % self.refit_every == 0:
            phi, y = self.regress(np.array(self._d), np.array(self._f))
            good = np.all(np.isfinite(phi), axis=1) & np.isfinite(y)
            phi, y = phi[good], y[good]
            if len(y) >= 2 and np.linalg.matrix_rank(phi) == 2:
                # theta = argmin |y - phi theta|^2 over the window's good rows
                theta, *_ = np.linalg.lstsq(phi, y, rcond=None)
                resid = y - phi @ theta
                # cov(theta) = (phi^T phi)^+ |y - phi theta|^2 / (N - 2)
                cov = np.linalg.pinv(phi.T @ phi) * (resid @ resid) / max(len(y) - 2, 1)
                self._theta, self._cov = theta, cov
                self.error = np.asarray(float(y[-1] - phi[-1] @ self._theta))
        return self.stiffness

    @property
    def theta(self) -> np.ndarray:
        return self._theta

    @property
    def covariance(self) -> np.ndarray:
        return self._cov

    @property
    def stiffness_variance(self) -> np.ndarray:
        w = np.array([0.5, 0.5])
        v = w @ self._cov @ w
        return np.asarray(v if np.isfinite(v) else 1e12)
