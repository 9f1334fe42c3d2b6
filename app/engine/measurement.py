"""Measurement noise, as a data acquisition adds it."""

import numpy as np


def add_noise(signal: np.ndarray, snr_db: float, rng: np.random.Generator) -> np.ndarray:
    """``signal`` plus white Gaussian noise at the given signal-to-noise ratio.

    The signal power is that of its fluctuating part (mean removed), so a static offset such as
    gravity sag does not count as signal.

    Parameters
    ----------
    signal : float array
    snr_db : 10 log10(P_signal / P_noise), dB
    rng : source of the noise (seeded by the caller for reproducibility)
    """
    power = np.mean((signal - signal.mean()) ** 2)
    sigma = np.sqrt(power / 10 ** (snr_db / 10))
    return signal + rng.normal(0.0, sigma, signal.shape)
