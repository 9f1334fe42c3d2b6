"""Accuracy of the engine's automatic step against a 4x finer step, for every defect type.

    .venv/bin/python benchmarks/engine_accuracy.py [--duration 0.5]

For each scenario (paper bearing, 10 Hz, -30 kN, 50 kHz output) the engine runs with its own
step h and with ``simulation.internal_step`` = h / 4; the table gives the RMS of the difference
of each vibration channel as a percentage of the fine run's RMS.  The last column is the same
for the RK4 kernel (``integrator: rk4``) at its own step, against the same fine reference.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.engine import simulate  # noqa: E402

CHANNELS = ("acc_x", "acc_y", "acc_pedestal_y", "acc_sensor")
RIG_CHANNELS = ("omega", "motor_current", "shaft_torque")  # bench mode: % of their fluctuation's RMS
DEFECTS = {
    "healthy": [],
    "outer race (auto shape: Hr2)": [{"location": "outer"}],
    "inner race (auto shape: Hr2)": [{"location": "inner"}],
    "ball spall": [{"location": "ball"}],
    "outer race, rectangular (Hr1)": [{"location": "outer", "shape": "hr1"}],
    "outer race, long (Hr3)": [{"location": "outer", "length": 0.004, "width": 0.002, "shape": "hr3"}],
    "outer + inner": [{"location": "outer"}, {"location": "inner", "angle_deg": 90}],
}


def scenario(defects: list, mode: str, duration: float) -> dict:
    operation = {"mode": mode, "speed_hz": 10, "load_n": -30000}
    outputs = list(CHANNELS)
    if mode == "bench":
        operation["start"] = "steady"
        outputs += RIG_CHANNELS
    return {"defects": defects, "operation": operation, "outputs": outputs,
            "simulation": {"duration": duration, "sample_rate": 50000}}


def rms_error(run, reference, channels=CHANNELS, fluctuation=False) -> dict[str, float]:
    """RMS of the difference per channel, % of the reference's RMS (of its fluctuation about the
    mean if ``fluctuation``: a speed or a current is mostly its mean)."""
    def scale(x):
        return np.mean((x - np.mean(x)) ** 2) if fluctuation else np.mean(x ** 2)
    return {c: 100 * float(np.sqrt(np.mean((run[c] - reference[c]) ** 2) / scale(reference[c]))) for c in channels}


def compare(defects: list, mode: str, duration: float) -> dict:
    base = scenario(defects, mode, duration)
    coarse = simulate(base)
    fine = simulate({**base, "simulation": {**base["simulation"], "internal_step": coarse.internal_step / 4}})
    rk4 = simulate({**base, "simulation": {**base["simulation"], "integrator": "rk4"}})
    rig = max(rms_error(coarse, fine, RIG_CHANNELS, True).values()) if mode == "bench" else None
    return {"h": coarse.internal_step, "errors": rms_error(coarse, fine), "rk4": max(rms_error(rk4, fine).values()),
            "rk4_h": rk4.internal_step, "rig": rig}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=0.5)
    args = parser.parse_args()
    print(f"RMS difference against h / 4, % ({args.duration:g} s at 50 kHz, 10 Hz, -30 kN)\n")
    print("| mode | defect | h, us | " + " | ".join(CHANNELS) + " | drive, worst of " + ", ".join(RIG_CHANNELS)
          + " (% of fluctuation) | RK4 (its h), worst vibration channel |")
    print("|---" * (5 + len(CHANNELS)) + "|")
    for mode in ("prescribed", "bench"):
        for name, defects in DEFECTS.items():
            r = compare(defects, mode, args.duration)
            cells = " | ".join(f"{r['errors'][c]:.2f}" for c in CHANNELS)
            rig = "" if r["rig"] is None else f"{r['rig']:.2f}"
            print(f"| {mode} | {name} | {r['h'] * 1e6:g} | {cells} | {rig} | {r['rk4']:.2f} ({r['rk4_h'] * 1e6:g} us) |",
                  flush=True)


if __name__ == "__main__":
    main()
