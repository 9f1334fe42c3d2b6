"""The engine away from the paper's values (issue 13): step, defect geometry, shape, slip,
sampling and cage angle, each against theory or a converged RK4 reference."""

import math

import numpy as np
import pytest

from app.engine import simulate
from app.engine.model import build_model, sagitta
from app.scenario import load_scenario
from tests.helpers import prescribed, pulse_intervals

D_B, D_P = 0.00794, 0.03932
CAGE_RATIO = (1 - D_B / D_P) / 2
SPIN_RATIO = D_P / (2 * D_B) * (1 - (D_B / D_P) ** 2)
VIBRATION = ["acc_x", "acc_y", "acc_pedestal_x", "acc_pedestal_y", "acc_sensor"]


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def worst_error(run, reference, channels=VIBRATION):
    return max(rms(run[c] - reference[c]) / rms(reference[c]) for c in channels)


def rk4(scenario, h):
    return simulate({**scenario, "simulation": {**scenario["simulation"], "integrator": "rk4", "internal_step": h}})


def test_light_bodies_get_a_step_from_their_own_modes_and_stay_within_a_percent():
    # A 0.3 kg shaft on a 0.5 kg pedestal at 30 kN: a mode at 26 kHz that moves the contact.  At
    # the fixed 20 us step of engine 0.4 the error was 9.4 % on acc_pedestal_y.
    scenario = prescribed([{"location": "outer"}], outputs=VIBRATION, simulation={"duration": 0.06},
                          bearing={"shaft": {"mass": 0.3, "damping": 1376.8, "stiffness": 7.42e7},
                                   "pedestal": {"mass": 0.5, "damping": 2210.7, "stiffness": 1.51e7}})
    default = simulate(scenario)
    assert default.internal_step < 10e-6
    assert "26.2 kHz" in default.metadata["step_limited_by"]
    assert worst_error(default, rk4(scenario, 0.25e-6)) < 0.01
    # The paper's bodies keep the 20 us step.
    assert simulate(prescribed([{"location": "outer"}], simulation={"duration": 0.01})).internal_step == 20e-6


@pytest.mark.parametrize("window, outer_ratio", [("rolling", 1.0), ("paper", D_B / (D_P + D_B))])
def test_a_ball_spall_meets_the_outer_race_while_the_ball_spins_through_its_span(window, outer_ratio):
    w = 0.003
    scenario = prescribed([{"location": "ball", "ball": 4, "width": w, "window": window}],
                          simulation={"duration": 0.1, "sample_rate": 200000}, outputs=["ball_release_4"])
    r = simulate(scenario)
    outer_depth = sagitta(w, D_B) - sagitta(w, D_P + D_B)
    spin = 2 * math.pi * 10 * SPIN_RATIO
    pulses = [(s, e) for s, e in pulse_intervals(r["ball_release_4"], r["time"])
              if r["ball_release_4"][int(round(s * 200000))] == pytest.approx(outer_depth)]
    assert len(pulses) >= 2
    duration = np.median([e - s for s, e in pulses])
    # 2 asin(w / D_b) of spin angle: 5.1 ms rolling; the paper's window is 0.17 of it.
    assert duration == pytest.approx(2 * math.asin(w / D_B) * outer_ratio / spin, abs=1e-5)


@pytest.mark.parametrize("location, race, sign", [("outer", D_P + D_B, -1), ("inner", D_P - D_B, 1)])
def test_a_narrow_race_defect_releases_the_ball_sagitta_corrected_by_the_race_curvature(location, race, sign):
    b = 0.001
    ball = sagitta(b, D_B)
    expected = ball + sign * sagitta(b, race)  # -17 % outer, +25 % inner for the paper bearing
    assert expected / ball - 1 == pytest.approx(-0.167 if sign < 0 else 0.251, abs=0.002)
    for rule, depth in (("geometric", expected), ("paper", ball)):
        model = build_model(load_scenario(prescribed([{"location": location, "width": b, "depth_rule": rule}])))
        assert model.race_defects[0, 3] == pytest.approx(depth, rel=1e-12)
    r = simulate(prescribed([{"location": location, "width": b, "shape": "hr1"}],
                            simulation={"duration": 0.05, "sample_rate": 100000},
                            outputs=[f"ball_release_{j}" for j in range(1, 10)]))
    assert max(r[f"ball_release_{j}"].max() for j in range(1, 10)) == pytest.approx(expected, rel=1e-12)


def test_a_defect_given_only_its_width_is_round_and_the_result_says_what_was_defaulted():
    # A CWRU 0.007 in pit on the 6205: with the old default length (Table 2's 0.3 mm) it was an
    # elongated Hr3 defect with about 30 % more RMS than the round Hr2.
    scenario = {"bearing": {"designation": "6205"}, "operation": {"mode": "prescribed", "speed_hz": 29.95},
                "defects": [{"location": "outer", "width": 0.0001778}], "simulation": {"duration": 0.05},
                "outputs": ["acc_x"]}
    r = simulate(scenario)
    (defect,) = r.metadata["defects"]
    assert defect["shape"] == "hr2" and defect["axial_length"] == 0.0001778
    assert "length" in defect["defaulted"] and "width" not in defect["defaulted"]
    # The service stores the scenario with every default filled in: the same answer from there.
    stored = simulate(load_scenario(scenario).canonical_json())
    assert stored.metadata["defects"] == r.metadata["defects"]
    elongated = simulate({**scenario, "defects": [{"location": "outer", "width": 0.0001778, "length": 0.0003}]})
    assert elongated.metadata["defects"][0]["shape"] == "hr3" and elongated.metadata["defects"][0]["defaulted"] == [
        "angle_deg", "depth", "depth_rule", "hr1_threshold", "lambda", "shape"]


