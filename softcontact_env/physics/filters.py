"""Streaming FIR filters for the probe and control channels.

Designed with :func:`scipy.signal.firwin` and run tick by tick on a batch with a doubled ring
buffer: every sample is written twice, ``L`` apart, so the last ``L`` samples are always one
contiguous window and each tick costs one matrix-vector product (a ``lfilter`` call per tick
costs ~70x more at N = 1024). The output equals ``scipy.signal.lfilter(taps, 1, x)``.

The batch is padded to a multiple of 8 rows so the BLAS kernel treats every row the same
way: a batch of N then gives bit-identical outputs to N single filters.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = ["StreamingFIR", "bandpass_taps", "lowpass_taps"]

_ROW_ALIGN = 8


def bandpass_taps(numtaps: int, band_hz: tuple[float, float], fs_hz: float) -> np.ndarray:
    """Linear-phase band-pass (``firwin``, Hamming window) with pass band ``band_hz`` and an
    exact null at DC.

    ``firwin`` alone leaves the DC gain of a 201-tap 8-18 Hz design at -41 dB, so a 5 N
    contact force leaks ~0.045 N into the probe channel -- ten times the probe's own 20 Hz
    response -- and biases the stiffness fit several-fold. Subtracting the taps' mean makes their sum
    zero: constants and, the filter being symmetric, ramps are rejected exactly, and 0.5 Hz
    drops from -39 to -53 dB; the band itself is unchanged (< 0.1 dB).
    """
    taps = signal.firwin(numtaps, list(band_hz), pass_zero=False, fs=fs_hz)
    return taps - taps.mean()


def lowpass_taps(numtaps: int, cutoff_hz: float, fs_hz: float) -> np.ndarray:
    """Linear-phase low-pass (Hamming window) with cut-off ``cutoff_hz``."""
    return signal.firwin(numtaps, cutoff_hz, fs=fs_hz)


def _toeplitz(taps: np.ndarray, block: int) -> np.ndarray:
    """``H`` (L - 1 + block, block) with ``[last L - 1 samples | block] @ H`` the block's FIR
    outputs: ``H[t + m, t] = h[L - 1 - m]``, column t the reversed taps shifted down by t."""
    L = taps.size
    h = np.zeros((L - 1 + block, block))
    for t in range(block):
        h[t : t + L, t] = taps[::-1]
    return h


class _FIR:
    """What every FIR bank here shares: validated taps, group delay, gain bound."""

    def __init__(self, taps: np.ndarray, n_envs: int, channels: int, fs_hz: float):
        taps = np.asarray(taps, dtype=float)
        if taps.ndim != 1 or taps.size < 1:
            raise ValueError(f"taps.shape={taps.shape}: must be a non-empty 1-D array")
        if n_envs < 1 or channels < 1:
            raise ValueError(f"n_envs={n_envs}, channels={channels}: must be >= 1")
        self.taps = taps
        self.n_envs = n_envs
        self.channels = channels
        self.fs_hz = fs_hz
        self._L = taps.size

    @property
    def group_delay_s(self) -> float:
        """Group delay of the linear-phase filter, ``(L - 1) / (2 fs)``, s."""
        return (self._L - 1) / 2.0 / self.fs_hz

    @property
    def gain_bound(self) -> float:
        """``sum |h|``: the largest ratio |output| / max |input|."""
        return float(np.abs(self.taps).sum())


class StreamingFIR(_FIR):
    """A bank of identical FIR filters over ``channels x n_envs`` signals, run one tick at a time.

    Parameters
    ----------
    taps : array, shape (L,)
        Filter coefficients ``h`` (``y_k = sum_j h_j x_{k-j}``).
    n_envs : int
    channels : int
        Signals per environment sharing the filter (e.g. probe displacement and force).
    fs_hz : float
        Sample rate, Hz (for :attr:`group_delay_s`).
    """

    def __init__(self, taps: np.ndarray, n_envs: int, channels: int = 1, fs_hz: float = 1000.0):
        super().__init__(taps, n_envs, channels, fs_hz)
        taps = self.taps
        self._rows = -(-n_envs // _ROW_ALIGN) * _ROW_ALIGN
        # window w[k] = x_{t-L+1+k}, so y = w @ h[::-1]
        self._h = np.ascontiguousarray(taps[::-1])
        self._buf = np.zeros((channels, self._rows, 2 * self._L))
        # one 2-D view, so each tick is a single BLAS gemv over all channels
        self._flat = self._buf.reshape(channels * self._rows, 2 * self._L)
        self._pos = 0

    def reset(self, initial: np.ndarray | float = 0.0, env: int | None = None) -> None:
        """Fill the history with ``initial`` (shape (channels, N) or scalar) as if it had always
        been the input (``lfilter``'s steady-state start); only row ``env`` if given."""
        if env is None:
            vals = np.broadcast_to(np.asarray(initial, dtype=float), (self.channels, self.n_envs))
            self._buf[:, : self.n_envs, :] = vals[..., None]
        else:
            vals = np.broadcast_to(np.asarray(initial, dtype=float), (self.channels,))
            self._buf[:, env, :] = vals[:, None]

    def step(self, x: np.ndarray) -> np.ndarray:
        """Push one sample per signal, shape (channels, N); return the outputs, same shape."""
        p = self._pos = (self._pos + 1) % self._L
        b = self._buf
        b[:, : self.n_envs, p] = x
        b[:, : self.n_envs, p + self._L] = x
        # y = sum_j h_j x_{t-j}: one contiguous window times the reversed taps
        y = self._flat[:, p + 1 : p + 1 + self._L] @ self._h
        return y.reshape(self.channels, self._rows)[:, : self.n_envs]

    def _window_index(self, t: int) -> np.ndarray:
        """Indices into the flattened ``[last L - 1 samples | block]`` of every signal that
        give the T windows of each as rows, padded to a multiple of 8 rows (cached per T)."""
        cache = self.__dict__.setdefault("_window_cache", {})
        if t not in cache:
            L, rows = self._L, self.channels * self.n_envs * t
            r = np.arange(rows)
            start = (r // t) * (L - 1 + t) + r % t
            index = np.zeros((-(-rows // _ROW_ALIGN) * _ROW_ALIGN, L), dtype=np.intp)
            index[:rows] = start[:, None] + np.arange(L)[None, :]
            cache[t] = index
        return cache[t]

    def run_block(self, x: np.ndarray) -> np.ndarray:
        """Push T samples per signal at once, ``x`` shape (channels, N, T); returns the T
        outputs, same shape -- what T calls of :meth:`step` return, bit for bit, for a block
        known in full before it is filtered: the T windows of the samples become the rows of
        one matrix, padded like the ring to a multiple of 8 rows, so each goes through the
        BLAS kernel that :meth:`step` uses (a banded Toeplitz product sums in another order)."""
        x = np.asarray(x, dtype=float)
        L, n, p = self._L, self.n_envs, self._pos
        t = x.shape[-1]
        b = self._buf
        # the last L - 1 samples, oldest first, then the block: y[t] = seq[t : t + L] @ h
        seq = np.concatenate((b[:, :n, p + 2 : p + 1 + L], x), axis=-1)
        rows = self.channels * n * t
        y = (seq.reshape(-1)[self._window_index(t)] @ self._h)[:rows].reshape(self.channels, n, t)
        # the ring holds the last L samples at positions p + 1 .. p + t (mod L), twice
        keep = min(t, L)
        cache = self.__dict__.setdefault("_ring_cache", {})
        pos = cache.get((p, t))
        if pos is None:
            pos = cache[p, t] = (p + 1 + np.arange(t - keep, t)) % L
        b[:, :n, pos] = x[..., t - keep :]
        b[:, :n, pos + L] = x[..., t - keep :]
        self._pos = (p + t) % L
        return y


class BlockFIR(_FIR):
    """A bank of identical FIR filters run a block of T samples at a time, with state.

    For a signal whose block is known only after it has been produced (the probe channel,
    which nothing inside the step feeds back on), filtering T samples at once is a single
    matrix product per 64 rows against the banded Toeplitz matrix of the taps::

        y[t] = sum_j h_j x[t - j]   for t = 0..T-1   ==   [history | block] @ H

    reading the data once per block instead of once per tick (~3x faster than
    :class:`StreamingFIR` at N = 1024). Rows are processed in fixed chunks of 64 so every row
    goes through the same BLAS code path: a batch of N gives bit-identical outputs to N single
    filters. The output equals ``scipy.signal.lfilter(taps, 1, x, zi=...)`` run block by block.

    Parameters
    ----------
    taps : array, shape (L,)
    n_envs, channels : int
    block : int
        Samples per call, T.
    fs_hz : float
        Sample rate, Hz (for :attr:`group_delay_s`).
    chunk : int or None
        Rows per matrix product (default 64); None: all rows in one product, fastest for a
        single environment, which then has no batch to agree with bit for bit.
    """

    CHUNK = 64

    def __init__(
        self,
        taps: np.ndarray,
        n_envs: int,
        channels: int = 1,
        block: int = 20,
        fs_hz: float = 1000.0,
        chunk: int | None = CHUNK,
    ):
        super().__init__(taps, n_envs, channels, fs_hz)
        if block < 1:
            raise ValueError(f"block={block}: must be >= 1")
        if chunk is not None and chunk < 1:
            raise ValueError(f"chunk={chunk}: must be >= 1 or None")
        taps, L = self.taps, self._L
        self.block = block
        self._chunk = chunk
        self._rows = n_envs if chunk is None else -(-n_envs // chunk) * chunk
        self._H = _toeplitz(taps, block)
        # room for many blocks after the history, so the history is moved back only once
        # every `_blocks` calls instead of on every call
        self._blocks = 16
        width = L - 1 + self._blocks * block
        self._x = np.zeros((channels, self._rows, width))
        self._flat = self._x.reshape(channels * self._rows, width)
        self._start = 0
        self._y = np.zeros((channels * self._rows, block))

    def reset(self, initial: np.ndarray | float = 0.0, env: int | None = None) -> None:
        """History as if the input had always been ``initial`` ((channels,) or scalar)."""
        vals = np.broadcast_to(np.asarray(initial, dtype=float), (self.channels,))
        hist = slice(self._start, self._start + self._L - 1)
        if env is None:
            self._x[:, :, hist] = vals[:, None, None]
        else:
            self._x[:, env, hist] = vals[:, None]

    def run(self, x: np.ndarray) -> np.ndarray:
        """Filter one block per signal, ``x`` shape (channels, N, T); returns the same shape."""
        L, T, n = self._L, self.block, self.n_envs
        if self._start + L - 1 + T > self._x.shape[2]:
            # out of room: move the history back to the front
            hist = self._x[:, :, self._start : self._start + L - 1].copy()
            self._x[:, :, : L - 1] = hist
            self._start = 0
        a = self._start
        self._x[:, :n, a + L - 1 : a + L - 1 + T] = x
        window = self._flat[:, a : a + L - 1 + T]
        if n == 1 and self.channels >= 2:
            # one environment: its rows only, in one product -- each row sums as in the padded
            # chunk (numpy would hand a product of one row to gemv, which sums in another order)
            self._start = a + T
            return (window[:: self._rows] @ self._H).reshape(self.channels, 1, T)
        c = window.shape[0] if self._chunk is None else self._chunk
        for s in range(0, window.shape[0], c):
            np.matmul(window[s : s + c], self._H, out=self._y[s : s + c])
        self._start = a + T  # the last L - 1 samples are the next block's history
        return self._y.reshape(self.channels, self._rows, T)[:, :n].copy()
