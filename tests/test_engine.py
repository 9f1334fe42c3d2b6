"""The engine's contract: convergence, determinism, profiles, progress, cancellation, failures."""

import math

import numpy as np
import pytest

from app.engine import (
    ENGINE_VERSION,
    SimulationCancelled,
    SimulationDiverged,
    simulate,
)
from app.engine.decimation import Decimator, antialias_taps
from app.scenario import load_scenario
from tests.helpers import prescribed, pulse_intervals

CAGE_RATIO = (1 - 0.00794 / 0.03932) / 2
DEFECTS = {
    "outer": {"location": "outer"},
    "inner": {"location": "inner"},
    "ball": {"location": "ball"},
}


def rms(x):
    return float(np.sqrt(np.mean(x**2)))


@pytest.mark.parametrize("integrator", ["exponential", "rk4"])
@pytest.mark.parametrize("location", ["outer", "inner", "ball"])
def test_halving_the_internal_step_changes_the_rms_of_acc_x_by_less_than_1_percent(location, integrator):
    runs = [simulate(prescribed([DEFECTS[location]], outputs=["acc_x"],
                                simulation={"duration": 0.3, "internal_step": h, "integrator": integrator}))
            for h in (5e-6, 2.5e-6)]
    assert runs[0].internal_step == 5e-6 and runs[1].internal_step == 2.5e-6
    coarse, fine = (rms(r["acc_x"]) for r in runs)
    assert abs(coarse / fine - 1) < 0.01


VIBRATION = ["acc_x", "acc_y", "acc_pedestal_x", "acc_pedestal_y", "acc_sensor", "fx", "fy"]
EVERY_DEFECT = {
    "healthy": [],
    "outer": [{"location": "outer"}],
    "inner": [{"location": "inner"}],
    "ball": [{"location": "ball"}],
    "outer hr1": [{"location": "outer", "shape": "hr1"}],
    "outer hr3": [{"location": "outer", "length": 0.004, "width": 0.002, "shape": "hr3"}],
    "outer hr4": [{"location": "outer", "width": 0.01, "shape": "hr4"}],
    "outer and inner": [{"location": "outer"}, {"location": "inner", "angle_deg": 90}],
}


@pytest.mark.parametrize("mode", ["prescribed", "bench"])
@pytest.mark.parametrize("defect", list(EVERY_DEFECT))
def test_the_default_step_is_within_a_percent_of_a_four_times_finer_one(defect, mode):
    operation = {"mode": mode, "speed_hz": 12, "load_n": -30000, **({"start": "steady"} if mode == "bench" else {})}
    scenario = {"defects": EVERY_DEFECT[defect], "operation": operation, "outputs": VIBRATION,
                "simulation": {"duration": 0.12, "sample_rate": 50000}}
    default = simulate(scenario)
    scenario["simulation"]["internal_step"] = default.internal_step / 4
    fine = simulate(scenario)
    for channel in VIBRATION:
        error = rms(default[channel] - fine[channel]) / rms(fine[channel])
        assert error < 0.01, (channel, error)


def test_defect_edges_are_located_so_a_ball_spall_converges_under_both_integrators():
    scenario = prescribed([DEFECTS["ball"]], simulation={"duration": 0.12}, outputs=["acc_y"])
    runs = {h: simulate({**scenario, "simulation": {**scenario["simulation"], "internal_step": h}})
            for h in (10e-6, 5e-6, 2.5e-6)}
    rk4 = {h: simulate({**scenario, "simulation": {**scenario["simulation"], "internal_step": h,
                                                   "integrator": "rk4"}}) for h in (5e-6, 1.25e-6)}
    exponential = rms(runs[10e-6]["acc_y"] - runs[2.5e-6]["acc_y"]) / rms(runs[2.5e-6]["acc_y"])
    # RK4 locates the edges too (engine 0.5): stepped over, its error was 2.6 % at 5 us.
    located = rms(rk4[5e-6]["acc_y"] - rk4[1.25e-6]["acc_y"]) / rms(rk4[1.25e-6]["acc_y"])
    assert exponential < 0.01 and located < 0.005
    assert rms(runs[2.5e-6]["acc_y"] - rk4[1.25e-6]["acc_y"]) < 0.002 * rms(rk4[1.25e-6]["acc_y"])


