"""The exponential kernel's shortcuts against what they stand for: the closed form of N against
f - L y, the packed block products against dense ones, the edge clearance against the edge search,
the rotated cage angle against cos and sin, and the kernel cache against stale code."""

import importlib
import math

import numpy as np
import pytest

from app.engine.edges import NO_EDGE, edge_clearance, first_edge
from app.engine.exponential import add_forcing, product, remainder
from app.engine.jit_cache import STAMP, discard_stale_kernels, sources_digest
from app.engine.kernel import ROTATION_LIMIT, ball_releases, cage_trig, derivatives, new_aux
from app.engine.layout import AUX_CAGE, M_C1, M_E, M_E2, M_P2
from app.engine.model import build_model
from app.engine.splitting import blocks, exponential_operators, linear_part, phi_functions
from app.scenario import load_scenario

simulate_module = importlib.import_module("app.engine.simulate")  # app.engine.simulate is the function
H = 20e-6


def linearised(mode: str, defects=({"location": "outer"},)):
    scenario = load_scenario({"defects": list(defects), "operation": {"mode": mode, "start": "steady"},
                              "simulation": {"duration": 0.01}})
    model = build_model(scenario)
    omega0 = float(model.speed_v[0])
    load0 = float(model.load_v[0])
    if mode == "bench":
        load0 = simulate_module.steady_load(model, load0)
    y = simulate_module._linearisation_state(scenario, model, omega0, load0, mode == "bench")
    return model, y, linear_part(model, y)


def rhs(model, t, y):
    offsets = model.ball_base_angles.copy()
    out, aux = np.zeros(y.size), new_aux()
    fx, fy, load, _ = derivatives(t, y, model.params, model.rig, model.speed_t, model.speed_v, model.load_t,
                                  model.load_v, model.race_defects, model.ball_defects, offsets, np.cos(offsets),
                                  np.sin(offsets), np.zeros(model.n_balls), np.zeros(model.n_balls), out, aux)
    return out, fx, fy, load


@pytest.mark.parametrize("mode", ["prescribed", "bench"])
def test_the_closed_form_of_n_is_f_minus_l_y(mode):
    model, y0, L = linearised(mode)
    ops = exponential_operators(L, H, model)
    rng = np.random.default_rng(1)
    for _ in range(20):
        y = y0.copy()
        y[:10] += rng.normal(scale=1e-6, size=10) * np.r_[np.ones(5), 1e3 * np.ones(5)]
        y[10] = rng.uniform(0, 2 * np.pi)
        f, fx, fy, load = rhs(model, 0.0, y)
        closed = np.empty(y.size)
        remainder(f, y, fx, fy, load, model.params, ops.linear, ops.contact, closed)
        direct = f - L @ y
        scale = np.abs(f).max() + np.abs(L @ y).max()
        assert np.abs(closed - direct).max() < 1e-9 * scale
        assert np.all(closed[:5] == 0.0)


@pytest.mark.parametrize("mode", ["prescribed", "bench"])
def test_packed_block_products_equal_the_dense_matrix_functions(mode):
    model, y0, L = linearised(mode)
    ops = exponential_operators(L, H, model)
    n = y0.size
    E, E2 = np.zeros((n, n)), np.zeros((n, n))
    P2 = np.zeros((n, n))
    inside = np.zeros(n, dtype=bool)
    for block in blocks(n):
        at = np.ix_(block, block)
        E[at], _, _, _ = phi_functions(H * L[at])
        E2[at], half_phi1, _, _ = phi_functions(0.5 * H * L[at])
        P2[at] = 0.5 * H * half_phi1
        inside[list(block)] = True
    rest = np.flatnonzero(~inside)
    E[rest, rest], E2[rest, rest], P2[rest, rest] = 1.0, 1.0, 0.5 * H
    x = np.random.default_rng(2).normal(size=n)
    forced = x.copy()
    forced[:5] = 0.0  # N is zero in the displacement rows
    for m, dense in ((M_E, E), (M_E2, E2)):
        out = np.empty(n)
        product(ops.state, m, x, out)
        assert np.allclose(out, dense @ x, rtol=1e-12, atol=1e-12 * np.abs(dense @ x).max())
    for m, dense in ((M_P2, P2), (M_C1, E2 @ P2 - P2)):
        out = np.full(n, 0.5)
        add_forcing(ops.forcing, m, forced, out, out, 2.0)
        expected = 0.5 + 2.0 * dense @ forced
        assert np.allclose(out, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("defects", [[{"location": "outer"}], [{"location": "inner"}], [{"location": "ball"}],
                                     [{"location": "outer"}, {"location": "ball", "ball": 3}]])
def test_the_edge_clearance_is_a_bound_no_edge_search_contradicts(defects):
    model, _, _ = linearised("prescribed", defects)
    p, offsets = model.params, model.ball_base_angles
    race, balldef = model.race_defects, model.ball_defects
    rng = np.random.default_rng(3)
    tight = 0
    for theta in rng.uniform(0, 40, size=300):
        clearance, engaged = edge_clearance(theta, p, race, balldef, offsets)
        assert clearance > 0
        for sign in (1.0, -1.0):
            assert first_edge(theta, sign * 0.999 * clearance, p, race, balldef, offsets, offsets) == NO_EDGE
        # Just past the clearance, an edge is met in one of the two directions: the bound is tight.
        beyond = clearance + 1e-7
        tight += min(first_edge(theta, beyond, p, race, balldef, offsets, offsets),
                     first_edge(theta, -beyond, p, race, balldef, offsets, offsets)) <= 1.0
        release = np.zeros(model.n_balls)
        ball_releases(theta, p, race, balldef, offsets, release)
        assert engaged == bool(np.any(release > 0))
    assert tight == 300


def test_the_rotated_cage_angle_agrees_with_cos_and_sin_to_rounding():
    aux = new_aux()
    assert math.isnan(aux[AUX_CAGE])
    base = 123.456
    c, s = cage_trig(base, aux)  # evaluated: the reference
    assert (c, s) == (math.cos(base), math.sin(base)) and aux[AUX_CAGE] == base
    for d in np.linspace(-0.999, 0.999, 41) * ROTATION_LIMIT:
        c, s = cage_trig(base + d, aux)
        assert abs(c - math.cos(base + d)) < 4e-16 and abs(s - math.sin(base + d)) < 4e-16
    assert aux[AUX_CAGE] == base  # rotations leave the reference alone
    cage_trig(base + 2 * ROTATION_LIMIT, aux)
    assert aux[AUX_CAGE] == base + 2 * ROTATION_LIMIT  # a far angle is evaluated and kept


def test_stale_kernels_are_discarded_when_an_engine_source_changes(tmp_path):
    kernels = [tmp_path / "kernel.derivatives-300.py311.nbi", tmp_path / "exponential.edge_step-118.py311.1.nbc"]
    foreign = tmp_path / "someone_else.f-1.py311.nbi"
    for path in kernels + [foreign]:
        path.write_bytes(b"compiled")
    assert discard_stale_kernels(tmp_path)  # no stamp: compiled from unknown sources
    assert not any(path.exists() for path in kernels) and foreign.exists()
    assert (tmp_path / STAMP).read_text() == sources_digest()
    kernels[0].write_bytes(b"compiled")
    assert not discard_stale_kernels(tmp_path) and kernels[0].exists()  # the same sources: kept
    (tmp_path / STAMP).write_text("an older digest")
    assert discard_stale_kernels(tmp_path) and not kernels[0].exists()
