"""Anti-aliased decimation of the internal-rate record to the output rate, chunk by chunk.

The filter is a linear-phase (type I) Kaiser FIR, flat to 0.4 fs and at least 60 dB down from
0.5 fs (fs = output rate), applied centred so that output sample k is aligned with internal sample
``first + k * factor``: no delay to correct afterwards.  Before the first internal sample the
record is extended with that sample (the simulation starts at rest in static equilibrium).
"""

import numpy as np
from numba import njit
from scipy.signal import firwin, kaiserord

from app.engine.jit_cache import discard_once

PASSBAND_EDGE = 0.4  # of the output rate
STOPBAND_EDGE = 0.5
STOPBAND_DB = 60.0


def antialias_taps(factor: int) -> np.ndarray:
    """FIR taps for decimation by ``factor`` (a single unit tap when ``factor`` is 1)."""
    if factor == 1:
        return np.ones(1)
    nyquist = factor / 2  # internal Nyquist frequency in units of the output rate
    numtaps, beta = kaiserord(STOPBAND_DB, (STOPBAND_EDGE - PASSBAND_EDGE) / nyquist)
    numtaps |= 1
    cutoff = (PASSBAND_EDGE + STOPBAND_EDGE) / 2
    return firwin(numtaps, cutoff, window=("kaiser", beta), fs=factor)


def curvature_taps(factor: int) -> np.ndarray:
    """FIR taps for decimation by ``factor`` of a second difference of displacement, (x[i+1] -
    2 x[i] + x[i-1]) / h^2: the acceleration averaged over [t - h, t + h] with triangular weights.
    The taps are :func:`antialias_taps` convolved with a five-tap equaliser that undoes the
    triangle's response sinc^2(f h) over the passband (least squares up to the stopband edge).

    The triangle has zeros at every multiple of the internal rate 1/h, which is where the content
    that the internal grid folds into the output band lies: a point sample passes it whole.
    """
    f = np.linspace(0.0, STOPBAND_EDGE / factor, 200)  # cycles per internal sample
    basis = np.stack([np.ones_like(f), 2 * np.cos(2 * np.pi * f), 2 * np.cos(4 * np.pi * f)], axis=1)
    c = np.linalg.lstsq(basis, 1 / np.sinc(f) ** 2, rcond=None)[0]
    equaliser = np.array([c[2], c[1], c[0], c[1], c[2]])
    return np.convolve(antialias_taps(factor), equaliser)


class DifferencedChannels:
    """Channels formed from second differences of displacement rows, decimated.

    channel = A curv + B slope + C x + d, row by row of the record rows x, with curv = (x[i+1] -
    2 x[i] + x[i-1]) / h^2 (a triangular average of the second derivative, decimated with
    :func:`curvature_taps`) and slope = (x[i+1] - x[i-1]) / 2h (decimated, with x, by
    :func:`antialias_taps`): accelerations (A alone) and contact forces from the shaft's equation
    of motion (f = -(m a + R v + K x), plus the load in y).  ``push`` takes the record rows
    chunk by chunk; each difference needs the next sample, so the output runs one sample behind
    (``last_needed_index`` counts it).  Before the first sample the rows are taken as constant
    (a record that starts at rest).
    """

    def __init__(self, A, B, C, d, h: float, factor: int, first: int, n_out: int):
        self.A, self.B, self.C = (np.asarray(M, dtype=float) for M in (A, B, C))
        self.d = np.asarray(d, dtype=float)[:, None]
        self.h = h
        # Only the contact forces have a velocity, displacement or constant part to filter.
        self.mixed = np.flatnonzero(np.any(self.B, axis=1) | np.any(self.C, axis=1) | (self.d[:, 0] != 0))
        self.curved = Decimator(curvature_taps(factor), factor, first, n_out, np.ones(self.A.shape[0], dtype=bool))
        self.plain = Decimator(antialias_taps(factor), factor, first, n_out, np.ones(self.mixed.size, dtype=bool))
        self._tail: np.ndarray | None = None

    @property
    def last_needed_index(self) -> int:
        return max(self.curved.last_needed_index, self.plain.last_needed_index) + 1

    @property
    def out(self) -> np.ndarray:
        out = self.curved.out.copy()
        out[self.mixed] += self.plain.out
        return out

    def push(self, block: np.ndarray, start: int) -> None:
        if self._tail is None:
            ext, ext_start = np.concatenate([block[:, :1], block], axis=1), start - 1
        else:
            ext, ext_start = np.concatenate([self._tail, block], axis=1), start - self._tail.shape[1]
        self._tail = ext[:, -2:]
        before, x, after = ext[:, :-2], ext[:, 1:-1], ext[:, 2:]
        curvature = (after - 2.0 * x + before) / (self.h * self.h)
        slope = (after - before) / (2.0 * self.h)
        self.curved.push(self.A @ curvature, ext_start + 1)
        if self.mixed.size:
            m = self.mixed
            self.plain.push(self.B[m] @ slope + self.C[m] @ x + self.d[m], ext_start + 1)