def test_same_scenario_and_seed_give_the_same_bits():
    scenario = prescribed([{"location": "inner"}], bearing={"slip": {"mode": "random", "angle": 0.02}},
                          noise={"snr_db": 10}, simulation={"duration": 0.2, "seed": 7})
    a, b = simulate(scenario), simulate(scenario)
    assert a.channels.keys() == b.channels.keys()
    for name in a.channels:
        assert a[name].tobytes() == b[name].tobytes(), name
    assert a.scenario_hash == b.scenario_hash == load_scenario(scenario).content_hash()


def release_starts(seed=0, mode="random", fraction=0.0):
    scenario = prescribed([{"location": "outer"}],
                          bearing={"slip": {"mode": mode, "angle": 0.02, "fraction": fraction}},
                          simulation={"duration": 1.0, "seed": seed, "sample_rate": 100000},
                          outputs=[f"ball_release_{j}" for j in range(1, 10)])
    r = simulate(scenario)
    return np.sort([s for j in range(1, 10) for s, _ in pulse_intervals(r[f"ball_release_{j}"], r["time"])])


def test_random_slip_moves_impacts_by_a_seeded_jitter_of_the_expected_size():
    nominal = release_starts(mode="off")
    seed0, again, seed1 = release_starts(0), release_starts(0), release_starts(1)
    assert np.array_equal(seed0, again)
    assert len(seed0) == len(seed1) == len(nominal)
    assert not np.array_equal(seed0, seed1)
    # A ball in the load zone is shifted by eps * phi_slip / 2, eps in [0, 1]: earlier impacts by
    # up to 0.01 rad of cage angle.
    shift = nominal - seed0
    max_shift = 0.01 / (2 * math.pi * 10 * CAGE_RATIO)
    assert shift.min() >= -1e-5 and shift.max() <= max_shift + 1e-5
    assert np.std(shift) > 0.1 * max_shift  # really random, not constant
    fixed = nominal - release_starts(mode="fixed", fraction=1.0)
    assert np.allclose(fixed, max_shift, atol=2e-5)  # fixed: always the full shift


def test_speed_ramp_integrates_the_cage_angle():
    # 5 -> 15 Hz in 1 s: the cage angle is the integral of the speed, not omega_c * t.
    scenario = prescribed([{"location": "outer", "angle_deg": 270}],
                          operation={"mode": "prescribed", "speed_profile": [[0, 5], [1, 15]]},
                          simulation={"duration": 1.0, "sample_rate": 100000},
                          outputs=["omega"] + [f"ball_release_{j}" for j in range(1, 10)])
    r = simulate(scenario)
    t = r["time"]
    assert r["omega"] == pytest.approx(2 * np.pi * (5 + 10 * t), rel=1e-12)
    for j in range(1, 10):
        for start, _ in pulse_intervals(r[f"ball_release_{j}"], t):
            turned = 2 * np.pi * CAGE_RATIO * (5 * start + 5 * start**2)  # integral of omega_c
            ball = (2 * np.pi * (j - 1) / 9 + turned) % (2 * np.pi)
            # The first sample inside the defect: at most one sample period of cage travel past it.
            one_sample = 2 * np.pi * CAGE_RATIO * (5 + 10 * start) / 100000
            assert 0 <= ball - np.deg2rad(270) < one_sample * 1.001


def test_load_profile_is_applied_exactly_and_the_shaft_follows_it():
    scenario = prescribed(operation={"mode": "prescribed", "load_profile": [[0, -10000], [0.1, -10000], [0.3, -30000]]},
                          simulation={"duration": 0.5, "sample_rate": 20000}, outputs=["load", "ys", "yp"])
    r = simulate(scenario)
    expected = np.interp(r["time"], [0, 0.1, 0.3], [-10000, -10000, -30000])
    assert np.array_equal(r["load"], expected) or r["load"] == pytest.approx(expected, rel=1e-12)
    late = r["time"] > 0.4
    early = r["time"] < 0.09
    # Three times the load: the shaft sinks about three times as far (the springs dominate).
    ratio = np.mean(r["ys"][late]) / np.mean(r["ys"][early])
    assert 2.8 < ratio < 3.1


