"""Band-pass filtering, squared envelope and its spectrum (Randall & Antoni, MSSP 25, 2011)."""

import numpy as np
from scipy.signal import butter, hilbert, sosfiltfilt


def bandpass(x: np.ndarray, fs: float, band: tuple[float, float] | None, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth band-pass of ``x`` (Hz band; ``None``: the mean removed only).

    Parameters
    ----------
    x : signal
    fs : sample rate, Hz
    band : (low, high) edges in Hz, 0 < low < high < fs/2; low = 0 gives a low-pass
    order : filter order of each edge
    """
    x = np.asarray(x, dtype=float)
    if band is None:
        return x - x.mean()
    low, high = band
    nyquist = fs / 2
    if not 0 <= low < high <= nyquist:
        raise ValueError(f"band {low:g}-{high:g} Hz does not fit in 0-{nyquist:g} Hz")
    if low <= 0 and high >= nyquist:
        return x - x.mean()
    if low <= 0:
        sos = butter(order, high, btype="lowpass", fs=fs, output="sos")
    elif high >= nyquist:
        sos = butter(order, low, btype="highpass", fs=fs, output="sos")
    else:
        sos = butter(order, (low, high), btype="bandpass", fs=fs, output="sos")
    return sosfiltfilt(sos, x - x.mean())


def squared_envelope(x: np.ndarray) -> np.ndarray:
    """|analytic signal|^2 of ``x``: the squared envelope (units of x squared)."""
    return np.abs(hilbert(x)) ** 2


def amplitude_spectrum(x: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of the Hann-windowed signal, mean removed.

    Returns (frequencies Hz, amplitude in the units of x; a sine of amplitude A shows as A).
    """
    x = np.asarray(x, dtype=float) - np.mean(x)
    window = np.hanning(x.size)
    spectrum = np.abs(np.fft.rfft(x * window)) * 2 / window.sum()
    return np.fft.rfftfreq(x.size, 1 / fs), spectrum


def squared_envelope_spectrum(x: np.ndarray, fs: float, band: tuple[float, float] | None = None
                              ) -> tuple[np.ndarray, np.ndarray]:
    """Squared envelope spectrum (SES) of ``x`` band-passed to ``band``.

    Returns (frequencies Hz, amplitude of the squared envelope's spectrum, units of x squared).
    """
    return amplitude_spectrum(squared_envelope(bandpass(x, fs, band)), fs)


def prewhiten(x: np.ndarray) -> np.ndarray:
    """Cepstral pre-whitening: the spectrum set to unit magnitude, phase kept.

    Removes discrete components (shaft harmonics, gear mesh) and equalises the resonances, so that
    impulsive content dominates (Sawalhi & Randall).
    """
    x = np.asarray(x, dtype=float)
    spectrum = np.fft.rfft(x - x.mean())
    magnitude = np.abs(spectrum)
    magnitude[magnitude == 0] = 1.0
    return np.fft.irfft(spectrum / magnitude, x.size)