# Polyphase: with m = i step + p, out[k] = sum_p sum_i taps[m] x[first + (k + i) step + p], and
# for each phase p the samples x[first + j step + p] are copied once into a contiguous row; then
# every tap is one multiply-add over all outputs, which LLVM vectorises (fastmath lets it
# reassociate; the sums differ from the sequential ones by rounding, the same in every run).  A
# dot product per output was 1.8 times slower: each one short, with a horizontal sum at its end.
@njit(cache=True, fastmath=True)
def _fir_rows(x, taps, first, step, n, out):
    """out[r, k] = sum_m taps[m] x[r, first + k step + m] for k < n."""
    per_phase = (taps.size + step - 1) // step
    phase = np.zeros(n + per_phase)
    total = np.empty(n)
    for r in range(x.shape[0]):
        total[:] = 0.0
        for p in range(step):
            available = min(phase.size, (x.shape[1] - first - p + step - 1) // step)
            for j in range(available):
                phase[j] = x[r, first + j * step + p]
            for i in range(per_phase):
                m = i * step + p
                if m >= taps.size:
                    break
                tap = taps[m]
                for k in range(n):
                    total[k] += tap * phase[k + i]
        out[r, :n] = total


discard_once(_fir_rows)  # stale kernels go before any is called (as in shapes.py)


class Decimator:
    """Streaming decimator: ``push`` internal-rate chunks, read ``out`` when ``done``.

    Parameters
    ----------
    taps : FIR taps, odd length (see :func:`antialias_taps`)
    factor : internal samples per output sample
    first : internal index of output sample 0
    n_out : number of output samples
    filtered : bool[n_rows], True where a row is low-pass filtered, False where it is point-sampled
    """

    def __init__(self, taps: np.ndarray, factor: int, first: int, n_out: int, filtered: np.ndarray):
        self.taps = np.ascontiguousarray(taps)
        self.half = (taps.size - 1) // 2
        self.factor, self.first, self.n_out = factor, first, n_out
        self.filtered = np.asarray(filtered, dtype=bool)
        self.out = np.empty((self.filtered.size, n_out))
        self.next_out = 0
        self._buffer: np.ndarray | None = None
        self._buffer_start = 0

    @property
    def done(self) -> bool:
        return self.next_out >= self.n_out

    @property
    def last_needed_index(self) -> int:
        """The last internal sample index the output depends on."""
        return self.first + (self.n_out - 1) * self.factor + self.half

    def push(self, block: np.ndarray, start: int) -> None:
        """Append internal samples ``block[:, i]`` with global indices ``start + i``."""
        # One step per output sample: the samples themselves, no buffer and no filter (the
        # general path took 8 ms per simulated second at 50 kHz to do the same, this 2 ms).
        if self.factor == 1:
            lo = max(self.next_out, start - self.first)
            hi = min(self.n_out, start + block.shape[1] - self.first)
            if hi > lo:
                self.out[:, lo:hi] = block[:, lo + self.first - start:hi + self.first - start]
                self.next_out = hi
            return
        if self._buffer is None:
            pad = np.repeat(block[:, :1], self.half, axis=1)
            self._buffer = np.concatenate([pad, block], axis=1)
            self._buffer_start = start - self.half
        else:
            self._buffer = np.concatenate([self._buffer, block], axis=1)
        buf, b0 = self._buffer, self._buffer_start
        last_center = b0 + buf.shape[1] - 1 - self.half
        k_end = min(self.n_out, (last_center - self.first) // self.factor + 1)
        n = k_end - self.next_out
        if n > 0:
            first_window = self.first + self.next_out * self.factor - self.half - b0
            rows = np.flatnonzero(self.filtered)
            if rows.size:
                filtered = np.empty((rows.size, n))
                source = buf if rows.size == buf.shape[0] else buf[rows]  # buf is contiguous
                _fir_rows(np.ascontiguousarray(source), self.taps, first_window, self.factor, n, filtered)
                self.out[rows, self.next_out:k_end] = filtered
            point = np.flatnonzero(~self.filtered)
            if point.size:
                centers = first_window + self.half + self.factor * np.arange(n)
                self.out[np.ix_(point, np.arange(self.next_out, k_end))] = buf[point][:, centers]
            self.next_out = k_end
        # Keep what the next output needs; before the record starts that may be beyond this
        # buffer, and then nothing is kept (but never a buffer start past its data).
        keep_from = min(self.first + self.next_out * self.factor - self.half - b0, buf.shape[1])
        if keep_from > 0:
            self._buffer = buf[:, keep_from:]
            self._buffer_start = b0 + keep_from