def test_two_coincident_defects_release_twice_as_much():
    one = simulate(prescribed([{"location": "outer", "shape": "hr1"}], simulation={"duration": 0.1},
                              outputs=["ball_release_7"]))
    two = simulate(prescribed([{"location": "outer", "shape": "hr1"}] * 2, simulation={"duration": 0.1},
                              outputs=["ball_release_7"]))
    assert one["ball_release_7"].max() > 0
    assert two["ball_release_7"] == pytest.approx(2 * one["ball_release_7"], rel=1e-12)


def test_result_provenance_time_base_and_record_window():
    r = simulate(prescribed(simulation={"duration": 0.3, "record_from": 0.1, "sample_rate": 25000},
                            outputs=["acc_x", "fy"]))
    assert list(r.channels) == ["time", "acc_x", "fy"]
    assert r.engine_version == ENGINE_VERSION and r.sample_rate == 25000
    assert r["time"][0] == pytest.approx(0.1) and r["time"].size == 5000
    assert np.diff(r["time"]) == pytest.approx(np.full(4999, 1 / 25000))
    assert r.wall_time > 0 and r.internal_steps * r.internal_step >= 0.3
    assert r.info()["units"]["fy"] == "N"


@pytest.mark.parametrize("mode", ["prescribed", "bench"])
def test_a_later_record_start_gives_the_same_samples_as_the_full_record(mode):
    base = prescribed([{"location": "outer"}], operation={"mode": mode},
                      simulation={"duration": 0.6, "sample_rate": 2000}, outputs=["omega", "load", "acc_x"])
    full = simulate(base)
    late = simulate({**base, "simulation": {**base["simulation"], "record_from": 0.5}})
    keep = full["time"] >= 0.5 - 1e-12
    assert np.array_equal(late["time"], full["time"][keep])
    for name in ("omega", "load", "acc_x"):
        assert late[name] == pytest.approx(full[name][keep], rel=1e-9, abs=1e-12), name


def test_measurement_noise_has_the_requested_snr():
    base = prescribed([{"location": "outer"}], simulation={"duration": 0.5}, outputs=["acc_x", "acc_sensor"])
    clean = simulate(base)
    noisy = simulate({**base, "noise": {"snr_db": 6.0, "channels": ["acc_x"]}})
    noise = noisy["acc_x"] - clean["acc_x"]
    snr = 10 * np.log10(np.var(clean["acc_x"]) / np.var(noise))
    assert snr == pytest.approx(6.0, abs=0.2)
    assert np.array_equal(noisy["acc_sensor"], clean["acc_sensor"])  # only the listed channels


def test_progress_is_reported_and_returning_false_cancels():
    seen = []  # one report per chunk of CHUNK_STEPS steps (0.33 s at 20 us)
    simulate(prescribed(simulation={"duration": 1.5}), progress=seen.append)
    assert len(seen) > 3 and seen == sorted(seen) and seen[-1] == 1.0
    calls = []

    def stop_at_half(fraction):
        calls.append(fraction)
        return fraction < 0.5

    with pytest.raises(SimulationCancelled, match="cancelled at t ="):
        simulate(prescribed(simulation={"duration": 1.5}), progress=stop_at_half)
    assert calls[-1] >= 0.5 and calls[-1] < 1.0


def test_a_diverging_simulation_stops_with_when_and_why():
    # A resonator at 99 kHz with the step forced to 10 us is beyond RK4's stability limit.
    scenario = prescribed(bearing={"resonator": {"mass": 1.0, "damping": 9424.8, "stiffness": 3.9e11}},
                          simulation={"duration": 0.5, "internal_step": 1e-5, "integrator": "rk4"})
    # It blows up within the 60 ms lead-in that precedes t = 0 (negative times).
    with pytest.raises(SimulationDiverged, match=r"diverged at t = -?0\.\d+ s") as info:
        simulate(scenario)
    assert -0.07 < info.value.time < 0.01