def impact_spacing_spread(n_balls, slip, seed=0):
    """Relative standard deviation of the spacing between successive balls' entries into an
    outer-race defect."""
    pitch = n_balls * D_B / math.pi * 1.6
    scenario = prescribed([{"location": "outer"}], bearing={"n_balls": n_balls, "pitch_diameter": pitch, "slip": slip},
                          simulation={"duration": 2.0, "sample_rate": 50000, "seed": seed},
                          outputs=[f"ball_release_{j}" for j in range(1, n_balls + 1)])
    r = simulate(scenario)
    starts = np.sort([s for j in range(1, n_balls + 1) for s, _ in pulse_intervals(r[f"ball_release_{j}"], r["time"])])
    spacing = np.diff(starts)[1:-1]
    return float(np.std(spacing) / np.mean(spacing))


def test_random_slip_by_default_spreads_the_impact_spacing_by_1_5_percent():
    # Engine 0.4's default angle of 0.01 rad gave 0.3 % on the paper bearing.
    assert impact_spacing_spread(9, {"mode": "random", "angle": 0.01}) == pytest.approx(0.0029, abs=0.001)
    for n_balls in (9, 16):
        assert impact_spacing_spread(n_balls, {"mode": "random"}) == pytest.approx(0.015, abs=0.004)
    assert impact_spacing_spread(9, {"mode": "random", "spread": 0.03}) == pytest.approx(0.03, abs=0.006)


def test_slip_jumps_are_located_so_a_slipping_bearing_converges():
    # A slipping ball's angle jumps where it enters the load zone; stepped over (engine 0.4),
    # the jump made this light 17-ball rig with fixed slip and a deep Hr1 defect 4.3 % off its
    # converged reference.
    scenario = {"operation": {"mode": "prescribed", "speed_hz": 1.2, "load_n": -4800},
                "defects": [{"location": "inner", "angle_deg": 353, "width": 0.0042, "length": 0.0001,
                             "depth": 0.00015, "shape": "hr1"}],
                "bearing": {"n_balls": 17, "ball_diameter": 0.00407, "pitch_diameter": 0.0535, "contact_angle_deg": 12.5,
                            "ball_stiffness": 7.0e9,
                            "shaft": {"mass": 2.23, "stiffness": 8.4e6, "damping": 669},
                            "pedestal": {"mass": 0.49, "stiffness": 5.7e7, "damping": 755},
                            "resonator": {"mass": 0.126, "stiffness": 5.7e9, "damping": 1396},
                            "slip": {"mode": "fixed", "angle": 0.0375, "fraction": 0.28}},
                "outputs": VIBRATION, "simulation": {"duration": 0.1, "sample_rate": 64000}}
    assert worst_error(simulate(scenario), rk4(scenario, 0.125e-6)) < 0.01


def test_a_ball_spall_at_100_khz_is_anti_aliased_and_contact_forces_stay_physical():
    scenario = prescribed([{"location": "ball"}], simulation={"duration": 0.05, "sample_rate": 100000},
                          outputs=VIBRATION + [f"ball_force_{j}" for j in range(1, 10)])
    r = simulate(scenario)
    assert r.metadata["decimation_factor"] >= 2  # a filter between the internal grid and the output
    reference = rk4(scenario, 0.3125e-6)
    assert worst_error(r, reference) < 0.01
    for j in range(1, 10):
        assert r[f"ball_force_{j}"].min() >= 0.0


def test_the_initial_cage_angle_shifts_every_ball_and_can_be_drawn_from_the_seed():
    def first_entry(**operation):
        r = simulate(prescribed([{"location": "outer", "angle_deg": 270}], operation={"mode": "prescribed", **operation},
                                simulation={"duration": 0.2, "sample_rate": 100000}, outputs=["ball_release_1"]))
        return pulse_intervals(r["ball_release_1"], r["time"])[0][0], r.metadata["cage_angle_deg"]

    cage = 2 * math.pi * 10 * CAGE_RATIO
    t0, angle0 = first_entry()
    t20, angle20 = first_entry(cage_angle_deg=20)
    assert angle0 == 0 and angle20 == pytest.approx(20)
    assert t0 - t20 == pytest.approx(math.radians(20) / cage, abs=2e-5)  # ball 1 starts 20 deg closer
    drawn = [build_model(load_scenario(prescribed(operation={"mode": "prescribed", "cage_angle_deg": "random"},
                                                  simulation={"seed": seed}))).ball_base_angles[0] for seed in (0, 0, 1)]
    assert drawn[0] == drawn[1] != drawn[2]
