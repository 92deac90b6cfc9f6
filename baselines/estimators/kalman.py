"""A Kalman filter on ``theta = [A, B]`` of the bilinear model (:mod:`baselines.estimators.base`)
as a random walk, on filterpy (:class:`KalmanRandomWalk`), and ``n`` of them stacked for a
:class:`baselines.estimators.rows.RowBatch` (:class:`_KalmanRows`, filterpy's operations
replayed on every row at once)."""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

from baselines.estimators.base import _check_positive, _Estimator, theta_to_kd

__all__ = ["KalmanRandomWalk"]


class KalmanRandomWalk(_Estimator):
    """Kalman filter on ``theta`` as a random walk (``filterpy.kalman.KalmanFilter``)::

        theta_{k+1} = theta_k + w_k,  w ~ N(0, q I);   y_k = phi_k theta_k + v_k,  v ~ N(0, r)

    in normalised units; ``P`` is capped at trace ``p_max`` so it stays bounded without
    excitation. One stream (no batch).

    Parameters
    ----------
    dt : float
        Sample period, s.
    q : float
        Process noise of the parameters per tick (normalised units).
    r : float
        Measurement noise variance of ``y`` (normalised units).
    p0, p_max : float
        Initial covariance ``p0 I`` and the cap on its trace.
    """

    def __init__(
        self,
        dt: float,
        q: float = 2e-3,
        r: float = 0.5,
        p0: float = 1e3,
        p_max: float = 1e4,
        displacement_scale_m: float = 1e-5,
        force_scale_n: float = 1e-2,
        theta0: tuple[float, float] | None = None,
    ):
        for name, v in (
            ("dt", dt),
            ("q", q),
            ("r", r),
            ("p0", p0),
            ("p_max", p_max),
            ("displacement_scale_m", displacement_scale_m),
            ("force_scale_n", force_scale_n),
        ):
            _check_positive(name, v)
        self.dt = float(dt)
        self.q, self.r, self.p0, self.p_max = float(q), float(r), float(p0), float(p_max)
        self.d_s, self.f_s = float(displacement_scale_m), float(force_scale_n)
        self._theta0 = (
            np.zeros(2) if theta0 is None else np.asarray(theta0, float) * self.d_s / self.f_s
        )
        self.batch_shape = ()
        self.reset()

    def reset(self) -> None:
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.x = self._theta0.reshape(2, 1).copy()
        kf.F = np.eye(2)
        kf.Q = self.q * np.eye(2)
        kf.R = np.array([[self.r]])
        kf.P = self.p0 * np.eye(2)
        self.kf = kf
        self._d_prev = 0.0
        self._f_prev = 0.0
        self.error = np.zeros(())
        self.forgetting = np.ones(())
        self.n_updates = 0
        self.n_skipped = 0
        self._stale = False

    def update(self, delta, force):
        """One tick (m, N). A non-finite sample is skipped (counted in ``n_skipped``) and the
        next one only refills the regressor's previous value."""
        delta, force = float(delta), float(force)
        if not (np.isfinite(delta) and np.isfinite(force)):
            self.n_skipped += 1
            self._stale = True
            return self.stiffness
        if self._stale:
            self._d_prev, self._f_prev, self._stale = delta, force, False
            return self.stiffness
        # phi_k = [d_k, d_{k-1}] / d_s ;  y_k = (F_k + F_{k-1}) / F_s
        phi = np.array([[delta, self._d_prev]]) / self.d_s
        y = (force + self._f_prev) / self.f_s
        self._d_prev, self._f_prev = delta, force
        # predict: theta_{k+1|k} = theta_k, P += Q
        self.kf.predict()
        trace = np.trace(self.kf.P)
        if trace > self.p_max:
            self.kf.P *= self.p_max / trace
        # update with the time-varying measurement row H = phi_k
        self.kf.update(np.array([[y]]), H=phi)
        self.error = np.asarray(float(self.kf.y[0, 0]) * self.f_s)
        self.n_updates += 1
        return self.stiffness

    @property
    def theta(self) -> np.ndarray:
        return self.kf.x[:, 0] * (self.f_s / self.d_s)

    @property
    def covariance(self) -> np.ndarray:
        return self.kf.P

    @property
    def stiffness_variance(self) -> np.ndarray:
        """``w^T P w`` in (N/m)^2 (``P`` of the filter, mapped to SI)."""
        w = np.array([0.5, 0.5])
        return np.asarray((self.f_s / self.d_s) ** 2 * w @ self.kf.P @ w)


#: the filterpy release whose ``KalmanFilter.predict``/``update`` :class:`_KalmanRows` replays
#: (constraints.txt's pin); with another one a Kalman estimator does not join a RowBatch
_KALMAN_ROWS_FILTERPY = "1.4.5"


