"""Envelope analysis and diagnosis (app.analysis) on simulated and synthetic signals."""

import numpy as np
import pytest

from app.analysis import (
    AnalysisError,
    AnalysisOptions,
    BearingGeometry,
    analyze,
    analyze_result,
    bandpass,
    fast_kurtogram,
    prewhiten,
    signal_metrics,
    squared_envelope_spectrum,
)
from app.analysis.faults import DEFECT_FAMILIES
from app.engine import fault_frequencies, simulate
from app.scenario import lookup_bearing

PAPER = BearingGeometry(n_balls=9, ball_diameter=0.00794, pitch_diameter=0.03932)
CASES = [("outer", "BPFO", "outer race"), ("inner", "BPFI", "inner race"), ("ball", "2xBSF", "ball")]


def simulated(location, designation="paper", speed=10.0, noise=None, shape="auto", duration=2.0):
    defects = [] if location is None else [{"location": location} if location == "ball"
                                           else {"location": location, "shape": shape}]
    scenario = {"bearing": {"designation": designation}, "defects": defects,
                "operation": {"mode": "prescribed", "speed_hz": speed},
                "simulation": {"duration": duration, "sample_rate": 50000},
                "outputs": ["acc_sensor", "omega"]}
    if noise is not None:
        scenario["noise"] = {"snr_db": noise, "channels": ["acc_sensor"]}
    return simulate(scenario)


@pytest.mark.parametrize("designation, speed", [("paper", 10.0), ("6205", 29.95)])
@pytest.mark.parametrize("location, family, label", CASES)
def test_simulated_defects_are_diagnosed_with_the_peak_at_theory(designation, speed, location, family, label):
    result = simulated(location, designation, speed)
    a = analyze_result(result)
    assert a.diagnosis.label == label, a.diagnosis
    assert 0.5 < a.diagnosis.confidence <= 1
    b = lookup_bearing(designation)
    theory = fault_frequencies(b.n_balls, b.ball_diameter, b.pitch_diameter, speed)
    expected = {"BPFO": theory.bpfo, "BPFI": theory.bpfi, "2xBSF": 2 * theory.bsf}[family]
    first = a.family(family).harmonics[0]
    assert first.detected and first.found == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("noise", [None, 10.0])
def test_a_healthy_bearing_is_called_healthy(noise):
    a = analyze_result(simulated(None, noise=noise))
    assert a.diagnosis.label == "healthy", a.diagnosis
    assert a.band_kurtosis < 5


def test_the_kurtogram_finds_the_sensor_resonance_at_50_khz():
    # Sharp (rectangular) impacts excite the ~16 kHz housing resonance; with measurement noise the
    # resonance band has the best signal-to-noise ratio, and the kurtogram goes there.
    result = simulated("outer", shape="hr1", noise=10.0)
    kurtogram = fast_kurtogram(result["acc_sensor"], result.sample_rate)
    resonance = np.sqrt(8.8826e9 * (1 / 6.638 + 1 / 1.0)) / (2 * np.pi)  # resonator on the pedestal
    assert 15e3 < resonance < 16.5e3
    low, high = kurtogram.band
    assert low <= resonance <= high and high - low <= 12.5e3
    assert analyze_result(result).diagnosis.label == "outer race"


def test_synthetic_modulated_impulse_train_is_recovered_to_one_bin():
    fs, duration, fault, resonance = 20000.0, 4.0, 87.3, 3000.0
    t = np.arange(int(fs * duration)) / fs
    rng = np.random.default_rng(1)
    x = np.zeros_like(t)
    impulse = np.exp(-600 * t[:200]) * np.sin(2 * np.pi * resonance * t[:200])
    for k, t0 in enumerate(np.arange(0.01, duration - 0.02, 1 / fault)):
        i = int(round(t0 * fs))
        x[i:i + 200] += (1 + 0.5 * np.cos(2 * np.pi * 7.0 * t0)) * impulse  # modulated by 7 Hz
    x += rng.normal(0, x.std(), x.size)  # 0 dB signal-to-noise ratio
    kurtogram = fast_kurtogram(x, fs)
    assert kurtogram.band[0] <= resonance <= kurtogram.band[1]
    freqs, ses = squared_envelope_spectrum(x, fs, kurtogram.band)
    band = (freqs > 50) & (freqs < 120)
    assert abs(freqs[band][np.argmax(ses[band])] - fault) <= freqs[1] - freqs[0]
    # The same through analyze(): a paper bearing turning at the speed whose BPFO is 87.3 Hz.
    speed = fault / fault_frequencies(9, 0.00794, 0.03932, 1.0).bpfo
    a = analyze(x, fs, PAPER, speed_hz=speed)
    assert a.diagnosis.label == "outer race"
    assert abs(a.family("BPFO").harmonics[0].found - fault) <= freqs[1] - freqs[0]


