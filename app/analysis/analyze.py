"""One call from a vibration signal to a diagnosis: band, SES, fault families, metrics."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from app.analysis.constants import DEFAULT_NOISE_FLOOR
from app.analysis.envelope import bandpass, prewhiten, squared_envelope_spectrum
from app.analysis.faults import (
    CALIBRATION, DEFECT_FAMILIES, Calibration, Diagnosis, FamilyResult, diagnose, evaluate_families, fault_families,
    resolvable,
)
from app.analysis.kurtogram import Kurtogram, band_kurtosis, fast_kurtogram
from app.analysis.metrics import SignalMetrics, signal_metrics
from app.analysis.order import envelope_order_spectrum
from app.engine.frequencies import FaultFrequencies, fault_frequencies

# Above this relative spread of the speed the spectrum is taken against shaft orders.
VARIABLE_SPEED = 0.01
MIN_SAMPLES = 1024


class AnalysisError(ValueError):
    """The signal or the parameters cannot be analysed; the message says why."""


@dataclass
class Analysis:
    """Everything a report shows.

    ``domain`` is ``"frequency"`` (``spectrum_x`` in Hz, ``frequencies`` in Hz) or ``"order"``
    (both in orders of the shaft speed).
    """

    fs: float
    band: tuple[float, float]
    band_source: str
    band_kurtosis: float
    kurtogram: Kurtogram | None
    speed_hz: float
    speed_spread: float
    domain: str
    frequencies: FaultFrequencies
    spectrum_x: np.ndarray
    spectrum: np.ndarray
    families: list[FamilyResult]
    diagnosis: Diagnosis
    metrics_raw: SignalMetrics
    metrics_band: SignalMetrics
    prewhitened: bool  # by request or, with prewhitening "auto", because discrete components dominated
    noise_floor: float
    tolerance: float  # relative half-width of the line search
    threshold_db: float  # a line's ratio to the local median to count as detected

    def family(self, name: str) -> FamilyResult:
        return next(f for f in self.families if f.name == name)

    def summary(self) -> dict:
        """JSON-able result (no arrays): what the API's result endpoint returns."""
        return {
            "fs": self.fs,
            "band": list(self.band),
            "band_source": self.band_source,
            "band_kurtosis": self.band_kurtosis,
            "kurtogram": None if self.kurtogram is None else {
                "level": self.kurtogram.level, "max_kurtosis": self.kurtogram.max_kurtosis},
            "speed_hz": self.speed_hz,
            "speed_spread": self.speed_spread,
            "domain": self.domain,
            "characteristic_frequencies": self.frequencies.as_dict(),
            "families": [f.as_dict() for f in self.families],
            "diagnosis": self.diagnosis.as_dict(),
            "metrics": {"raw": self.metrics_raw.as_dict(), "band": self.metrics_band.as_dict()},
            "prewhitened": self.prewhitened,
            "noise_floor": self.noise_floor,
            "tolerance": self.tolerance,
            "threshold_db": self.threshold_db,
        }


DISCRETE_SHARE = 0.5
DISCRETE_PEAK = 100.0  # a bin this many times its block's median power is a discrete component


