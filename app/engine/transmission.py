"""A twin's measurement chain (``Scenario.transmission``): pure functions over sampled signals.

The path is linear and does not act back on the bearing (a light structure and sensor on a
heavy housing), so it is applied to the recorded housing acceleration after the integration.
Each mode is discretised by impulse invariance (its sampled impulse response, the first sample
halved): a causal filter, so an impact's ringing never precedes it, whose response
:func:`path_response` is the one ``bench calibrate`` fits.
"""

from __future__ import annotations

import numpy as np
from scipy.fft import irfft, rfft, rfftfreq
from scipy.signal import lfilter


def _mode_coefficients(frequency_hz, damping_ratio, gain, fs: float):
    """(b0, b1, b2, a1, a2) of band-pass modes sampled by impulse invariance, element-wise over
    arrays of modes (a0 = 1)."""
    w = 2 * np.pi * np.asarray(frequency_hz, dtype=float)
    zeta = np.asarray(damping_ratio, dtype=float)
    wd = w * np.sqrt(1 - zeta**2)
    pole = -zeta * w + 1j * wd
    residue = np.asarray(gain, dtype=float) * 2 * zeta * w * pole / (2j * wd)  # of the pole above the real axis
    t = 1 / fs
    z = np.exp(pole * t)
    # h[n] = t (r z^n + conj), its first sample halved: the mode's h(0+) is not zero.
    b0 = t * residue.real
    b1 = t * (2 * (residue.real * z.real) - 2 * (residue * z.conj()).real)
    b2 = -t * residue.real * np.abs(z) ** 2
    return b0, b1, b2, -2 * z.real, np.abs(z) ** 2


def mode_filter(frequency_hz: float, damping_ratio: float, gain: float, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the band-pass mode gain 2 zeta w s / (s^2 + 2 zeta w s + w^2) sampled at ``fs``
    by impulse invariance (an underdamped mode: ``damping_ratio`` < 1)."""
    b0, b1, b2, a1, a2 = (float(c) for c in _mode_coefficients(frequency_hz, damping_ratio, gain, fs))
    return np.array([b0, b1, b2]), np.array([1.0, a1, a2])


def path_response(frequency_hz: np.ndarray, fs: float, direct: float, modes) -> np.ndarray:
    """The path's complex response at ``frequency_hz``: ``direct`` plus each mode's filter.

    Parameters
    ----------
    frequency_hz : (n,) float array, Hz (below fs / 2)
    fs : sample rate, Hz
    direct : flat part, dimensionless
    modes : (k, 3) array-like of ``(frequency_hz, damping_ratio, gain)`` rows

    Returns
    -------
    (n,) complex array

    Examples
    --------
    >>> import numpy as np
    >>> h = path_response(np.array([0.0, 3000.0]), 48000.0, 0.5, [(3000.0, 0.05, 10.0)])
    >>> np.round(np.abs(h), 1).tolist()   # at DC the direct part; at the mode about direct + gain
    [0.5, 10.5]
    """
    f = np.asarray(frequency_hz, dtype=float)
    response = np.full(f.shape, complex(direct))
    modes = np.asarray(modes, dtype=float).reshape(-1, 3)
    if modes.size:
        b0, b1, b2, a1, a2 = (c[:, None] for c in _mode_coefficients(modes[:, 0], modes[:, 1], modes[:, 2], fs))
        z1 = np.exp(-2j * np.pi * f / fs)[None, :]  # z^-1 on the unit circle
        z2 = z1 * z1
        response += ((b0 + b1 * z1 + b2 * z2) / (1 + a1 * z1 + a2 * z2)).sum(axis=0)
    return response


def apply_path(signal: np.ndarray, fs: float, direct: float, modes) -> np.ndarray:
    """``signal`` (sampled at ``fs``) through the path: ``direct`` times it plus each mode's
    causal filter (:func:`mode_filter`), from rest."""
    out = direct * signal
    for frequency_hz, damping_ratio, gain in modes:
        out = out + lfilter(*mode_filter(frequency_hz, damping_ratio, gain, fs), signal)
    return out


def harmonic_lines(time: np.ndarray, speed_hz: float, harmonics, rng: np.random.Generator) -> np.ndarray:
    """Sum of ``amplitude cos(2 pi order speed_hz t + phase)`` over ``harmonics`` (objects with
    ``order``, ``amplitude``, ``phase_deg``); a phase of None is drawn uniformly from ``rng``."""
    lines = np.zeros_like(time)
    for h in harmonics:
        phase = rng.uniform(0, 2 * np.pi) if h.phase_deg is None else np.radians(h.phase_deg)
        lines += h.amplitude * np.cos(2 * np.pi * h.order * speed_hz * time + phase)
    return lines


def coloured_noise(n: int, fs: float, frequency_hz, psd, rng: np.random.Generator) -> np.ndarray:
    """``n`` samples of Gaussian noise whose one-sided PSD is ``psd`` at ``frequency_hz``
    (interpolated log-log, held flat beyond the ends), (m/s^2)^2/Hz.

    Examples
    --------
    >>> import numpy as np
    >>> x = coloured_noise(200_000, 10_000.0, [1.0, 5000.0], [1e-4, 1e-4], np.random.default_rng(0))
    >>> round(float(x.var()), 2)   # a flat 1e-4 over 5 kHz
    0.5
    """
    if n == 0:
        return np.zeros(0)
    f = rfftfreq(n, 1 / fs)
    log_f = np.log(np.maximum(f, frequency_hz[0]))
    level = np.exp(np.interp(log_f, np.log(frequency_hz), np.log(psd)))
    white = rfft(rng.standard_normal(n))  # unit variance: a one-sided PSD of 2/fs
    return irfft(white * np.sqrt(level * fs / 2), n)


def measured(housing: np.ndarray, time: np.ndarray, fs: float, speed_hz: float, transmission,
             rng: np.random.Generator) -> np.ndarray:
    """What the twin's accelerometer reads: ``housing`` (the model's housing acceleration, m/s^2)
    through the path, plus the shaft harmonics and the background noise of ``transmission``
    (a :class:`app.scenario.transmission.Transmission`)."""
    mean = housing.mean()
    modes = [(m.frequency_hz, m.damping_ratio, m.gain) for m in transmission.modes]
    signal = transmission.direct * mean + apply_path(housing - mean, fs, transmission.direct, modes)
    signal += harmonic_lines(time, speed_hz, transmission.harmonics, rng)
    if transmission.noise is not None:
        signal += coloured_noise(signal.size, fs, transmission.noise.frequency_hz, transmission.noise.psd, rng)
    return signal
