"""This engine against the engine of another commit, scenario by scenario, in one command.

    .venv/bin/python benchmarks/engine_versions.py --against REF [--repeats 5] [--duration 2] [--only TEXT]

Checks REF out into a temporary git worktree, compiles both engines' kernels, then runs each
scenario alternately in the two trees (fresh processes, same interpreter, one core each in turn)
and prints the best wall time per simulated second of each and their ratio.  Alternating in one
command is what makes the ratio trustworthy on a shared, noisy machine.
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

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
}

TIMER = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
from app.engine import simulate
scenario = json.loads(sys.argv[2])
simulate({**scenario, "simulation": {**scenario.get("simulation", {}), "duration": 0.05}})  # load the kernels
start = time.perf_counter()
simulate(scenario)
print(time.perf_counter() - start)
"""


def wall_time(tree: Path, scenario: dict) -> float:
    done = subprocess.run([sys.executable, "-c", TIMER, str(tree), json.dumps(scenario)], capture_output=True,
                          text=True, check=True, cwd=tree)
    return float(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--against", required=True, help="git ref of the engine to compare with")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    parser.add_argument("--only", default="", help="run only the scenarios whose name contains this")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / "other"
        subprocess.run(["git", "worktree", "add", "--detach", str(other), args.against], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            print(f"this tree against {args.against}, {args.duration:g} s per run, best of {args.repeats}\n")
            print(f"| scenario | {args.against}, s/s | this tree, s/s | ratio |\n|---|---|---|---|")
            for name, scenario in SCENARIOS.items():
                if args.only not in name:
                    continue
                scenario = {**scenario, "simulation": {"sample_rate": 50000, **scenario.get("simulation", {}),
                                                       "duration": args.duration}}
                times = {ROOT: [], other: []}
                for _ in range(args.repeats):
                    for tree in (other, ROOT):
                        times[tree].append(wall_time(tree, scenario) / args.duration)
                old, new = min(times[other]), min(times[ROOT])
                print(f"| {name} | {old:.4f} | {new:.4f} | {new / old:.2f} |", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(other)], cwd=ROOT, check=False)


if __name__ == "__main__":
    main()
