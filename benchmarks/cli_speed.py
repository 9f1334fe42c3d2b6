"""How long the command line takes: ``bench --help``, and ``bench analyze`` of a 10 s record at
12 kHz (a noisy outer-race impulse train of the 6205 bearing at 29.95 Hz, synthesized here) as a
MAT file in the CWRU layout and as a CSV, each the median of several fresh processes; and, for
comparison, the analysis alone in a warm process.

    .venv/bin/python benchmarks/cli_speed.py [--repeats 7] [--file PATH --sample-rate HZ --speed-hz HZ]

``--file`` times your own recording instead of the synthesized ones (bearing 6205).  The commands
run as ``python -m app.cli`` from this tree, as ``.venv/bin/bench`` does.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FS, SECONDS, SHAFT_HZ = 12000.0, 10.0, 29.95


def record() -> np.ndarray:
    """10 s at 12 kHz: noise and a decaying 3.2 kHz ring at every outer-race ball pass, in g."""
    sys.path.insert(0, str(ROOT))
    from app.engine.frequencies import fault_frequencies
    from app.scenario.catalog import lookup_bearing

    b = lookup_bearing("6205")
    bpfo = fault_frequencies(b.n_balls, b.ball_diameter, b.pitch_diameter, SHAFT_HZ).bpfo
    rng = np.random.default_rng(0)
    t = np.arange(int(FS * SECONDS)) / FS
    x = rng.normal(0, 0.1, t.size)
    ring = np.exp(-t[:240] * 1500) * np.sin(2 * np.pi * 3200 * t[:240])
    passes = np.arange(0, SECONDS, 1 / bpfo)
    for start in ((passes + rng.normal(0, 0.01 / bpfo, passes.size)) * FS).astype(int):  # 1 % slip jitter
        if 0 <= start < x.size:
            end = min(start + ring.size, x.size)
            x[start:end] += 0.8 * ring[:end - start]
    return x


def timed(command: list[str], repeats: int) -> tuple[list[float], list[float]]:
    """Wall and CPU (user + system) times of ``command`` in fresh processes (the first run is kept:
    nothing is cached between processes but the OS's file cache, warm after the first).  The CPU
    time is the steadier figure on a machine that is busy with something else."""
    walls, cpus = [], []
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        started = time.perf_counter()
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
        walls.append(time.perf_counter() - started)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(command)} failed: {done.stderr.strip()}")
    return walls, cpus


def analysis_alone(path: Path, sample_rate: float, speed_hz: float) -> float:
    """The analysis of the file in a process that has already imported and read it (the best of 3)."""
    code = f"""
import time
from app.analysis import analyze
from app.analysis.readers import read_signal
from app.scenario.catalog import lookup_bearing
b = lookup_bearing("6205")
s = read_signal({str(path)!r}, sample_rate={sample_rate!r})
best = 1e9
for _ in range(3):
    started = time.perf_counter()
    analyze(s.x, s.fs, b.geometry, speed_hz={speed_hz!r})
    best = min(best, time.perf_counter() - started)
print(best)
"""
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"the analysis failed: {done.stderr.strip()}")
    return float(done.stdout.split()[-1])


def row(label: str, times: tuple[list[float], list[float]]) -> str:
    walls, cpus = times
    return (f"| {label} | {statistics.median(walls):.2f} | {min(walls):.2f} | {max(walls):.2f} | "
            f"{statistics.median(cpus):.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7, help="fresh processes per command (default 7)")
    parser.add_argument("--file", type=Path, help="a recording of your own to time (bearing 6205)")
    parser.add_argument("--sample-rate", type=float, default=FS, help="its sample rate, Hz (default 12000)")
    parser.add_argument("--speed-hz", type=float, default=SHAFT_HZ, help="its shaft speed, Hz (default 29.95)")
    args = parser.parse_args()
    bench = [sys.executable, "-m", "app.cli"]
    print(f"{args.repeats} fresh processes each; python {sys.version.split()[0]}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f}, {ROOT}")
    print("| command | wall s, median | min | max | CPU s, median |\n|---|---|---|---|---|")
    print(row("`bench --help`", timed(bench + ["--help"], args.repeats)), flush=True)
    with tempfile.TemporaryDirectory() as folder:
        if args.file is not None:
            files = {args.file.name: args.file}
        else:
            import scipy.io

            x = record()
            files = {"MAT (CWRU layout)": Path(folder) / "X100.mat", "CSV": Path(folder) / "record.csv"}
            scipy.io.savemat(files["MAT (CWRU layout)"], {"X100_DE_time": x[:, None], "X100RPM": SHAFT_HZ * 60})
            np.savetxt(files["CSV"], x, fmt="%.6g")
        for label, path in files.items():
            command = bench + ["analyze", str(path), "--bearing", "6205", "--sample-rate", f"{args.sample_rate:g}",
                               "--speed-hz", f"{args.speed_hz:g}", "--unit", "g"]
            times = timed(command, args.repeats)
            print(row(f"`bench analyze` of a {SECONDS:g} s, {args.sample_rate / 1000:g} kHz {label}", times),
                  flush=True)
        alone = analysis_alone(next(iter(files.values())), args.sample_rate, args.speed_hz)
        print(f"| of which the analysis alone (a warm process, best of 3) | {alone:.2f} | | | |")


if __name__ == "__main__":
    main()
