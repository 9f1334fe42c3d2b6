"""This engine against the engine of another commit, scenario by scenario, in one command.

    .venv/bin/python benchmarks/engine_versions.py --against REF [--repeats 5] [--duration 2] [--only TEXT]
        [--cold N]

Checks REF out into a temporary git worktree, compiles both engines' kernels, then runs each
scenario alternately in the two trees (fresh processes, same interpreter, one core each in turn)
and prints the best wall time per simulated second of each, their ratio, and the largest
difference between their outputs (relative to each channel's largest value; 0: bit for bit).
Alternating in one command is what makes the ratio trustworthy on a shared, noisy machine.
``--cold N`` then times N cold starts of each tree the same way (``engine_speed.start_up``: an
empty kernel cache).
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

SCENARIOS = {
    "paper bench, outer race, 50 kHz": {
        "defects": [{"location": "outer"}], "operation": {"mode": "bench", "start": "steady"}},
    "prescribed, outer race, 50 kHz": {
        "defects": [{"location": "outer"}], "operation": {"mode": "prescribed"}},
    "prescribed, ball spall, 50 kHz": {
        "defects": [{"location": "ball"}], "operation": {"mode": "prescribed"}},
    "bench, 6205 at 29.95 Hz, 0.18 mm outer, random slip angle 0.02 rad, 12 kHz": {
        "bearing": {"designation": "6205", "slip": {"mode": "random", "angle": 0.02}},
        "defects": [{"location": "outer", "width": 0.0001778, "length": 0.0003, "depth": 0.000279}],
        "operation": {"mode": "bench", "start": "steady", "speed_hz": 29.95, "load_n": -2000},
        "drive": {"preset": "servo"}, "loading": {"preset": "servo"}, "simulation": {"sample_rate": 12000}},
    # Every record row: the RK4 kernel, the drive's and loading's channels and a ball's.
    "rk4, bench, ball spall, every channel, 50 kHz": {
        "defects": [{"location": "ball"}], "operation": {"mode": "bench", "start": "steady"},
        "outputs": ["acc_sensor", "fx", "fy", "xs", "yb", "omega", "load", "motor_current", "motor_voltage",
                    "motor_speed", "shaft_torque", "speed_command", "valve_current", "valve_flow",
                    "cylinder_pressure", "piston_position", "piston_velocity", "load_command",
                    "ball_release_1", "ball_force_1"],
        "simulation": {"integrator": "rk4"}},
}

TIMER = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
from app.engine import simulate
scenario = json.loads(sys.argv[2])
simulate({**scenario, "simulation": {**scenario.get("simulation", {}), "duration": 0.05}})  # load the kernels
start = time.perf_counter()
result = simulate(scenario)
print(time.perf_counter() - start)
if len(sys.argv) > 3:
    import numpy as np
    np.savez(sys.argv[3], **result.channels)
"""


def wall_time(tree: Path, scenario: dict, outputs: Path | None = None) -> float:
    """Seconds of one ``simulate(scenario)`` in a fresh process of ``tree``; its channels saved
    to ``outputs`` (an .npz) if given."""
    command = [sys.executable, "-c", TIMER, str(tree), json.dumps(scenario)] + ([str(outputs)] if outputs else [])
    done = subprocess.run(command, capture_output=True, text=True, check=True, cwd=tree)
    return float(done.stdout.strip().splitlines()[-1])


def largest_difference(a: Path, b: Path) -> float:
    """The largest difference between the two runs' channels, relative to each channel's largest value."""
    with np.load(a) as x, np.load(b) as y:
        return max(float(np.max(np.abs(x[k] - y[k])) / (np.max(np.abs(x[k])) or 1.0)) for k in x.files)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--against", required=True, help="git ref of the engine to compare with")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    parser.add_argument("--only", default="", help="run only the scenarios whose name contains this")
    parser.add_argument("--cold", type=int, default=0, help="cold starts of each tree after the table")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / "other"
        subprocess.run(["git", "worktree", "add", "--detach", str(other), args.against], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            print(f"this tree against {args.against}, {args.duration:g} s per run, best of {args.repeats}\n")
            print(f"| scenario | {args.against}, s/s | this tree, s/s | ratio | outputs differ by |\n"
                  "|---|---|---|---|---|")
            for name, scenario in SCENARIOS.items():
                if args.only not in name:
                    continue
                scenario = {**scenario, "simulation": {"sample_rate": 50000, **scenario.get("simulation", {}),
                                                       "duration": args.duration}}
                times = {ROOT: [], other: []}
                saved = {ROOT: Path(tmp) / "this.npz", other: Path(tmp) / "other.npz"}
                for _ in range(args.repeats):
                    for tree in (other, ROOT):
                        times[tree].append(wall_time(tree, scenario, saved[tree]) / args.duration)
                old, new = min(times[other]), min(times[ROOT])
                difference = largest_difference(saved[other], saved[ROOT])
                print(f"| {name} | {old:.4f} | {new:.4f} | {new / old:.2f} | {difference:.2g} |", flush=True)
            if args.cold:
                from engine_speed import start_up  # this folder is on the path of a script

                print(f"\n| start of `bench simulate`, s | {args.against} | this tree |\n|---|---|---|")
                for _ in range(args.cold):
                    old, new = start_up(other), start_up(ROOT)
                    for kind in ("cold", "warm"):
                        print(f"| {kind} | {old[kind]:.1f} | {new[kind]:.1f} |", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(other)], cwd=ROOT, check=False)


if __name__ == "__main__":
    main()
