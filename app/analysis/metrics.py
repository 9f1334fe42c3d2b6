"""Time-domain condition indicators."""

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class SignalMetrics:
    """RMS, peak (units of the signal), crest factor and kurtosis (3 for Gaussian noise)."""

    rms: float
    peak: float
    crest_factor: float
    kurtosis: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def signal_metrics(x: np.ndarray) -> SignalMetrics:
    """Metrics of the fluctuating part of ``x`` (mean removed)."""
    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    power = x * x  # not x**4 below: a float power took ten times as long
    rms = float(np.sqrt(np.mean(power)))
    peak = float(np.max(np.abs(x)))
    kurtosis = float(power.dot(power) / x.size / rms**4) if rms > 0 else 0.0
    return SignalMetrics(rms=rms, peak=peak, crest_factor=peak / rms if rms > 0 else 0.0, kurtosis=kurtosis)
