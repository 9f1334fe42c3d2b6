"""Queue overhead per job and submission latency of a real `bench serve` on loopback.

    .venv/bin/python benchmarks/service_latency.py [--jobs 20] [--submissions 1000] [--clients 50]

1. Overhead: a tiny scenario (10 ms simulated) end to end through the API (submit, a worker claims,
   simulates and stores, the client polls every 10 ms until `succeeded`), against the same
   simulation called directly in this process; medians of sequential jobs.
2. Latency: `--submissions` POST /v1/jobs from `--clients` concurrent clients; p50 / p99.
"""

import argparse
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx

from app.engine import simulate

TINY = {"operation": {"mode": "prescribed"}, "simulation": {"duration": 0.01, "sample_rate": 10000},
        "outputs": ["acc_x"]}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--jobs", type=int, default=20)
    parser.add_argument("--submissions", type=int, default=1000)
    parser.add_argument("--clients", type=int, default=50)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        url = f"sqlite:///{Path(folder) / 'bench.db'}"
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--no-auth", "--port", str(port),
                                 "--workers", "2", "--database-url", url], start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        base = f"http://127.0.0.1:{port}"
        try:
            for _ in range(150):
                try:
                    httpx.get(f"{base}/healthz", timeout=1)
                    break
                except httpx.TransportError:
                    time.sleep(0.2)
            simulate(TINY)
            direct = []
            for _ in range(args.jobs):
                started = time.perf_counter()
                simulate(TINY)
                direct.append(time.perf_counter() - started)
            through = []
            with httpx.Client(base_url=base, timeout=60) as c:
                c.post("/v1/jobs", json={"scenario": TINY})  # warm the workers' JIT cache
                time.sleep(3)
                for _ in range(args.jobs):
                    started = time.perf_counter()
                    job = c.post("/v1/jobs", json={"scenario": TINY}).json()
                    while c.get(f"/v1/jobs/{job['id']}").json()["status"] not in ("succeeded", "failed"):
                        time.sleep(0.01)
                    through.append(time.perf_counter() - started)

            def submit(n):
                latencies = []
                with httpx.Client(base_url=base, timeout=60) as c:
                    for _ in range(n):
                        started = time.perf_counter()
                        r = c.post("/v1/jobs", json={"scenario": TINY, "priority": -1})
                        latencies.append((time.perf_counter() - started, r.status_code))
                return latencies

            per_client = args.submissions // args.clients
            with ThreadPoolExecutor(args.clients) as pool:
                results = [x for batch in pool.map(submit, [per_client] * args.clients) for x in batch]
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=90)
    times = sorted(t for t, _ in results)
    codes = [code for _, code in results]
    d, t = statistics.median(direct), statistics.median(through)
    print("| measure | value |\n|---|---|")
    print(f"| tiny job, direct simulate() (median of {args.jobs}) | {1e3 * d:.1f} ms |")
    print(f"| tiny job, through API + queue + worker (median of {args.jobs}) | {1e3 * t:.1f} ms |")
    print(f"| queue overhead per job | {1e3 * (t - d):.1f} ms |")
    print(f"| submissions: {len(results)} from {args.clients} clients, 202 answers | {codes.count(202)} |")
    print(f"| submission latency p50 / p99 | {1e3 * times[len(times) // 2]:.1f} / "
          f"{1e3 * times[int(0.99 * len(times)) - 1]:.1f} ms |")


if __name__ == "__main__":
    main()
