"""What one sweep member costs, piece by piece, in this process (docs/performance.md, issue 18).

    .venv/bin/python benchmarks/member_cost.py [--repeats 5]

The member of ``sweep_speed.py`` (prescribed, outer race, 2 s at 20 kHz), and the paper bench at
20 kHz beside it: the simulation, the analysis of ``acc_sensor`` and the packing of the signals
as a worker stores them (best of ``--repeats`` each, ms); then, per channel of the packed member,
the deflate ratio of the packing's compressibility trial (its first ``signals.SAMPLE_BYTES``)
against the whole entry's, and whether the trial deflates it.
"""

import argparse
import sys
import time
import zlib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app import signals  # noqa: E402
from app.analysis import analyze_result  # noqa: E402
from app.engine import simulate  # noqa: E402

MEMBER = {"defects": [{"location": "outer", "width": 0.001}], "operation": {"mode": "prescribed", "speed_hz": 20},
          "simulation": {"duration": 2.0, "sample_rate": 20000}}
BENCH = {"defects": [{"location": "outer"}], "operation": {"mode": "bench", "start": "steady"},
         "simulation": {"duration": 2.0, "sample_rate": 20000}}


def best_ms(call, repeats: int):
    times, value = [], None
    for _ in range(repeats):
        started = time.perf_counter()
        value = call()
        times.append(time.perf_counter() - started)
    return 1e3 * min(times), value


def deflated(values: np.ndarray) -> float:
    raw = values.reshape(-1).view(np.uint8).tobytes()
    return len(zlib.compress(raw, 1)) / len(raw)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    for scenario in (MEMBER, BENCH):  # compile or load the kernels
        simulate({**scenario, "simulation": {**scenario["simulation"], "duration": 0.05}})
    print("| piece | ms, best of", args.repeats, "|\n|---|---|")
    bench_ms, _ = best_ms(lambda: simulate(BENCH), args.repeats)
    member_ms, result = best_ms(lambda: simulate(MEMBER), args.repeats)
    analysis_ms, _ = best_ms(lambda: analyze_result(result, "acc_sensor"), args.repeats)
    pack_ms, blob = best_ms(lambda: signals.pack(result.channels, result.scenario, result.info()), args.repeats)
    print(f"| simulate, the paper bench, 2 s at 20 kHz | {bench_ms:.1f} |")
    print(f"| simulate, the member | {member_ms:.1f} |")
    print(f"| analyse its acc_sensor | {analysis_ms:.1f} |")
    print(f"| pack its {len(result.channels)} channels ({len(blob) / 1e6:.2f} MB) | {pack_ms:.1f} |")
    print(f"\n| channel | deflate ratio, first {signals.SAMPLE_BYTES} bytes | whole entry | deflated |")
    print("|---|---|---|---|")
    for name, values in result.channels.items():
        values = values if name == "time" else values.astype(np.float32)
        trial = deflated(values.reshape(-1).view(np.uint8)[:signals.SAMPLE_BYTES])
        print(f"| {name} | {trial:.3f} | {deflated(values):.3f} | {signals._compresses(values, 1)} |")


if __name__ == "__main__":
    main()