def test_a_stiffer_resonator_gets_a_smaller_rk4_step_and_a_larger_exponential_one():
    stiff = {"resonator": {"mass": 1.0, "damping": 9424.8, "stiffness": 3.9e11}}  # 99 kHz
    rk4 = {"duration": 0.01, "integrator": "rk4"}
    default = simulate(prescribed(simulation=rk4))
    r = simulate(prescribed(bearing=stiff, simulation=rk4))
    assert r.internal_step < default.internal_step / 5
    assert np.all(np.isfinite(r["acc_sensor"]))
    # The exponential integrator solves the resonator exactly; what the mode puts into the
    # remainder N still sets its step (app.engine.stepping), about three times RK4's.
    scenario = prescribed([DEFECTS["outer"]], bearing=stiff, simulation={"duration": 0.1}, outputs=["acc_sensor"])
    coarse = simulate(scenario)
    assert coarse.internal_step > 2.5 * r.internal_step and "107 kHz" in coarse.metadata["step_limited_by"]
    scenario["simulation"]["internal_step"] = coarse.internal_step / 4
    fine = simulate(scenario)
    assert rms(coarse["acc_sensor"] - fine["acc_sensor"]) < 0.01 * rms(fine["acc_sensor"])


def test_decimation_passes_the_band_and_rejects_what_would_alias():
    factor, fs = 5, 10000.0
    taps = antialias_taps(factor)
    n = 200000
    t = np.arange(n) / (fs * factor)
    gains = {}
    for f in (0.1 * fs, 0.4 * fs, 0.5 * fs, 0.7 * fs, 1.3 * fs):
        dec = Decimator(taps, factor, first=0, n_out=n // factor - 400, filtered=np.array([True]))
        x = np.sin(2 * np.pi * f * t)[None, :]
        for start in range(0, n, 7777):  # uneven chunks
            dec.push(x[:, start:start + 7777], start)
        assert dec.done
        gains[f / fs] = rms(dec.out[0, 200:-200]) / rms(x[0])
    assert gains[0.1] == pytest.approx(1, abs=1e-3) and gains[0.4] == pytest.approx(1, abs=2e-3)
    for f in (0.5, 0.7, 1.3):
        assert 20 * np.log10(gains[f]) < -55


def test_decimation_is_aligned_and_independent_of_chunking():
    factor = 4
    taps = antialias_taps(factor)
    x = np.random.default_rng(0).normal(size=(2, 6000))
    outs = []
    for chunk in (6000, 333, 1):
        dec = Decimator(taps, factor, first=1040, n_out=1000, filtered=np.array([True, False]))
        for start in range(0, 6000, chunk):
            dec.push(x[:, start:start + chunk], start)
        outs.append(dec.out.copy())
    # The record starts after several chunks (record_from > 0): chunking must not shift it.
    assert np.allclose(outs[0], outs[1], rtol=0, atol=1e-12) and np.allclose(outs[0], outs[2], rtol=0, atol=1e-12)
    assert np.array_equal(outs[0][1], x[1, 1040:1040 + 4 * 1000:4])  # point-sampled rows: exact samples
    # A centred linear-phase filter: a smooth signal comes out where it went in.
    smooth = np.sin(2 * np.pi * np.arange(5000) / 400.0)[None, :]
    dec = Decimator(taps, factor, first=40, n_out=1000, filtered=np.array([True]))
    dec.push(smooth, 0)
    assert dec.out[0] == pytest.approx(smooth[0, 40:4040:4], abs=1e-3)


@pytest.mark.parametrize("factor", [2, 3, 5, 12, 301])
def test_the_polyphase_filter_is_the_windowed_dot_product(factor):
    from app.engine.decimation import _fir_rows

    rng = np.random.default_rng(factor)
    for taps in (antialias_taps(factor), rng.normal(size=7)):  # taps a multiple of the factor or not
        x = rng.normal(size=(3, 40 * factor + taps.size + 11))
        first = 5
        n = (x.shape[1] - first - taps.size) // factor + 1
        out = np.empty((3, n))
        _fir_rows(x, taps, first, factor, n, out)
        windows = np.stack([x[:, first + k * factor:first + k * factor + taps.size] for k in range(n)], axis=1)
        assert np.abs(out - windows @ taps).max() < 1e-12 * np.abs(x).max() * np.abs(taps).sum()


def test_each_ball_enters_the_load_zone_once_per_cage_turn():
    from app.engine.kernel import update_slip
    from app.engine.model import P_CAGE_RATIO, build_model

    model = build_model(load_scenario(prescribed(bearing={"slip": {"mode": "random"}})))
    n_b, p = model.n_balls, model.params
    table = np.random.default_rng(0).uniform(size=(n_b, 40))
    offsets = model.ball_base_angles.copy()
    state = [np.zeros(n_b, dtype=np.int64), np.zeros(n_b, dtype=np.int64), np.zeros(n_b)]
    turns = 12.3
    for theta_s in np.linspace(0, 2 * np.pi * turns / p[P_CAGE_RATIO], 200000):
        update_slip(theta_s, -30000.0, p, model.ball_base_angles, table, *state, offsets,
                    np.cos(offsets), np.sin(offsets))
    passes = state[1]
    assert np.all((passes >= int(turns)) & (passes <= int(turns) + 1)), passes


def test_a_slipping_bearing_under_a_small_load_starts_at_rest():
    r = simulate(prescribed(operation={"mode": "prescribed", "load_n": -100},
                            bearing={"slip": {"mode": "fixed", "angle": 0.01, "fraction": 1.0}},
                            simulation={"duration": 0.01}, outputs=["acc_y", "acc_x"]))
    # Under -100 N the pedestal sags more than the shaft: the upper balls carry the load.  The
    # equilibrium is solved with the offsets of those zones, so nothing jumps at t = 0 (the y
    # acceleration was 2.3e-3 m/s^2 when the zones were guessed from the load alone; 1e-5 with
    # RK4, 4e-5 with the exponential integrator, against some 100 m/s^2 under a defect).
    assert abs(r["acc_y"][0]) < 1e-4
    assert np.abs(r["acc_x"]).max() < 0.01


def test_a_narrow_defect_at_high_speed_is_crossed_in_several_steps():
    b, speed = 0.00015, 300.0
    r = simulate(prescribed([{"location": "outer", "width": b, "shape": "hr1"}],
                            operation={"mode": "prescribed", "speed_hz": speed},
                            simulation={"duration": 0.05, "sample_rate": 1_000_000},
                            outputs=[f"ball_release_{j}" for j in range(1, 10)]))
    crossing = 2 * np.arcsin(b / (0.03932 + 0.00794)) / (2 * np.pi * speed * CAGE_RATIO)
    assert r.internal_step <= crossing / 10
    pulses = [e - s for j in range(1, 10) for s, e in pulse_intervals(r[f"ball_release_{j}"], r["time"])]
    bpfo = 9 * speed * CAGE_RATIO
    assert abs(len(pulses) - bpfo * 0.05) <= 9  # every pass seen (partial ones at the edges)
    assert np.mean(pulses) == pytest.approx(crossing, rel=0.05)  # pulses are ~8 samples long


def test_a_heavy_load_is_not_mistaken_for_a_runaway():
    r = simulate(prescribed(operation={"mode": "prescribed", "load_n": -2e5},
                            bearing={"shaft": {"mass": 3.2638, "damping": 1376.8, "stiffness": 1e7},
                                     "pedestal": {"mass": 6.638, "damping": 2210.7, "stiffness": 2e6}},
                            simulation={"duration": 0.02}, outputs=["ys", "yp"]))
    assert r["yp"].mean() < -5e-3  # the static sag alone is over 5 mm


def test_offsets_past_two_pi_still_meet_the_defect():
    from app.engine.kernel import ball_releases
    from app.engine.model import P_CAGE_RATIO, build_model

    model = build_model(load_scenario(prescribed([{"location": "outer", "angle_deg": 0, "shape": "hr1"}])))
    release = np.zeros(1)
    # The cage 0.0005 rad short of a full turn, the ball offset past 2 pi (64 balls with slip):
    # the ball sits 0.0005 rad inside the defect.
    theta_s = -0.0005 / model.params[P_CAGE_RATIO]
    for offset in (0.001, 2 * np.pi + 0.001, -2 * np.pi + 0.001):
        ball_releases(theta_s, model.params, model.race_defects, model.ball_defects, np.array([offset]), release)
        assert release[0] > 0, offset


def test_the_record_ends_before_duration():
    r = simulate(prescribed(simulation={"duration": 0.1, "sample_rate": 12000, "record_from": 0.00004}))
    assert r["time"][0] >= 0.00004 and r["time"][-1] < 0.1
    assert r["time"].size == 1199  # samples 1 .. 1199 of the 12 kHz grid
    with pytest.raises(Exception, match="leaves no sample"):
        load_scenario(prescribed(simulation={"duration": 0.01, "sample_rate": 100, "record_from": 0.009999}))
