"""What one exponential step of the paper's bench costs, piece by piece (docs/performance.md).

    .venv/bin/python benchmarks/step_cost.py [--repeats 200000]

Times, in ns per 20 us step, the kernel's pieces in loops compiled here from the engine's own
functions with the kernel's flags: the two products with a state, the eight with values of N,
the four closed-form remainders, the four right-hand sides (one whole, three of what N needs),
one contact evaluation on its own (ns per evaluation), and recording a sample; then the whole
kernel, from a 2 s ``simulate()`` of the same scenario.  The pieces run on fixed inputs, so they
leave out the branches a real run takes (edges, the defects' release); their sum is below the
kernel's.
"""

import argparse
import importlib
import time

import numpy as np
from numba import njit

from app.engine.exponential import add_forcing, product, remainder
from app.engine.kernel import (
    contact_forces_at,
    derivatives_inline,
    forces_and_rig,
    new_aux,
    profile_value,
    record_sample,
)
from app.engine.layout import M_B1, M_B2, M_B4, M_C1, M_E, M_E2, M_P2
from app.engine.model import build_model
from app.engine.splitting import exponential_operators, linear_part
from app.scenario import load_scenario

engine = importlib.import_module("app.engine.simulate")  # the module: the package exports the function
KERNEL_FLAGS = {"error_model": "numpy", "_nrt": False, "fastmath": {"contract", "nsz", "arcp"}}  # the kernel's
SCENARIO = {"defects": [{"location": "outer"}], "operation": {"mode": "bench", "start": "steady"},
            "simulation": {"sample_rate": 50000, "duration": 2.0}}


@njit(**KERNEL_FLAGS)
def state_products(n, y, S, out):
    for _ in range(n):
        product(S, M_E2, y, out)
        y[0] += out[0] * 1e-30  # a dependency, so that the loop is not optimised away
        product(S, M_E, y, out)
        y[1] += out[1] * 1e-30


@njit(**KERNEL_FLAGS)
def forcing_products(n, F, x, out):
    for _ in range(n):
        for m in (M_P2, M_P2, M_C1, M_P2, M_B1, M_B2, M_B4):
            add_forcing(F, m, x, out, out, 1e-3)
        add_forcing(F, M_P2, x, out, out, -7e-3)


@njit(**KERNEL_FLAGS)
def remainders(n, f, y, p, L, contact, out):
    for _ in range(n):
        for _ in range(4):
            remainder(f, y, 1.0, 2.0, 3.0, p, L, contact, out)
            y[0] += out[5] * 1e-30


@njit(**KERNEL_FLAGS)
def right_hand_sides(n, y, p, q, st, sv, lt, lv, race, ball, off, co, so, release, force, f, aux):
    total = 0.0
    for i in range(n):  # as the kernel: the whole right-hand side, then three stages of what N needs
        y[10] += 1e-5
        fx, _, _, _ = derivatives_inline(i * 2e-5, y, p, q, st, sv, lt, lv, race, ball, off, co, so, release,
                                         force, f, aux)
        total += fx
        for _ in range(3):
            y[10] += 1e-5
            fx, _, _, _ = forces_and_rig(i * 2e-5, y, p, q, st, sv, lt, lv, race, ball, off, co, so, release,
                                         force, f, aux)
            total += fx
    return total


@njit(**KERNEL_FLAGS)
def contacts(n, y, p, race, ball, off, co, so, release, force):
    total = 0.0
    for _ in range(n):
        y[0] += 1e-12  # a dependency, as above
        fx, _ = contact_forces_at(y[0] - y[2], y[1] - y[3], y[10], 0.6, 0.8, p, race, ball, off, co, so, release,
                                  force)
        total += fx
    return total


@njit(**KERNEL_FLAGS)
def records(n, record, columns, y, f, aux, release, force):
    for i in range(n):
        record_sample(record, i % record.shape[0], columns, y, f, 1.0, 2.0, 3.0, 4.0, aux, release, force, 11)


def per_step(call, repeats: int) -> float:
    call(10)
    started = time.perf_counter()
    call(repeats)
    return (time.perf_counter() - started) / repeats * 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=200_000)
    args = parser.parse_args()
    scenario = load_scenario(SCENARIO)
    model = build_model(scenario)
    omega0 = profile_value(0.0, model.speed_t, model.speed_v)
    load0 = engine.steady_load(model, profile_value(0.0, model.load_t, model.load_v))
    y = engine._linearisation_state(scenario, model, omega0, load0, True)
    ops = exponential_operators(linear_part(model, y), 20e-6, model)
    n_b, rng = model.n_balls, np.random.default_rng(0)
    x, out, f = rng.normal(size=y.size) * 1e-3, np.zeros(y.size), rng.normal(size=y.size)
    offsets = model.ball_base_angles.copy()
    rhs = (model.params, model.rig, model.speed_t, model.speed_v, model.load_t, model.load_v, model.race_defects,
           model.ball_defects, offsets, np.cos(offsets), np.sin(offsets), np.zeros(n_b), np.zeros(n_b),
           np.zeros(y.size), new_aux())
    columns = np.full(25, -1, dtype=np.int64)
    columns[[2, 3, 4, 5, 6]] = np.arange(5)  # the default vibration channels
    pieces = {
        "2 products with a state": lambda n: state_products(n, y.copy(), ops.state, out),
        "8 products with N": lambda n: forcing_products(n, ops.forcing, x, out),
        "4 remainders N": lambda n: remainders(n, f, y.copy(), model.params, ops.linear, ops.contact, out),
        "4 right-hand sides (1 whole, 3 for N)": lambda n: right_hand_sides(n, y.copy(), *rhs),
        "one contact evaluation, nine balls, no defect active (not per step)":
            lambda n: contacts(n, y.copy(), model.params, model.race_defects[:0], model.ball_defects[:0], *rhs[8:13]),
        "recording a sample": lambda n: records(n, np.zeros((4096, 5)), columns, y, f, new_aux(), np.zeros(n_b),
                                                np.zeros(n_b)),
    }
    print(f"paper bench, h = 20 us, {args.repeats} repetitions\n\n| piece | ns per step |\n|---|---|")
    for name, call in pieces.items():
        print(f"| {name} | {per_step(call, args.repeats):.0f} |")
    engine.simulate({**SCENARIO, "simulation": {**SCENARIO["simulation"], "duration": 0.05}})
    result = min((engine.simulate(SCENARIO) for _ in range(3)), key=lambda r: r.wall_time)
    per_step_ns = result.wall_time / result.internal_steps * 1e9
    print(f"| the whole simulate() (kernel, decimator, set-up) | {per_step_ns:.0f} |")


if __name__ == "__main__":
    main()
