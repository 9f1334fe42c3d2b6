"""Engine speed against a plain SciPy model of the same equations and the RK4 kernel, in one run.

    .venv/bin/python benchmarks/engine_speed.py [--duration 1.0] [--repeats 3]

Prints: (1) the exponential engine, the RK4 kernel and the SciPy baseline on the prescribed
scenario below, each with its RMS error against a reference run (RK4 at 1.25 us); (2) the full
coupled bench (drive + loading + bearing, default channels) with both integrators, errors against
the engine at h / 4; (3) the cost's scaling with duration, number of balls and output rate; (4)
cold and warm start-up of ``bench simulate``.

Scenario: paper bearing, outer-race defect (Table 2), 10 Hz, -30 kN, prescribed speed and load,
50 kHz output.  The baseline is what a user without this project would write: eq. 1 with the
Hertz contact and the defect as a NumPy right-hand side, integrated by ``solve_ivp`` (RK45) with
the output period as its largest step and the accelerations evaluated at the output times.  Both
start from the engine's static equilibrium, so their outputs are comparable sample by sample.
"""

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from app.engine import simulate
from app.engine.equilibrium import static_equilibrium
from app.engine.model import R_DEPTH, R_SPAN, R_START, build_model
from app.scenario import load_scenario

SCENARIO = {
    "name": "benchmark: outer race, 50 kHz",
    "operation": {"mode": "prescribed", "speed_hz": 10, "load_n": -30000},
    "defects": [{"location": "outer"}],
    "simulation": {"sample_rate": 50000},
}


def baseline(duration: float, fs: float):
    """Eq. 1 with solve_ivp, as written from the paper: returns (t, acc_x, rhs evaluations)."""
    ms, rs, ks = 3.2638, 1376.8, 7.42e7
    mp, rp, kp = 6.638, 2210.7, 1.51e7
    mr, rr, kr = 1.0, 9424.8, 8.8826e9
    kb, nb, db, dp, g, load = 1.89e10, 9, 0.00794, 0.03932, 9.80665, -30000.0
    omega_c = (1 - db / dp) * 2 * math.pi * 10 / 2
    base = 2 * np.pi * np.arange(nb) / nb
    # The defect's span and depth as the model derives them from the scenario (the depth is the
    # ball's drop into the spall against the race's curvature, docs/model.md); the Hr2 sine
    # profile below is the paper's.
    model = build_model(load_scenario(SCENARIO))
    start, span, depth = model.race_defects[0, [R_START, R_SPAN, R_DEPTH]]

    def contact(t, xs, ys, xp, yp):
        theta = base + omega_c * t
        phi = np.mod(theta - start, 2 * np.pi)
        release = np.where(phi < span, depth * np.sin(np.pi * phi / span), 0.0)
        delta = np.maximum((xs - xp) * np.cos(theta) + (ys - yp) * np.sin(theta) - release, 0.0)
        f = kb * delta**1.5
        return np.sum(f * np.cos(theta)), np.sum(f * np.sin(theta))

    def rhs(t, y):
        xs, ys, xp, yp, yb, vxs, vys, vxp, vyp, vyb = y
        fx, fy = contact(t, xs, ys, xp, yp)
        return [vxs, vys, vxp, vyp, vyb,
                (-rs * vxs - ks * xs - fx) / ms,
                (load - ms * g - rs * vys - ks * ys - fy) / ms,
                (-rp * vxp - kp * xp + fx) / mp,
                (-mp * g - (rp + rr) * vyp - (kp + kr) * yp + rr * vyb + kr * yb + fy) / mp,
                (-mr * g - rr * (vyb - vyp) - kr * (yb - yp)) / mr]

    offsets = model.ball_base_angles.copy()
    y0 = static_equilibrium(model, load, offsets, np.cos(offsets), np.sin(offsets))[:10]
    t_eval = np.arange(round(duration * fs)) / fs
    sol = solve_ivp(rhs, (0, t_eval[-1]), y0, method="RK45", t_eval=t_eval, rtol=1e-6, atol=1e-12,
                    max_step=1 / fs)
    acc_x = np.array([rhs(t, y)[5] - rhs(t, y)[7] for t, y in zip(sol.t, sol.y.T)])
    return sol.t, acc_x, sol.nfev


def best(scenario: dict, repeats: int):
    """The fastest of ``repeats`` runs (after a short one that loads the compiled kernels)."""
    simulate({**scenario, "simulation": {**scenario["simulation"], "duration": 0.01}})
    return min((simulate(scenario) for _ in range(repeats)), key=lambda r: r.wall_time)


def with_simulation(scenario: dict, **settings) -> dict:
    return {**scenario, "simulation": {**scenario["simulation"], **settings}}


def error(run, reference, channel: str, skip: int = 0) -> float:
    """RMS of the difference from sample ``skip`` on, % of the reference's RMS."""
    n = min(run[channel].size, reference[channel].size)
    d = run[channel][skip:n] - reference[channel][skip:n]
    return 100 * float(np.sqrt(np.mean(d**2) / np.mean(reference[channel][skip:n] ** 2)))