def discrete_share(x: np.ndarray) -> float:
    """The share of the signal's power in discrete spectral lines: bins above DISCRETE_PEAK times
    the median power of their block (1/256 of the band), 0 to 1."""
    power = np.abs(np.fft.rfft(x - np.mean(x))) ** 2
    blocks = max(1, min(256, power.size // 64))
    usable = power[: power.size // blocks * blocks].reshape(blocks, -1)
    peaks = usable > DISCRETE_PEAK * np.median(usable, axis=1, keepdims=True)
    total = usable.sum()
    return float(usable[peaks].sum() / total) if total > 0 else 0.0


def _check_signal(x, fs) -> np.ndarray:
    x = np.asarray(x, dtype=float).ravel()
    if fs is None or not np.isfinite(fs) or fs <= 0:
        raise AnalysisError("the sample rate must be a positive number of Hz")
    if x.size < MIN_SAMPLES:
        raise AnalysisError(f"the signal has {x.size} samples; at least {MIN_SAMPLES} are needed")
    if not np.all(np.isfinite(x)):
        raise AnalysisError("the signal contains NaN or infinite values")
    if np.ptp(x) == 0:
        raise AnalysisError("the signal is constant")
    return x


def analyze(x: np.ndarray, fs: float, *, n_balls: int, ball_diameter: float, pitch_diameter: float,
            contact_angle_deg: float = 0.0, speed_hz: float | None = None, omega: np.ndarray | None = None,
            band: str | tuple[float, float] | None = "kurtogram", prewhitening: bool | str = "auto",
            harmonics: int = 5, tolerance: float = 0.02, threshold_db: float = 6.0,
            noise_floor: float = DEFAULT_NOISE_FLOOR, calibration: Calibration = CALIBRATION,
            checkpoint: Callable[[], None] | None = None) -> Analysis:
    """Envelope analysis of a vibration signal of a rolling-element bearing.

    Parameters
    ----------
    x : signal (any unit; accelerations in m/s^2 from the engine)
    fs : sample rate, Hz
    n_balls, ball_diameter, pitch_diameter, contact_angle_deg : bearing geometry (m, degrees)
    speed_hz : constant shaft speed, Hz; or
    omega : shaft speed at every sample, rad/s (a varying speed switches to shaft orders)
    band : ``"kurtogram"`` (the band of largest spectral kurtosis), ``(low, high)`` Hz, or
        ``None``/``"full"`` for the whole band
    prewhitening : cepstral pre-whitening (discrete/random separation) before the band-pass:
        True, False, or ``"auto"``: when discrete components (gear mesh, shaft harmonics) carry
        more than DISCRETE_SHARE of the power (:func:`discrete_share`), the signal is analysed
        with and without it and the more confident diagnosis kept (measured on the evaluation
        set: whitening unmasks some signals and costs others their resonance band)
    harmonics, tolerance, threshold_db : family search, see :func:`evaluate_families`
    noise_floor : RMS of the white noise of the sensor, units of ``x`` (default 0.01: about
        1 mg, an industrial accelerometer, for signals in m/s^2).  Spectral kurtosis and SES
        lines are judged against it as well as against the signal's own floor, and a line must
        reach the noise's power in the band in the SES to count, so that a noise-free simulated
        signal is judged as a real sensor would see it; 0 disables it.
    calibration : the diagnosis' logistic model (:class:`~app.analysis.faults.Calibration`)
    checkpoint : called between the stages (and the kurtogram's levels); a job's stop check,
        which may raise to end the analysis

    Raises
    ------
    AnalysisError : empty, too short, non-finite or constant signal; no speed; a band outside
        0-fs/2.
    """
    x = _check_signal(x, fs)
    if omega is not None:
        omega = np.asarray(omega, dtype=float).ravel()
        if omega.size != x.size or not np.all(np.isfinite(omega)):
            raise AnalysisError("omega must be finite and as long as the signal")
        speed_hz = float(np.mean(omega)) / (2 * np.pi)
        spread = float(np.std(omega) / np.mean(omega)) if np.mean(omega) > 0 else 0.0
    elif speed_hz is None:
        raise AnalysisError("the shaft speed is needed: speed_hz or an omega channel")
    else:
        spread = 0.0
    if not speed_hz > 0:
        raise AnalysisError("the shaft speed must be positive")
    try:
        freqs = fault_frequencies(n_balls, ball_diameter, pitch_diameter, speed_hz, contact_angle_deg)
    except ValueError as exc:
        raise AnalysisError(f"bearing geometry: {exc}") from None

    duration = x.size / fs
    if not any(resolvable(spec, duration) for spec in fault_families(freqs, harmonics)
               if spec.name in DEFECT_FAMILIES):
        raise AnalysisError(f"the record ({duration:.3g} s) is shorter than three periods of every defect "
                            f"family (BPFO {freqs.bpfo:.3g} Hz, BPFI with its {freqs.shaft:.3g} Hz sidebands, "
                            f"2xBSF with its {freqs.ftf:.3g} Hz sidebands)")

    check = checkpoint or (lambda: None)
    # Whitened, then scaled back to the signal's RMS: the sensor noise floor stays in its unit.
    if prewhitening == "auto":
        if discrete_share(x) <= DISCRETE_SHARE:
            prewhitening = False
        else:
            views = [analyze(x, fs, n_balls=n_balls, ball_diameter=ball_diameter, pitch_diameter=pitch_diameter,
                             contact_angle_deg=contact_angle_deg, speed_hz=None if omega is not None else speed_hz,
                             omega=omega, band=band, prewhitening=choice, harmonics=harmonics, tolerance=tolerance,
                             threshold_db=threshold_db, noise_floor=noise_floor, calibration=calibration,
                             checkpoint=checkpoint) for choice in (False, True)]
            return max(views, key=lambda view: view.diagnosis.confidence)
    signal = x
    if prewhitening:  # whitened, then scaled back to the signal's RMS: the noise floor keeps its unit
        white = prewhiten(x)
        signal = white * (np.std(x) / np.std(white))
    check()
    kurtogram = None
    if band == "kurtogram":
        # The envelope must hold the highest line searched (and its sidebands) twice over.
        highest = harmonics * max(freqs.bpfi + freqs.shaft, freqs.edf + freqs.ftf, freqs.bpfo)
        peak_speed = float(np.max(omega)) / (2 * np.pi) if omega is not None else speed_hz
        kurtogram = fast_kurtogram(signal, fs, noise_floor=noise_floor,
                                   min_bandwidth=2 * highest * peak_speed / speed_hz, checkpoint=check)
        chosen, source = kurtogram.band, "kurtogram"
    elif band is None or band == "full":
        chosen, source = (0.0, fs / 2), "full"
    else:
        chosen, source = (float(band[0]), float(band[1])), "manual"
        if not 0 <= chosen[0] < chosen[1] <= fs / 2:
            raise AnalysisError(f"band {chosen[0]:g}-{chosen[1]:g} Hz does not fit in 0-{fs / 2:g} Hz")

    check()
    filtered = bandpass(signal, fs, chosen)
    # The sensor's noise, as a seeded white signal through the same chain: its SES median is the
    # lowest floor a line is judged against.
    noise = np.random.default_rng(0).normal(0.0, noise_floor, x.size) if noise_floor > 0 else None
    if omega is not None and spread > VARIABLE_SPEED:
        domain = "order"
        spectrum_x, spectrum = envelope_order_spectrum(signal, omega, fs, chosen)
        noise_ses = None if noise is None else envelope_order_spectrum(noise, omega, fs, chosen)[1]
        search = freqs.orders()
    else:
        domain = "frequency"
        spectrum_x, spectrum = squared_envelope_spectrum(signal, fs, chosen)
        noise_ses = None if noise is None else squared_envelope_spectrum(noise, fs, chosen)[1]
        search = freqs
    check()
    floor = 0.0 if noise_ses is None else float(np.median(noise_ses[1:]))
    band_noise_power = noise_floor**2 * (chosen[1] - chosen[0]) / (fs / 2)
    # A family is searched where the record holds three of its periods (and of its sidebands'):
    # the others are reported as unresolved, not as absent (docs/decisions.md).
    specs = fault_families(search, harmonics)
    length = duration * (speed_hz if domain == "order" else 1.0)  # in revolutions for orders
    families = evaluate_families(spectrum_x, spectrum, [s for s in specs if resolvable(s, length)], tolerance,
                                 threshold_db, floor, noise_power=band_noise_power)
    found = {f.name: f for f in families}
    families = [found.get(s.name) or FamilyResult(s.name, s.base, sideband_label=s.sideband_label, sideband=s.sideband,
                                                  resolvable=False) for s in specs]
    sk = kurtogram.max_kurtosis if kurtogram is not None else band_kurtosis(signal, fs, chosen, noise_floor)
    return Analysis(
        fs=fs, band=chosen, band_source=source, band_kurtosis=sk, kurtogram=kurtogram, speed_hz=speed_hz,
        speed_spread=spread, domain=domain, frequencies=search, spectrum_x=spectrum_x,
        spectrum=spectrum, families=families,
        diagnosis=diagnose(families, calibration),
        noise_floor=noise_floor, tolerance=tolerance, threshold_db=threshold_db,
        metrics_raw=signal_metrics(x), metrics_band=signal_metrics(filtered), prewhitened=bool(prewhitening),
    )


def analyze_result(result, channel: str = "acc_sensor", **options) -> Analysis:
    """:func:`analyze` for a :class:`~app.engine.SimulationResult`: its bearing and its speed."""
    bearing = result.scenario["bearing"]
    omega = result.channels.get("omega")
    if omega is None:
        options.setdefault("speed_hz", result.scenario["operation"]["speed_hz"])
    return analyze(result.channels[channel], result.sample_rate, n_balls=bearing["n_balls"],
                   ball_diameter=bearing["ball_diameter"], pitch_diameter=bearing["pitch_diameter"],
                   contact_angle_deg=bearing["contact_angle_deg"], omega=omega, **options)
