"""Engine speed against a plain SciPy model of the same equations, in one run.

    .venv/bin/python benchmarks/engine_speed.py [--duration 1.0] [--repeats 3]

Scenario: paper bearing, outer-race defect (Table 2), 10 Hz, -30 kN, prescribed speed and load,
50 kHz output.  The baseline is what a user without this project would write: eq. 1 with the
Hertz contact and the defect as a NumPy right-hand side, integrated by ``solve_ivp`` (RK45) with
the output period as its largest step and the accelerations evaluated at the output times.  Both
start from the engine's static equilibrium, so their outputs are comparable sample by sample.
"""

import argparse
import math
import os
import platform
import time

import numpy as np
from scipy.integrate import solve_ivp

from app.engine import simulate
from app.engine.equilibrium import static_equilibrium
from app.engine.model import build_model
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
    span = 2 * math.asin(0.001 / (dp + db))
    depth = min(0.0006, db / 2 - math.sqrt((db / 2) ** 2 - 0.0005**2))
    start = math.radians(270)
    base = 2 * np.pi * np.arange(nb) / nb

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

    scenario = load_scenario(SCENARIO)
    model = build_model(scenario)
    offsets = model.ball_base_angles.copy()
    y0 = static_equilibrium(model, load, offsets, np.cos(offsets), np.sin(offsets))[:10]
    t_eval = np.arange(round(duration * fs)) / fs
    sol = solve_ivp(rhs, (0, t_eval[-1]), y0, method="RK45", t_eval=t_eval, rtol=1e-6, atol=1e-12,
                    max_step=1 / fs)
    acc_x = np.array([rhs(t, y)[5] - rhs(t, y)[7] for t, y in zip(sol.t, sol.y.T)])
    return sol.t, acc_x, sol.nfev


def measure(duration: float, repeats: int) -> dict:
    scenario = {**SCENARIO, "simulation": {**SCENARIO["simulation"], "duration": duration}}
    simulate({**scenario, "simulation": {**scenario["simulation"], "duration": 0.01}})  # JIT / cache load
    engine_runs = [simulate(scenario) for _ in range(repeats)]
    engine = min(engine_runs, key=lambda r: r.wall_time)
    started = time.perf_counter()
    t, acc_x, nfev = baseline(duration, 50000.0)
    baseline_time = time.perf_counter() - started
    diff = engine["acc_x"][: acc_x.size] - acc_x
    rms_ref = np.sqrt(np.mean(acc_x**2))
    return {
        "duration": duration,
        "engine_s_per_s": engine.wall_time / duration,
        "engine_steps": engine.internal_steps,
        "engine_step": engine.internal_step,
        "baseline_s_per_s": baseline_time / duration,
        "baseline_nfev": nfev,
        "speedup": baseline_time / engine.wall_time,
        "rms_difference": float(np.sqrt(np.mean(diff**2)) / rms_ref),
        "rms_engine": float(np.sqrt(np.mean(engine["acc_x"] ** 2))),
        "rms_baseline": float(rms_ref),
    }


def coupling_cost(duration: float, repeats: int) -> dict:
    """Bench mode (drive + loading + bearing, steady start) against prescribed, same operating point."""
    timings = {}
    for mode in ("prescribed", "bench"):
        scenario = {**SCENARIO, "operation": {**SCENARIO["operation"], "mode": mode, "start": "steady"},
                    "simulation": {**SCENARIO["simulation"], "duration": duration},
                    "outputs": ["omega", "load", "acc_x", "acc_y", "acc_sensor"]}
        simulate({**scenario, "simulation": {**scenario["simulation"], "duration": 0.01}})
        timings[mode] = min(simulate(scenario).wall_time for _ in range(repeats))
    timings["ratio"] = timings["bench"] / timings["prescribed"]
    return timings


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=1.0, help="simulated seconds (default 1)")
    parser.add_argument("--repeats", type=int, default=3, help="engine runs, best taken (default 3)")
    args = parser.parse_args()
    m = measure(args.duration, args.repeats)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    print(f"scenario: outer race, 10 Hz, -30 kN, {args.duration:g} s at 50 kHz, one core")
    print("| model | wall s per simulated s | right-hand sides | speed-up |")
    print("|---|---|---|---|")
    print(f"| this engine (numba RK4, h = {m['engine_step'] * 1e6:.1f} us) | {m['engine_s_per_s']:.3f} | "
          f"{4 * m['engine_steps']} | {m['speedup']:.0f}x |")
    print(f"| SciPy solve_ivp RK45 baseline | {m['baseline_s_per_s']:.2f} | {m['baseline_nfev']} | 1x |")
    print(f"RMS of acc_x: engine {m['rms_engine']:.4g}, baseline {m['rms_baseline']:.4g} m/s^2; "
          f"RMS difference {100 * m['rms_difference']:.2f} % of the baseline's RMS")
    c = coupling_cost(args.duration, args.repeats)
    print(f"coupling: bench mode {c['bench'] / args.duration:.3f} s/s, prescribed "
          f"{c['prescribed'] / args.duration:.3f} s/s: bench costs {100 * (c['ratio'] - 1):+.0f} %")


if __name__ == "__main__":
    main()
