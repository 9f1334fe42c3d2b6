"""Fit a twin of a real rig to recordings of known condition (``bench calibrate``).

What is fitted, within the bounds of :data:`BOUNDS` (docs/model.md, section 10):

- the shaft's damping ratio, which sets how sharp the bearing's impacts are (the paper's rig
  rings at the shaft-on-contact mode near 1.2 kHz; a rig whose records show no such peak has a
  better-damped rotor);
- the measurement chain (``Scenario.transmission``): a flat part and up to ``n_modes`` path
  modes (frequency, damping, gain), the shaft harmonics, and the background noise spectrum.

The chain is linear, so it is fitted to spectra, not by simulating each guess: the engine
simulates each faulty recording's condition once per shaft damping on a short grid, and a
least-squares fit in log-PSD finds the chain that carries those sources to the recordings.  The
background noise is the stationary part (:func:`background`) of the healthy recordings where
there are any, else of all; the shaft's damping is the one whose twin matches the spectra and
the kurtosis best.  The result is checked the honest way: the twin scenario is simulated for
each recording by the ordinary engine with a seed the fit never saw, and compared.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.fft import rfft, rfftfreq
from scipy.optimize import least_squares
from scipy.signal import spectrogram

from app.analysis import analyze
from app.analysis.metrics import signal_metrics
from app.engine import simulate
from app.engine.transmission import apply_path, coloured_noise, path_response
from app.scenario import load_scenario
from app.twin.compare import compare, psd
from app.twin.conditions import (
    N_MODES,
    SHAFT_DAMPING_RATIOS,
    SOURCE_SECONDS,
    Recording,
    check_recordings,
    twin_scenario,
)
from app.twin.results import FAMILY_OF, Calibration, Parameter, RecordFit

BACKGROUND_WINDOW_S = 0.005  # the background estimate's windows: shorter than the impacts' spacing
BACKGROUND_QUANTILE = 0.25
HARMONIC_ORDERS = 10
CHECK_SECONDS = 10.0  # at most, per recording, for the check with a fresh seed
START_DAMPING_RATIOS = (0.03, 0.08, 0.2)  # the path fit's starts
SMOOTH_HZ = 250.0  # the fit's frequency grid: wider than the fault frequencies, so their lines average out
FIT_LOW_HZ = 100.0
NOISE_POINTS = 64  # the twin's noise table: log-spaced
BOUNDS: dict[str, tuple[float, float]] = {
    "direct": (0.0, 100.0), "frequency_hz": (500.0, math.inf), "damping_ratio": (0.02, 0.5),
    "gain": (-1000.0, 1000.0), "shaft_damping_ratio": (SHAFT_DAMPING_RATIOS[0], SHAFT_DAMPING_RATIOS[-1])}


# --- spectra ----------------------------------------------------------------------------------

def harmonic_amplitudes(x: np.ndarray, fs: float, speed_hz: float, orders: int = HARMONIC_ORDERS) -> np.ndarray:
    """Peak amplitude of each shaft order 1..orders: the highest Hann-windowed FFT bin within
    1.5 % of its frequency (the stated speed is a few tenths of a percent off), m/s^2."""
    w = np.hanning(x.size)
    spectrum = np.abs(rfft((x - x.mean()) * w)) * 2 / w.sum()
    f = rfftfreq(x.size, 1 / fs)
    out = np.zeros(orders)
    for k in range(1, orders + 1):
        near = np.abs(f - k * speed_hz) <= 0.015 * k * speed_hz + (f[1] - f[0])
        if k * speed_hz < 0.95 * fs / 2 and near.any():
            out[k - 1] = spectrum[near].max()
    return out


def _smoothed(f: np.ndarray, p: np.ndarray, speed_hz: float, grid: np.ndarray) -> np.ndarray:
    """The PSD without the shaft's lines that the twin makes as lines (orders up to
    HARMONIC_ORDERS: their bins replaced by the neighbours' median), averaged in SMOOTH_HZ bins
    centred on ``grid``."""
    p = p.copy()
    df = f[1] - f[0]
    for k in range(1, HARMONIC_ORDERS + 1):
        line = np.abs(f - k * speed_hz) <= max(2 * df, 0.015 * k * speed_hz)
        around = (np.abs(f - k * speed_hz) <= max(6 * df, 0.045 * k * speed_hz)) & ~line
        if line.any() and around.any():
            p[line] = np.median(p[around])
    out = np.empty(grid.size)
    for i, centre in enumerate(grid):
        sel = np.abs(f - centre) <= SMOOTH_HZ / 2
        out[i] = p[sel].mean() if sel.any() else np.interp(centre, f, p)
    return out


def background(x: np.ndarray, fs: float, grid: np.ndarray) -> np.ndarray:
    """The stationary part of a recording's PSD on ``grid``: in windows shorter than the spacing
    of a bearing's impacts (BACKGROUND_WINDOW_S), the power of a stationary signal is
    exponentially distributed about its PSD, so its BACKGROUND_QUANTILE over time divided by
    -ln(1 - q) estimates it, while impacts, present in few windows, barely move it."""
    n = int(2 ** round(math.log2(max(16.0, BACKGROUND_WINDOW_S * fs))))
    f, _, power = spectrogram(x - x.mean(), fs, window="hann", nperseg=n, noverlap=n // 2)
    level = np.quantile(power, BACKGROUND_QUANTILE, axis=1) / -math.log(1 - BACKGROUND_QUANTILE)
    return np.exp(np.interp(grid, f, np.log(np.maximum(level, 1e-30))))


@dataclass
class _Faulty:
    recording: Recording
    target: np.ndarray  # line-free smoothed PSD on the grid
    kurtosis: float
    sources: dict = field(default_factory=dict)  # shaft ratio -> (signal, smoothed PSD)


def _fit_path(faulty: list[_Faulty], ratio: float, level: np.ndarray, grid: np.ndarray, fit: np.ndarray,
              n_modes: int, top_hz: float) -> tuple[float, list[tuple[float, float, float]], float]:
    """(direct, modes, cost): the chain whose |H|^2 S + N (N = ``level``, the background) best
    matches each target in log-PSD, started from a few damping ratios (the best fit is kept)."""
    sources = [np.maximum(item.sources[ratio][1][fit], 1e-30) for item in faulty]
    targets = [np.maximum(item.target[fit], 1e-30) for item in faulty]
    floors = [level[fit]] * len(faulty)
    f = grid[fit]
    ratio_mean = np.exp(np.mean([np.log(np.maximum(t - n, 0.1 * t) / s) for t, n, s in
                                 zip(targets, floors, sources)], axis=0))
    band = f >= BOUNDS["frequency_hz"][0]
    peaks = _peaks(f[band], ratio_mean[band], n_modes)
    lower, upper = [BOUNDS["direct"][0]], [BOUNDS["direct"][1]]
    for _ in peaks:
        lower += [BOUNDS["frequency_hz"][0], BOUNDS["damping_ratio"][0], BOUNDS["gain"][0]]
        upper += [top_hz, BOUNDS["damping_ratio"][1], BOUNDS["gain"][1]]

    rates = [item.recording.fs for item in faulty]

    def residuals(x):
        modes = x[1:].reshape(-1, 3)
        return np.concatenate([np.log(np.abs(path_response(f, fs, x[0], modes)) ** 2 * s + n + 1e-30) - np.log(t)
                               for s, t, n, fs in zip(sources, targets, floors, rates)])

    best = None
    for zeta in START_DAMPING_RATIOS:
        start = [0.1 * math.sqrt(float(np.median(ratio_mean)))]
        for k, peak in enumerate(peaks):  # alternate signs: neighbouring modes of one sign cancel between them
            start += [peak, zeta, (-1) ** k * max(math.sqrt(float(np.interp(peak, f, ratio_mean))), 1e-3)]
        x0 = np.clip(start, np.array(lower) + 1e-9, np.array(upper) - 1e-9)
        solution = least_squares(residuals, x0, bounds=(lower, upper), x_scale="jac", max_nfev=300)
        if best is None or solution.cost < best.cost:
            best = solution
    assert best is not None
    modes = sorted((float(a), float(b), float(c)) for a, b, c in best.x[1:].reshape(-1, 3))
    return float(best.x[0]), modes, float(np.mean(best.fun ** 2))


def _peaks(f: np.ndarray, ratio: np.ndarray, count: int) -> list[float]:
    """Starting frequencies of the modes: the ``count`` highest local maxima of the smoothed
    ratio, at least SMOOTH_HZ apart."""
    order = np.argsort(ratio)[::-1]
    chosen: list[float] = []
    for i in order:
        if all(abs(f[i] - c) >= SMOOTH_HZ for c in chosen):
            chosen.append(float(f[i]))
        if len(chosen) == count:
            break
    return sorted(chosen)


def _noise_table(grid: np.ndarray, level: np.ndarray, top: float) -> dict:
    points = np.geomspace(max(grid[0], 10.0), top, NOISE_POINTS)
    values = np.exp(np.interp(np.log(points), np.log(grid), np.log(np.maximum(level, 1e-20))))
    return {"frequency_hz": [round(float(p), 2) for p in points], "psd": [float(f"{v:.4g}") for v in values]}


def _transmission(direct, modes, harmonics, noise_table) -> dict:
    return {"direct": round(direct, 5),
            "modes": [{"frequency_hz": round(f, 1), "damping_ratio": round(z, 5), "gain": round(g, 4)} for f, z, g in modes],
            "harmonics": [{"order": k + 1, "amplitude": float(f"{a:.4g}")} for k, a in enumerate(harmonics) if a > 0],
            "noise": noise_table}


def _twin_signal(item: _Faulty, ratio: float, direct: float, modes, noise_table: dict, rng) -> np.ndarray:
    """The twin's signal for a faulty recording from its fit source, without simulating again
    (harmonics left out: lines barely move the kurtosis)."""
    source = item.sources[ratio][0]
    fs = item.recording.fs
    return apply_path(source, fs, direct, modes) + coloured_noise(source.size, fs, noise_table["frequency_hz"],
                                                                  noise_table["psd"], rng)


def calibrate(recordings: Sequence[Recording], bearing: dict, *, n_modes: int = N_MODES, seed: int = 0,
              check: bool = True, progress: Callable[[float], None] | None = None) -> Calibration:
    """Fit one twin to ``recordings`` of one rig (each with its condition).

    Parameters
    ----------
    recordings : at least one of a faulty bearing; healthy ones give the background noise
    bearing : the scenario's ``bearing`` section, e.g. ``{"designation": "6205"}``
    n_modes : path modes to fit (1-8)
    seed : the fit's simulations use ``seed``; the check uses ``seed + 1``
    check : simulate the twin for each recording and compare (``records``); False: the fit only
    progress : called with the fraction done (0-1)

    Returns
    -------
    Calibration

    Raises
    ------
    CalibrationError : the recordings cannot be fitted as given
    """
    check_recordings(recordings, bearing, n_modes)
    report = progress or (lambda fraction: None)
    top_hz = 0.95 * min(r.fs for r in recordings) / 2
    grid = np.arange(SMOOTH_HZ / 2, 0.95 * max(r.fs for r in recordings) / 2, SMOOTH_HZ)
    fit = (grid >= FIT_LOW_HZ) & (grid <= top_hz)
    spectra = {id(r): _smoothed(*psd(r.x, r.fs), r.speed_hz, grid) for r in recordings}
    faulty = [_Faulty(r, spectra[id(r)], signal_metrics(r.x).kurtosis) for r in recordings if r.defects]
    harmonics = np.median([harmonic_amplitudes(r.x, r.fs, r.speed_hz) for r in recordings], axis=0)

    steps = len(SHAFT_DAMPING_RATIOS) * len(faulty) + len(recordings)
    done = 0
    for ratio in SHAFT_DAMPING_RATIOS:
        for item in faulty:
            r = item.recording
            result = simulate(twin_scenario(bearing, ratio, None, speed_hz=r.speed_hz, fs=r.fs,
                                            duration=SOURCE_SECONDS, defects=r.defects, seed=seed))
            source = result.channels["acc_sensor"] - result.channels["acc_sensor"].mean()
            item.sources[ratio] = (source, _smoothed(*psd(source, r.fs), r.speed_hz, grid))
            done += 1
            report(0.8 * done / steps)

    # One background for the rig: the log-mean of the stationary part of its healthy recordings,
    # where there are any (a faulty bearing's impacts are never wholly absent from it), else of all.
    quiet = [r for r in recordings if not r.defects] or list(recordings)
    level = np.exp(np.mean([np.log(background(r.x, r.fs, grid)) for r in quiet], axis=0))
    table = _noise_table(grid, level, grid[-1])
    best = None
    for ratio in SHAFT_DAMPING_RATIOS:
        direct, modes, cost = _fit_path(faulty, ratio, level, grid, fit, n_modes, top_hz)
        rng = np.random.default_rng(seed)
        kurtosis_misfit = np.mean([abs(math.log(signal_metrics(_twin_signal(item, ratio, direct, modes, table, rng))
                                                .kurtosis / item.kurtosis)) for item in faulty])
        # In units of the goals: log-PSD misfit (about 3 dB) and kurtosis within 25 %.
        score = math.sqrt(cost) / math.log(10 ** 0.3) + kurtosis_misfit / math.log(1.25)
        if best is None or score < best[0]:
            best = (score, ratio, direct, modes)
    assert best is not None
    _, ratio, direct, modes = best
    transmission = _transmission(direct, modes, harmonics, table)
    # The twin runs as the faulty recordings were made: their commonest rate, median speed and length.
    rates = [item.recording.fs for item in faulty]
    seconds = float(np.median([item.recording.x.size / item.recording.fs for item in faulty]))
    scenario = twin_scenario(bearing, ratio, transmission, speed_hz=float(np.median([i.recording.speed_hz for i in faulty])),
                             fs=max(set(rates), key=rates.count), duration=round(min(CHECK_SECONDS, seconds), 1))
    names = ", ".join(r.name for r in recordings[:4] if r.name) + (", ..." if len(recordings) > 4 else "")
    scenario["name"] = f"twin fitted by bench calibrate to {len(recordings)} recording(s)" + (f": {names}" if names else "")
    load_scenario(scenario)  # the twin is an ordinary scenario: it validates

    parameters = [Parameter("shaft damping ratio", ratio, *BOUNDS["shaft_damping_ratio"], "-"),
                  Parameter("path: direct", direct, *BOUNDS["direct"], "-")]
    for k, (f, z, g) in enumerate(modes, 1):
        parameters += [Parameter(f"path mode {k}: frequency", f, BOUNDS["frequency_hz"][0], top_hz, "Hz"),
                       Parameter(f"path mode {k}: damping ratio", z, *BOUNDS["damping_ratio"], "-"),
                       Parameter(f"path mode {k}: gain", g, *BOUNDS["gain"], "-")]
    noise_rms = math.sqrt(float(np.trapezoid(np.interp(grid, table["frequency_hz"], table["psd"]), grid)))
    parameters.append(Parameter("background noise RMS", noise_rms, 0.0, math.inf, "m/s^2", bounded=False))
    for k, a in enumerate(harmonics, 1):
        parameters.append(Parameter(f"shaft harmonic {k}x", float(a), 0.0, 1e4, "m/s^2", bounded=False))

    geometry = _geometry(scenario)
    records = []
    for r in recordings if check else ():
        condition = twin_scenario(bearing, ratio, transmission, speed_hz=r.speed_hz, fs=r.fs,
                              duration=min(CHECK_SECONDS, r.x.size / r.fs), defects=r.defects, seed=seed + 1)
        twin = simulate(condition).channels["acc_sensor"]
        analyses = None
        heights: list[float | None] = [None, None]
        if r.defects:
            family = FAMILY_OF[r.defects[0]["location"]]
            analyses = (analyze(r.x, r.fs, geometry, speed_hz=r.speed_hz),
                        analyze(twin, r.fs, geometry, speed_hz=r.speed_hz))
            heights = [_line_db(a, family) for a in analyses]
        records.append(RecordFit(r.name, r.defects, compare(r.x, twin, r.fs), heights[0], heights[1], twin, r.x,
                                 r.fs, r.speed_hz, analyses))
        done += 1
        report(0.8 + 0.2 * (done - len(SHAFT_DAMPING_RATIOS) * len(faulty)) / len(recordings))
    report(1.0)
    return Calibration(scenario=scenario, parameters=parameters, records=records)


def _geometry(scenario: dict):
    from app.engine.frequencies import BearingGeometry

    b = load_scenario(scenario).bearing
    return BearingGeometry(b.n_balls, b.ball_diameter, b.pitch_diameter, b.contact_angle_deg)


def _line_db(analysis, family: str) -> float | None:
    """The first line of ``family`` in an analysis' squared envelope spectrum, dB over its local
    median (None if it was not searched)."""
    lines = [line for f in analysis.families if f.name == family for line in f.lines
             if line.order == 1 and line.offset == 0]
    return round(float(lines[0].ratio_db), 2) if lines else None
