"""The paper's validation cases A, B and C (docs/model.md, section 7), in prescribed mode."""

import numpy as np
import pytest

from app.engine import fault_frequencies, simulate
from tests.helpers import envelope_spectrum, example, impact_times, pulse_intervals, spectral_peak

PAPER = fault_frequencies(9, 0.00794, 0.03932, 10.0)


@pytest.fixture(scope="module")
def case_a():
    """Case A at the paper's 0.1 ms output step, 4 s of each defect (0.25 Hz resolution)."""
    runs = {}
    for location in ("outer", "inner", "ball"):
        scenario = example(f"case_a_{location}", duration=4.0)
        scenario["outputs"] = ["acc_x", "ball_release_4"]
        runs[location] = simulate(scenario)
    return runs


@pytest.mark.parametrize("location, theory", [("outer", PAPER.bpfo), ("inner", PAPER.bpfi), ("ball", PAPER.edf)])
def test_case_a_envelope_spectrum_peaks_at_the_fault_frequency(case_a, location, theory):
    r = case_a[location]
    freqs, spectrum = envelope_spectrum(r["acc_x"], r.sample_rate)
    peak, ratio = spectral_peak(freqs, spectrum, 0.9 * theory, 1.1 * theory)
    assert peak == pytest.approx(theory, rel=0.01)
    assert ratio > 20  # a clear line, 20 dB above the local median


def test_case_a_outer_race_impulses_are_evenly_spaced_with_constant_amplitude(case_a):
    r = case_a["outer"]
    times = impact_times(r["acc_x"], r.sample_rate, min_spacing=0.5 / PAPER.bpfo)
    spacing = np.diff(times)
    assert len(times) > 100
    assert np.median(spacing) == pytest.approx(1 / PAPER.bpfo, rel=0.01)  # 0.0278 s
    peaks = np.array([np.abs(r["acc_x"][int(t * r.sample_rate) - 20:int(t * r.sample_rate) + 20]).max()
                      for t in times[1:-1]])
    assert peaks.std() / peaks.mean() < 0.1  # "nearly constant"


def test_case_a_inner_race_is_modulated_by_the_shaft(case_a):
    r = case_a["inner"]
    freqs, spectrum = envelope_spectrum(r["acc_x"], r.sample_rate)
    shaft, ratio = spectral_peak(freqs, spectrum, 8.0, 12.0)
    assert shaft == pytest.approx(10.0, rel=0.01) and ratio > 20
    for sideband in (PAPER.bpfi - 10, PAPER.bpfi + 10):
        peak, ratio = spectral_peak(freqs, spectrum, sideband - 1, sideband + 1)
        assert peak == pytest.approx(sideband, rel=0.01) and ratio > 10
    # Impacts inside the load zone, 1/BPFI apart; their count per revolution is about three.
    times = impact_times(r["acc_x"], r.sample_rate, min_spacing=0.5 / PAPER.bpfi, rel_height=0.2)
    spacing = np.diff(times)
    within = spacing[spacing < 1.5 / PAPER.bpfi]
    assert np.median(within) == pytest.approx(1 / PAPER.bpfi, rel=0.01)  # 0.018 s
    per_revolution = len(times) / (r["time"][-1] * 10.0)
    assert 2.0 <= per_revolution <= 4.0


def test_case_a_ball_defect_has_ftf_sidebands(case_a):
    r = case_a["ball"]
    freqs, spectrum = envelope_spectrum(r["acc_x"], r.sample_rate)
    for sideband in (PAPER.edf - PAPER.ftf, PAPER.edf + PAPER.ftf):
        peak, ratio = spectral_peak(freqs, spectrum, sideband - 1, sideband + 1)
        assert peak == pytest.approx(sideband, rel=0.01) and ratio > 10
    # The spall meets a race twice per ball revolution: released-deformation pulses at 2 x BSF.
    starts = [s for s, _ in pulse_intervals(r["ball_release_4"], r["time"])]
    assert np.median(np.diff(starts)) == pytest.approx(1 / PAPER.edf, rel=0.01)  # ~0.021 s


def test_case_b_two_defects_30_degrees_apart_give_impact_pairs_0_0209_s_apart():
    scenario = example("case_b_two_outer", duration=1.5, sample_rate=20000)
    scenario["outputs"] = ["acc_sensor"] + [f"ball_release_{j}" for j in range(1, 10)]
    r = simulate(scenario)
    expected = np.deg2rad(30) / (2 * np.pi * PAPER.ftf)  # tau = Phi / (x BPFO), 0.02088 s
    assert expected == pytest.approx(0.0209, rel=0.002)
    # Kinematics: each ball crosses the defect at 255 deg, then the one at 285 deg.
    delays = []
    for j in range(1, 10):
        starts = [s for s, _ in pulse_intervals(r[f"ball_release_{j}"], r["time"])]
        delays += list(np.diff(starts)[::2][: len(starts) // 2])
    assert len(delays) >= 4
    assert np.median(delays) == pytest.approx(expected, rel=0.03)
    # Dynamics: the impulses at the housing accelerometer alternate 0.0209 s and
    # 1/BPFO - 0.0209 s apart.  (In acc_x the ringing of one impact, ~20 ms long, adds to the
    # next, which shifts the envelope maxima.)
    times = impact_times(r["acc_sensor"], r.sample_rate, min_spacing=0.004)
    spacing = np.diff(times)
    long_gaps = spacing[spacing > 0.5 / PAPER.bpfo]
    short_gaps = spacing[spacing <= 0.5 / PAPER.bpfo]
    assert np.median(long_gaps) == pytest.approx(expected, rel=0.03)
    assert np.median(short_gaps) == pytest.approx(1 / PAPER.bpfo - expected, rel=0.05)
    assert abs(len(long_gaps) - len(short_gaps)) <= 2


def test_case_c_rectangular_release_lasts_2_53_ms_and_each_edge_gives_an_impulse():
    scenario = example("case_c_rectangular", duration=0.4, sample_rate=200000)
    r = simulate(scenario)
    # Ball 7 starts at 240 deg and reaches the defect at 270 deg first.
    (start, end), = pulse_intervals(r["ball_release_7"], r["time"])
    b, d_o = 0.00015, 0.03932 + 0.00794
    cage = (1 - 0.00794 / 0.03932) * 2 * np.pi * 1.0 / 2
    theory = 2 * np.arcsin(b / d_o) / cage
    assert theory == pytest.approx(2.53e-3, rel=0.002)
    assert end - start == pytest.approx(theory, rel=0.05)
    inside = r["ball_release_7"][(r["time"] >= start) & (r["time"] < end)]
    # The ball's sagitta over B less the outer race's (0.589 um; eq. 36 alone: 0.708 um)
    c_d = 0.00794 / 2 - np.sqrt((0.00794 / 2) ** 2 - (b / 2) ** 2) - (d_o / 2 - np.sqrt((d_o / 2) ** 2 - (b / 2) ** 2))
    assert np.all(inside == pytest.approx(c_d, rel=1e-12))  # flat: Hr1
    assert start == pytest.approx(np.deg2rad(30) / cage, abs=2e-5)
    # Entering and leaving each excite the housing accelerometer: an impulse at each edge.
    t, acc = r["time"], np.abs(r["acc_sensor"])
    quiet = acc[t < start - 1e-3].max()
    for edge in (start, end):
        window = (t >= edge - 1e-5) & (t < edge + 3e-4)
        assert acc[window].max() > 100 * quiet
        assert t[window][np.argmax(acc[window])] - edge < 1e-4
