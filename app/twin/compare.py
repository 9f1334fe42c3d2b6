"""How alike a twin's signal and a recording are: the figures ``bench calibrate`` prints and fits to.

Pure functions over arrays (m/s^2, sampled at ``fs``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import welch

from app.analysis.metrics import signal_metrics

BAND_HZ = 500.0  # width of the band-energy profile's bands
PROFILE_TOP_HZ = 6000.0  # the profile's upper end (or 95 % of the lower Nyquist frequency)


def psd(x: np.ndarray, fs: float, resolution_hz: float = 12.0) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD of ``x`` (mean removed), Hann segments of about ``1/resolution_hz`` s with half
    overlap: (frequencies in Hz, (m/s^2)^2/Hz)."""
    n = int(2 ** np.ceil(np.log2(fs / resolution_hz)))
    n = min(n, x.size)
    return welch(x - x.mean(), fs, nperseg=n)


def band_profile(x: np.ndarray, fs: float, top_hz: float) -> np.ndarray:
    """Energy of ``x`` in BAND_HZ bands from 0 to ``top_hz``, dB re 1 (m/s^2)^2."""
    f, p = psd(x, fs)
    df = f[1] - f[0]
    edges = np.arange(0.0, top_hz + 1e-9, BAND_HZ)
    return np.array([10 * np.log10(max(p[(f >= lo) & (f < hi)].sum() * df, 1e-30))
                     for lo, hi in zip(edges[:-1], edges[1:])])


@dataclass(frozen=True)
class Comparison:
    """A twin's signal against a recording of the same condition."""

    band_edges_hz: list[float]
    recording_db: list[float]  # band-energy profile, dB re 1 (m/s^2)^2
    twin_db: list[float]
    rms_recording: float  # m/s^2
    rms_twin: float
    kurtosis_recording: float  # Pearson (3 for Gaussian noise)
    kurtosis_twin: float

    @property
    def profile_rms_db(self) -> float:
        """RMS over the bands of the twin's profile minus the recording's, dB."""
        return float(np.sqrt(np.mean(np.square(np.subtract(self.twin_db, self.recording_db)))))

    @property
    def profile_worst_db(self) -> float:
        return float(np.max(np.abs(np.subtract(self.twin_db, self.recording_db))))

    @property
    def rms_ratio(self) -> float:
        return self.rms_twin / self.rms_recording

    @property
    def kurtosis_ratio(self) -> float:
        return self.kurtosis_twin / self.kurtosis_recording

    def as_dict(self) -> dict:
        return {"band_edges_hz": self.band_edges_hz, "recording_db": self.recording_db, "twin_db": self.twin_db,
                "rms_recording": self.rms_recording, "rms_twin": self.rms_twin,
                "kurtosis_recording": self.kurtosis_recording, "kurtosis_twin": self.kurtosis_twin,
                "profile_rms_db": self.profile_rms_db, "profile_worst_db": self.profile_worst_db,
                "rms_ratio": self.rms_ratio, "kurtosis_ratio": self.kurtosis_ratio}


def profile_top(*rates: float) -> float:
    """The band profile's upper end for recordings at these rates: PROFILE_TOP_HZ, or the last
    whole band below 95 % of the lowest Nyquist frequency."""
    top = min(PROFILE_TOP_HZ, 0.95 * min(rates) / 2)
    return float(np.floor(top / BAND_HZ) * BAND_HZ)


def compare(recording: np.ndarray, twin: np.ndarray, fs: float) -> Comparison:
    """The band-energy profiles, RMS and kurtosis of ``twin`` against ``recording`` (both m/s^2
    at ``fs``).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> c = compare(rng.normal(0, 2.0, 24000), rng.normal(0, 1.0, 24000), 12000.0)
    >>> round(c.rms_ratio, 2), round(c.profile_rms_db, 1)   # half the amplitude: -6 dB everywhere
    (0.5, 6.0)
    """
    top = profile_top(fs)
    mr, mt = signal_metrics(recording), signal_metrics(twin)
    return Comparison(band_edges_hz=list(np.arange(0.0, top + 1e-9, BAND_HZ)),
                      recording_db=[round(float(v), 2) for v in band_profile(recording, fs, top)],
                      twin_db=[round(float(v), 2) for v in band_profile(twin, fs, top)],
                      rms_recording=mr.rms, rms_twin=mt.rms, kurtosis_recording=mr.kurtosis, kurtosis_twin=mt.kurtosis)