class _KalmanRows:
    """``n`` :class:`KalmanRandomWalk` filters of one setting as stacked arrays, for
    :class:`RowBatch`: each tick runs ``filterpy.kalman.KalmanFilter.predict`` and ``update``
    (filterpy 1.4.5, ``F = I``, no control input, ``alpha = 1``) operation for operation on
    every row at once, with ``np.matmul`` over the stack where filterpy calls ``np.dot`` on
    one filter's matrices and ``np.linalg.inv`` of the stacked ``S``. Each stacked product
    is its row's own 2x2 (or smaller) product, so a row equals its filterpy filter bit for
    bit (``tests/leaderboard/test_batched_eval.py::test_kalman_row_batch_equals_filterpy_on_a_closed_loop_episode``
    checks it on a recorded closed-loop ``adaptive_kf`` episode)."""

    def __init__(self, est: KalmanRandomWalk, n: int):
        self.dt, self.d_s, self.f_s, self.p_max = est.dt, est.d_s, est.f_s, est.p_max
        self.batch_shape = (n,)
        kf = est.kf
        self._x0 = np.array(est._theta0.reshape(2, 1))
        self._p0 = est.p0 * np.eye(2)
        self.F, self.Q, self.R = np.array(kf.F), np.array(kf.Q), np.array(kf.R)
        self._I = np.eye(2)
        self.reset()

    def reset(self) -> None:
        n = self.batch_shape[0]
        self.x = np.broadcast_to(self._x0, (n, 2, 1)).copy()
        self.P = np.broadcast_to(self._p0, (n, 2, 2)).copy()
        self._d_prev = np.zeros(n)
        self._f_prev = np.zeros(n)
        self.error = np.zeros(n)
        self.n_updates = np.zeros(n, dtype=int)
        self.n_skipped = np.zeros(n, dtype=int)
        self._stale = np.zeros(n, dtype=bool)

    def reset_row(self, i: int) -> None:
        self.x[i], self.P[i] = self._x0, self._p0
        self._d_prev[i] = self._f_prev[i] = self.error[i] = 0.0
        self.n_updates[i] = self.n_skipped[i] = 0
        self._stale[i] = False

    def update(self, delta: np.ndarray, force: np.ndarray) -> None:
        """One tick of every row (m, N; shape (n,)); :meth:`KalmanRandomWalk.update` per row:
        a non-finite sample is skipped, the next one only refills the previous value."""
        mm, tr = np.matmul, (lambda a: np.swapaxes(a, -1, -2))
        good = np.isfinite(delta) & np.isfinite(force)
        run = good & ~self._stale
        d, f = np.where(good, delta, 0.0), np.where(good, force, 0.0)
        # phi_k = [d_k, d_{k-1}] / d_s ;  y_k = (F_k + F_{k-1}) / F_s
        H = (np.stack((d, self._d_prev), axis=-1) / self.d_s)[:, None, :]
        z = ((f + self._f_prev) / self.f_s)[:, None, None]
        # predict: x = F x ;  P = alpha^2 F P F' + Q   (theta_{k+1|k} = theta_k, P += Q)
        x = mm(self.F, self.x)
        P = 1.0 * mm(mm(self.F, self.P), self.F.T) + self.Q
        # the cap on P's trace (KalmanRandomWalk.update)
        trace = np.trace(P, axis1=-2, axis2=-1)
        capped = trace > self.p_max
        P = np.where(capped[:, None, None], P * (self.p_max / trace)[:, None, None], P)
        # update with H = phi_k: y = z - H x ;  S = H P H' + R ;  K = P H' S^-1
        y = z - mm(H, x)
        pht = mm(P, tr(H))
        S = mm(H, pht) + self.R
        K = mm(pht, np.linalg.inv(S))
        x = x + mm(K, y)
        # P = (I - K H) P (I - K H)' + K R K'   (Joseph form)
        ikh = self._I - mm(K, H)
        P = mm(mm(ikh, P), tr(ikh)) + mm(mm(K, self.R), tr(K))
        self.x = np.where(run[:, None, None], x, self.x)
        self.P = np.where(run[:, None, None], P, self.P)
        self.error = np.where(run, y[:, 0, 0] * self.f_s, self.error)
        self.n_updates = self.n_updates + run
        self.n_skipped = self.n_skipped + ~good
        self._d_prev = np.where(good, d, self._d_prev)
        self._f_prev = np.where(good, f, self._f_prev)
        self._stale = ~good

    @property
    def stiffness(self) -> np.ndarray:
        return theta_to_kd(self.x[:, :, 0] * (self.f_s / self.d_s), self.dt)[0]

    @property
    def damping(self) -> np.ndarray:
        return theta_to_kd(self.x[:, :, 0] * (self.f_s / self.d_s), self.dt)[1]

    @property
    def stiffness_variance(self) -> np.ndarray:
        """Every row's :attr:`KalmanRandomWalk.stiffness_variance`, (N/m)^2, shape (n,)."""
        w = np.array([0.5, 0.5])
        return (self.f_s / self.d_s) ** 2 * np.einsum("i,nij,j->n", w, self.P, w)
