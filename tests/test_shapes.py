import math

import numpy as np
import pytest

from app.engine.model import R_DEPTH, R_PHI1, R_PHI2, R_SPAN, max_release_depth, race_defect_row, race_shape
from app.engine.shapes import HR1, HR2, HR3, HR4, race_release
from app.scenario import RaceDefect

D_B, D_P = 0.00794, 0.03932


def profile(shape: int, span=0.04, depth=3e-5, lam=0.2, n=20001):
    ramp = 0.25 if shape == HR4 else lam
    phi = np.linspace(-0.1 * span, 1.1 * span, n)
    values = np.array([race_release(x, span, depth, shape, ramp * span, (1 - ramp) * span) for x in phi])
    return phi, values


@pytest.mark.parametrize("shape", [HR1, HR2, HR3, HR4])
def test_release_is_bounded_by_the_maximum_depth_and_zero_outside(shape):
    span, depth = 0.04, 3e-5
    phi, r = profile(shape, span, depth)
    assert r.min() >= 0 and r.max() == pytest.approx(depth)
    assert np.all(r[(phi < 0) | (phi >= span)] == 0)


@pytest.mark.parametrize("shape, lam", [(HR2, 0.2), (HR3, 0.2), (HR3, 0.1), (HR3, 0.45), (HR4, 0.2)])
def test_smooth_shapes_are_continuous(shape, lam):
    span, depth = 0.04, 3e-5
    phi, r = profile(shape, span, depth, lam)
    step = phi[1] - phi[0]
    # The steepest slope of any of these profiles is depth * pi / (2 * lam * span).
    max_slope = depth * math.pi / (2 * min(lam, 0.25) * span) if shape != HR2 else depth * math.pi / span
    assert np.max(np.abs(np.diff(r))) <= 1.01 * max_slope * step
    # ... and start and end at zero: no jump at the edges.
    assert race_release(1e-12, span, depth, shape, lam * span, (1 - lam) * span) < 1e-9 * depth
    assert race_release(span * (1 - 1e-9), span, depth, shape, lam * span, (1 - lam) * span) < 1e-6 * depth


def test_rectangular_shape_is_flat_with_steps_at_the_edges():
    phi, r = profile(HR1)
    inside = (phi >= 0) & (phi < 0.04)
    assert np.all(r[inside] == 3e-5)


def test_hr3_falling_ramp_equals_the_papers_form_at_lambda_0_2():
    # Paper eq. 33: c'_d sin(pi/(2 phi_1) phi + pi/2) ... written for lambda = 0.2 as the mirror of the rise.
    span, depth, lam = 0.04, 3e-5, 0.2
    phi1, phi2 = lam * span, (1 - lam) * span
    for x in np.linspace(phi2, span * 0.999, 50):
        mirror = race_release(span - x, span, depth, HR3, phi1, phi2)
        assert race_release(x, span, depth, HR3, phi1, phi2) == pytest.approx(mirror, rel=1e-9, abs=1e-15)


@pytest.mark.parametrize(
    "width, length, expected",
    [
        (0.001, 0.0003, HR2),  # paper Table 2: eta_bd = 26.5, eta_d = 0.3
        (0.00015, 0.0003, HR1),  # paper case C: eta_bd = 52.9 > 50
        (0.0003, 0.001, HR3),  # eta_bd = 26.5, eta_d = 3.3
        (0.009, 0.010, HR4),  # wider than the ball: eta_bd = 0.88
    ],
)
def test_auto_shape_follows_the_table(width, length, expected):
    defect = RaceDefect(location="outer", width=width, length=length)
    assert race_shape(defect, D_B) == expected


def test_forced_shape_overrides_auto_and_threshold_is_configurable():
    assert race_shape(RaceDefect(location="outer", shape="hr4"), D_B) == HR4
    # Case C geometry (eta_d = 2) falls to Hr3 when the Hr1 threshold is raised above its eta_bd.
    assert race_shape(RaceDefect(location="outer", width=0.00015, length=0.0003, hr1_threshold=60), D_B) == HR3
    # Without a length the defect is round (L = B): Hr2 below the threshold.
    assert race_shape(RaceDefect(location="outer", width=0.00015, hr1_threshold=60), D_B) == HR2


def test_defect_geometry_of_eq_12_and_36():
    row = race_defect_row(RaceDefect(location="outer"), D_B, D_P)
    assert row[R_SPAN] == pytest.approx(2 * math.asin(0.001 / (D_P + D_B)))
    h_d = D_B / 2 - math.sqrt((D_B / 2) ** 2 - 0.0005**2)  # eq. 36: the ball's sagitta, 31.7 um
    race = (D_P + D_B) / 2 - math.sqrt(((D_P + D_B) / 2) ** 2 - 0.0005**2)  # the outer race's, 5.3 um
    assert row[R_DEPTH] == pytest.approx(h_d - race)  # 26.4 um < H = 0.6 mm
    paper = race_defect_row(RaceDefect(location="outer", depth_rule="paper"), D_B, D_P)
    assert paper[R_DEPTH] == pytest.approx(h_d)
    inner = race_defect_row(RaceDefect(location="inner"), D_B, D_P)
    assert inner[R_SPAN] == pytest.approx(2 * math.asin(0.001 / (D_P - D_B)))
    hr3 = race_defect_row(RaceDefect(location="outer", shape="hr3", **{"lambda": 0.3}), D_B, D_P)
    assert (hr3[R_PHI1], hr3[R_PHI2]) == pytest.approx((0.3 * hr3[R_SPAN], 0.7 * hr3[R_SPAN]))
    assert max_release_depth(0.009, D_B) == math.inf
    deep = race_defect_row(RaceDefect(location="outer", width=0.009, length=0.01, depth=2e-4), D_B, D_P)
    assert deep[R_DEPTH] == 2e-4