def prescribed_table(duration: float, repeats: int) -> list[tuple]:
    scenario = with_simulation(SCENARIO, duration=duration)
    reference = simulate(with_simulation(scenario, integrator="rk4", internal_step=1.25e-6))
    rows = []
    for name, settings in (("exponential (ETDRK4, default)", {}), ("RK4 kernel", {"integrator": "rk4"})):
        r = best(with_simulation(scenario, **settings), repeats)
        rows.append((f"{name}, h = {r.internal_step * 1e6:g} us", r.wall_time / duration, error(r, reference, "acc_x")))
    started = time.perf_counter()
    t, acc_x, nfev = baseline(duration, 50000.0)
    wall = time.perf_counter() - started
    # The baseline's balls start rolling at t = 0, the engine's 60 ms before (its lead-in): the
    # first 0.1 s differ by that start-up ringing, not by accuracy.
    rows.append((f"SciPy solve_ivp RK45 ({nfev} right-hand sides; error after 0.1 s)", wall / duration,
                 error({"acc_x": acc_x}, reference, "acc_x", skip=5000)))
    return rows


BENCH = {"name": "benchmark: full coupled bench", "defects": [{"location": "outer"}],
         "operation": {"mode": "bench", "speed_hz": 10, "load_n": -30000, "start": "steady"},
         "simulation": {"sample_rate": 50000}}


def bench_table(duration: float, repeats: int) -> list[tuple]:
    scenario = with_simulation(BENCH, duration=duration)
    rows = []
    for name, settings in (("exponential (ETDRK4, default)", {}), ("RK4 kernel", {"integrator": "rk4"})):
        r = best(with_simulation(scenario, **settings), repeats)
        fine = simulate(with_simulation(scenario, **settings, internal_step=r.internal_step / 4))
        worst = max(error(r, fine, c) for c in ("acc_x", "acc_y", "acc_sensor"))
        rows.append((f"{name}, h = {r.internal_step * 1e6:g} us, {len(r.channels) - 1} channels",
                     r.wall_time / duration, worst))
    return rows


def scaling(repeats: int) -> list[tuple]:
    rows = []
    for duration in (1, 4, 16):
        rows.append((f"duration {duration} s", best(with_simulation(BENCH, duration=duration), repeats).wall_time / duration))
    for balls in (8, 12, 16):
        scenario = {**with_simulation(BENCH, duration=1.0),
                    "bearing": {"n_balls": balls, "ball_diameter": 0.00794 * 9 / balls}}
        rows.append((f"{balls} balls", best(scenario, repeats).wall_time))
    for rate in (10000, 20000, 50000, 100000):
        r = best(with_simulation(BENCH, duration=1.0, sample_rate=rate), repeats)
        rows.append((f"output {rate / 1000:g} kHz (h = {r.internal_step * 1e6:.3g} us)", r.wall_time))
    return rows


def start_up(tree: Path | None = None) -> dict:
    """Wall time of `bench simulate` on a 10 ms scenario: with an empty kernel cache, then again;
    of the project checked out at ``tree`` if given (``engine_versions.py --cold``)."""
    with tempfile.TemporaryDirectory() as folder:
        spec = Path(folder) / "s.json"
        spec.write_text(json.dumps(with_simulation(BENCH, duration=0.01)))
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(folder) / "cache")}
        if tree is not None:
            env["PYTHONPATH"] = str(tree)
        times = {}
        for name in ("cold", "warm"):
            started = time.perf_counter()
            subprocess.run([sys.executable, "-m", "app.cli", "simulate", str(spec), "-o", str(Path(folder) / "o.npz"),
                            "-q"], env=env, check=True, cwd=tree)
            times[name] = time.perf_counter() - started
        return times


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=1.0, help="simulated seconds (default 1)")
    parser.add_argument("--repeats", type=int, default=3, help="engine runs, best taken (default 3)")
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}\n")
    print(f"prescribed: outer race, 10 Hz, -30 kN, {args.duration:g} s at 50 kHz, acc_x, one core\n")
    print("| model | wall s per simulated s | RMS error vs RK4 at 1.25 us, % |\n|---|---|---|")
    for name, cost, err in prescribed_table(args.duration, args.repeats):
        print(f"| {name} | {cost:.3f} | {err:.2f} |")
    print(f"\nfull coupled bench: outer race, steady start, 10 Hz, -30 kN, {args.duration:g} s at 50 kHz\n")
    print("| integrator | wall s per simulated s | worst vibration channel vs h / 4, % |\n|---|---|---|")
    for name, cost, err in bench_table(args.duration, args.repeats):
        print(f"| {name} | {cost:.3f} | {err:.2f} |")
    print("\nscaling, full coupled bench, exponential integrator\n")
    print("| case | wall s per simulated s |\n|---|---|")
    for name, cost in scaling(args.repeats):
        print(f"| {name} | {cost:.3f} |")
    t = start_up()
    print(f"\nbench simulate, 10 ms: cold (empty kernel cache) {t['cold']:.1f} s, warm {t['warm']:.1f} s")


if __name__ == "__main__":
    main()
