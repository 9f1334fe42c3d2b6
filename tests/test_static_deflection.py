"""A healthy bearing under constant load sits at the static solution of eq. 1."""

import numpy as np
import pytest
from scipy.optimize import fsolve

from app.engine import simulate
from tests.helpers import prescribed

G = 9.80665
MS, KS = 3.2638, 7.42e7
MP, KP = 6.638, 1.51e7
MR, KR = 1.0, 8.8826e9
KB, NB = 1.89e10, 9


def static_solution(load: float, cage_angle: float = 0.0) -> np.ndarray:
    """x_s, y_s, x_p, y_p, y_b of eq. 1 with all derivatives zero, solved on its own here."""
    theta = 2 * np.pi * np.arange(NB) / NB + cage_angle

    def contact(xs, ys, xp, yp):
        delta = np.maximum((xs - xp) * np.cos(theta) + (ys - yp) * np.sin(theta), 0.0)
        f = KB * delta**1.5
        return np.sum(f * np.cos(theta)), np.sum(f * np.sin(theta))

    def equations(z):
        xs, ys, xp, yp, yb = z * 1e-6
        fx, fy = contact(xs, ys, xp, yp)
        return np.array([
            KS * xs + fx,
            KS * ys + fy - (load - MS * G),
            KP * xp - fx,
            (KP + KR) * yp - KR * yb - fy + MP * G,
            KR * (yb - yp) + MR * G,
        ]) / 1e3

    guess = np.array([0.0, -300.0, 0.0, -300.0, -300.0]) * (abs(load) / 30000 + 0.01)
    z, info, ok, msg = fsolve(equations, guess, full_output=True, xtol=1e-12)
    assert ok == 1, msg
    return z * 1e-6


@pytest.mark.parametrize("load", [-2000.0, -10000.0, -30000.0, -80000.0])
def test_healthy_bearing_rests_at_the_static_solution(load):
    scenario = prescribed(operation={"mode": "prescribed", "load_n": load},
                          simulation={"duration": 0.2, "sample_rate": 20000},
                          outputs=["xs", "ys", "xp", "yp", "yb"])
    r = simulate(scenario)
    expected = static_solution(load)
    # The record starts in equilibrium (after the lead-in the balls roll, so the horizontal
    # displacements, tens of nanometres, follow the varying compliance) ...
    first = np.array([r[c][0] for c in ("ys", "yp", "yb")])
    assert first == pytest.approx(expected[[1, 3, 4]], rel=1e-3)
    # ... and stays there: over 0.2 s (seven ball passes) the mean of every vertical displacement
    # and of the bearing's own deflection y_s - y_p is within 1 % of the static solution.
    for i, name in [(1, "ys"), (3, "yp"), (4, "yb")]:
        assert np.mean(r[name]) == pytest.approx(expected[i], rel=0.01), name
    deflection = np.mean(r["ys"] - r["yp"])
    assert deflection == pytest.approx(expected[1] - expected[3], rel=0.01)
    # Varying compliance moves the shaft a little as the balls roll, never far.
    assert np.ptp(r["ys"] - r["yp"]) < 0.05 * abs(expected[1] - expected[3])


def test_the_equilibrium_is_found_with_a_ball_spall_on_its_edge_in_the_load_zone():
    # Powell's method stalls on this one (the spall's edge puts a kink in the contact force);
    # the fallback finds it.
    scenario = {"defects": [{"location": "ball"}], "bearing": {"slip": {"mode": "random"}},
                "operation": {"mode": "prescribed", "speed_hz": 33.2, "load_n": -18842.45, "cage_angle_deg": "random"},
                "simulation": {"duration": 0.02, "sample_rate": 20000, "seed": 723327596}, "outputs": ["ys", "yp"]}
    result = simulate(scenario)
    # At rest under 18.8 kN the shaft sits about 22 um below the pedestal, as for a healthy bearing.
    assert 15e-6 < result["yp"][0] - result["ys"][0] < 30e-6
