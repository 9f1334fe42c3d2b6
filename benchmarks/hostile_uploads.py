"""The hostile uploads of the second hardening review, sent to a real server: how long the API
takes to answer each, what it answers, and how its peak memory grows.

    .venv/bin/python benchmarks/hostile_uploads.py [--max-values N]

It starts ``bench serve --no-workers --no-auth`` on a loopback port with a fresh SQLite file
(nothing is parsed: the API answers from each file's structure), sends every upload of
``tests/hostile.py`` plus the review's three costliest (a 4 MB CSV of one line of 2 M columns, an
NPZ of 50 000 one-value entries, an honest 8 MB CSV of 4 M values), and prints a line each: the
answer's time (s), status, field, and the API's peak resident memory (VmHWM) before and after.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.hostile import Upload, npz, uploads  # noqa: E402
from tests.service import start_server, stop_server  # noqa: E402


def peak_mb(pid: int) -> float:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--max-values", type=int, default=20_000_000, help="BENCH_MAX_UPLOAD_VALUES (default 20 M)")
    args = parser.parse_args()
    import numpy as np

    extra = [Upload("an honest CSV of 4,000,000 values (8 MB)", "csv", b"1\n" * 4_000_000, 202,
                    params={"sample_rate": 20000}),
             Upload("an NPZ of 50,000 entries again", "npz", npz({f"v{i}": np.zeros(1) for i in range(50_000)}), 422)]
    with tempfile.TemporaryDirectory() as folder:
        proc, base = start_server(f"sqlite:///{folder}/bench.db", "--no-workers", "--no-auth",
                                  max_upload_values=str(args.max_values), max_team_upload_bytes=str(10**10))
        try:
            with httpx.Client(base_url=base, timeout=600) as c:
                c.get("/v1/jobs")
                start = peak_mb(proc.pid)
                print(f"API peak memory at the start: {start:.0f} MB")
                print(f"{'upload':50s} {'bytes':>10s} {'time [s]':>9s} {'status':>6s} {'field':12s} {'peak [MB]':>9s}")
                for upload in uploads(args.max_values) + extra:
                    began = time.perf_counter()
                    answer = c.post("/v1/analyses", params=upload.query(), content=upload.content,
                                    headers={"content-type": "application/octet-stream"})
                    took = time.perf_counter() - began
                    field = answer.json()["errors"][0]["field"] if answer.status_code == 422 else ""
                    print(f"{upload.name[:50]:50s} {len(upload.content):10d} {took:9.3f} {answer.status_code:6d} "
                          f"{field:12s} {peak_mb(proc.pid):9.0f}")
                print(f"API peak memory grew by {peak_mb(proc.pid) - start:.0f} MB")
        finally:
            stop_server(proc)


if __name__ == "__main__":
    main()