def test_a_run_up_gives_sharp_order_lines_at_the_bpfo_order():
    scenario = {"defects": [{"location": "outer", "shape": "hr1"}],
                "operation": {"mode": "prescribed", "speed_profile": [[0, 6], [3, 14]]},
                "simulation": {"duration": 3.0, "sample_rate": 25000}, "outputs": ["acc_sensor", "omega"]}
    result = simulate(scenario)
    a = analyze_result(result)
    assert a.domain == "order" and a.speed_spread > 0.1
    bpfo_order = fault_frequencies(9, 0.00794, 0.03932, 1.0).bpfo
    line = a.family("BPFO").harmonics[0]
    assert line.found == pytest.approx(bpfo_order, rel=0.005) and line.ratio_db > 20
    assert a.diagnosis.label == "outer race"
    # Without order tracking the same line smears over the speed range.
    fixed = analyze(result["acc_sensor"], result.sample_rate, PAPER, speed_hz=float(np.mean(result["omega"])) / (2 * np.pi))
    assert fixed.family("BPFO").harmonics[0].ratio_db < line.ratio_db - 10


@pytest.mark.parametrize(
    "signal, fs, message",
    [
        (np.array([]), 1000.0, "samples"),
        (np.full(5000, np.nan), 1000.0, "NaN"),
        (np.ones(5000), 1000.0, "constant"),
        (np.random.default_rng(0).normal(size=5000), None, "sample rate"),
        (np.random.default_rng(0).normal(size=2000), 100000.0, "shorter than three periods"),
    ],
)
def test_bad_signals_are_refused_with_a_reason(signal, fs, message):
    with pytest.raises(AnalysisError, match=message):
        analyze(signal, fs, PAPER, speed_hz=10.0)


def test_bad_band_and_missing_speed_are_refused():
    x = np.random.default_rng(0).normal(size=20000)
    with pytest.raises(AnalysisError, match="does not fit"):
        analyze(x, 10000.0, PAPER, speed_hz=10.0,
                options=AnalysisOptions(band=(1000.0, 6000.0)))
    with pytest.raises(AnalysisError, match="shaft speed"):
        analyze(x, 10000.0, PAPER)


def test_metrics_of_known_signals():
    t = np.arange(100000) / 10000
    sine = signal_metrics(3 * np.sin(2 * np.pi * 50 * t) + 7)
    assert sine.rms == pytest.approx(3 / np.sqrt(2), rel=1e-3)
    assert sine.crest_factor == pytest.approx(np.sqrt(2), rel=1e-3) and sine.kurtosis == pytest.approx(1.5, rel=1e-3)
    noise = signal_metrics(np.random.default_rng(0).normal(size=200000))
    assert noise.kurtosis == pytest.approx(3.0, abs=0.05)


def test_prewhitening_flattens_the_spectrum_and_bandpass_keeps_the_band():
    rng = np.random.default_rng(0)
    t = np.arange(20000) / 10000
    x = 100 * np.sin(2 * np.pi * 50 * t) + rng.normal(size=t.size)
    magnitude = np.abs(np.fft.rfft(prewhiten(x)))[1:-1]
    assert magnitude == pytest.approx(np.ones_like(magnitude), rel=1e-6)
    tone = np.sin(2 * np.pi * 1000 * t)
    assert np.std(bandpass(tone, 10000, (800, 1200))) == pytest.approx(np.std(tone), rel=0.01)
    assert np.std(bandpass(tone, 10000, (2000, 3000))) < 0.01 * np.std(tone)


def example_analysis(name: str, **noise):
    import json
    from pathlib import Path

    scenario = json.loads((Path(__file__).resolve().parent.parent / "examples" / f"{name}.json").read_text())
    if noise:
        scenario["noise"] = noise
    return analyze_result(simulate(scenario))


@pytest.mark.parametrize("name, label, other", [("case_a_outer", "outer race", "BPFI"),
                                                ("case_a_inner", "inner race", "BPFO"),
                                                ("case_a_ball", "ball", "BPFO")])
def test_a_textbook_case_is_confident_and_another_family_is_not_reported_from_its_residue(name, label, other):
    a = example_analysis(name)
    assert a.diagnosis.label == label and a.diagnosis.confidence >= 0.9, a.diagnosis
    # The other family's residue (a ball spall also strikes the races) is no answer.
    assert a.diagnosis.probabilities[DEFECT_FAMILIES[other]] < 0.05, a.diagnosis
    assert sum(a.diagnosis.probabilities.values()) == pytest.approx(1, abs=1e-3)
    # No spectral line is evidence for two families.
    claimed = [(round(line.found, 6), f.name) for f in a.families for line in f.lines if line.detected]
    assert len({frequency for frequency, _ in claimed}) == len(claimed)


