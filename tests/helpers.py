"""Small signal tools the tests use to judge simulated signals independently of the engine."""

import copy
import json
from pathlib import Path

import numpy as np
from scipy.signal import butter, find_peaks, hilbert, sosfiltfilt

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def example(name: str, **simulation) -> dict:
    """An example scenario with its ``simulation`` section overridden."""
    scenario = json.loads((EXAMPLES / f"{name}.json").read_text())
    scenario["simulation"].update(simulation)
    return scenario


def prescribed(defects=(), **sections) -> dict:
    """A prescribed-mode scenario at the paper's operating point."""
    scenario = {"operation": {"mode": "prescribed"}, "defects": list(defects)}
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(scenario.get(key), dict):
            scenario[key] = {**scenario[key], **value}
        else:
            scenario[key] = copy.deepcopy(value)
    return scenario


def envelope(signal: np.ndarray, fs: float, band=(1000.0, 4500.0)) -> np.ndarray:
    """Hilbert envelope of the band-passed signal, mean removed."""
    sos = butter(4, band, btype="band", fs=fs, output="sos")
    env = np.abs(hilbert(sosfiltfilt(sos, signal)))
    return env - env.mean()


def envelope_spectrum(signal: np.ndarray, fs: float, band=(1000.0, 4500.0), pad: int = 8):
    """(frequencies Hz, amplitude) of the Hann-windowed, zero-padded envelope spectrum."""
    env = envelope(signal, fs, band)
    n = env.size
    spectrum = np.abs(np.fft.rfft(env * np.hanning(n), pad * n))
    return np.fft.rfftfreq(pad * n, 1 / fs), spectrum


def spectral_peak(freqs, spectrum, lo: float, hi: float) -> tuple[float, float]:
    """Frequency of the largest line in [lo, hi] and its ratio (dB) to the median of [0.5 lo, 2 hi]."""
    inside = (freqs >= lo) & (freqs <= hi)
    i = np.argmax(np.where(inside, spectrum, -np.inf))
    around = (freqs >= 0.5 * lo) & (freqs <= 2 * hi)
    return float(freqs[i]), float(20 * np.log10(spectrum[i] / np.median(spectrum[around])))


def impact_times(signal: np.ndarray, fs: float, min_spacing: float, rel_height: float = 0.3):
    """Times (s) of the impulses: peaks of the envelope above ``rel_height`` of its maximum."""
    env = envelope(signal, fs)
    peaks, _ = find_peaks(env, height=rel_height * env.max(), distance=int(min_spacing * fs))
    return peaks / fs


def pulse_intervals(channel: np.ndarray, time: np.ndarray):
    """(start, end) times of the runs where ``channel`` is non-zero."""
    on = np.concatenate([[0], (channel != 0).astype(int), [0]])
    edges = np.diff(on)
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    dt = time[1] - time[0]
    return [(time[s], time[e - 1] + dt) for s, e in zip(starts, ends)]