@pytest.mark.parametrize("snr", [0.0, -5.0])
def test_an_outer_race_fault_in_noise_is_not_called_healthy(snr):
    # Kurtosis falls with noise while the envelope lines remain: the diagnosis follows the lines.
    a = example_analysis("cwru_like_outer", snr_db=snr, channels=["acc_sensor"])
    assert a.diagnosis.label == "outer race", a.diagnosis
    assert a.diagnosis.probabilities["healthy"] < 0.1


def test_a_strong_discrete_tone_is_separated_before_the_envelope():
    result = simulated("inner", "6205", 29.95, noise=10.0)
    x = result["acc_sensor"].astype(float)
    t = result["time"]
    masked = x + 5 * np.std(x) * np.sin(2 * np.pi * 23.3 * 29.95 * t)
    b = lookup_bearing("6205")
    a = analyze(masked, result.sample_rate, b.geometry, speed_hz=29.95)
    assert a.diagnosis.label == "inner race", a.diagnosis
    plain = analyze(x, result.sample_rate, b.geometry, speed_hz=29.95)
    assert plain.prewhitened and plain.diagnosis.label == "inner race"


@pytest.mark.parametrize("location", [None, "outer", "inner"])
def test_the_diagnosis_does_not_depend_on_the_signal_unit(location):
    # A measurement is analysed as it is: the same record in g, m/s^2 or volts gives the same answer.
    result = simulated(location, "6205", 29.95, noise=10.0)
    x = result["acc_sensor"].astype(float)
    b = lookup_bearing("6205")
    answers = []
    for factor in (1e-4, 1 / 9.80665, 1.0, 1e4):
        a = analyze(x * factor, result.sample_rate, b.geometry, speed_hz=29.95)
        answers.append((a.diagnosis.label, a.diagnosis.probabilities))
    label, reference = answers[0]
    for other, probabilities in answers[1:]:
        assert other == label
        assert all(abs(probabilities[k] - reference[k]) <= 1e-6 for k in reference), (reference, probabilities)


def test_impacts_without_a_fault_period_are_undetermined_not_healthy():
    # Impulsive, but at no family's period: a fault the envelope cannot place, named as such.
    rng = np.random.default_rng(1)
    fs, n = 12000.0, 120000
    x = rng.normal(0.0, 1.0, n)
    ring = np.exp(-np.arange(60) / 8.0) * np.sin(2 * np.pi * 3000 / fs * np.arange(60))
    for start in rng.choice(n - 60, 300, replace=False):
        x[start:start + 60] += 12 * ring
    b = lookup_bearing("6205")
    a = analyze(x, fs, b.geometry,
                speed_hz=29.95)
    assert a.impulsiveness > 3
    assert a.diagnosis.label == "undetermined", a.diagnosis
    assert a.diagnosis.confidence < 0.6 and len(a.diagnosis.candidates) >= 2
    assert "does not separate" in a.diagnosis.reason


def test_a_healthy_verdict_does_not_contradict_itself():
    a = analyze_result(simulated(None, noise=10.0))
    assert a.diagnosis.label == "healthy", a.diagnosis
    # It names the strongest family with its probability, never a family that "stands out".
    assert "stands out" not in a.diagnosis.reason and "probability" in a.diagnosis.reason


def test_a_diagnosis_of_no_family_is_undetermined_not_healthy():
    from app.analysis import diagnose

    d = diagnose([])
    assert d.label == "undetermined" and d.confidence == 0.0 and d.probabilities == {}


def test_a_recording_takes_its_speed_from_the_caller_then_the_file():
    from app.analysis.readers import Signal
    from app.analysis.recording import MissingSpeed, shaft_speed

    x = np.zeros(4)
    omega = np.full(4, 20 * np.pi)
    assert shaft_speed(Signal(x, 1e3, "a", omega=omega, speed_hz=9.0), 12.0) == (12.0, None, None)
    speed, column, source = shaft_speed(Signal(x, 1e3, "a", omega=omega, speed_hz=9.0))
    assert speed is None and column is omega and source == "the omega column"
    assert shaft_speed(Signal(x, 1e3, "a", speed_hz=9.0, speed_source="X130RPM")) == (9.0, None, "the file's X130RPM")
    with pytest.raises(MissingSpeed, match="the shaft speed is needed"):
        shaft_speed(Signal(x, 1e3, "a"))
