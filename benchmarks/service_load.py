"""The whole service under load: a mixed request load test, and job throughput by database and
number of worker processes.  Each run starts real `bench serve` processes on loopback.

    .venv/bin/python benchmarks/service_load.py load [--requests 5000] [--concurrency 50] [--database sqlite]
    .venv/bin/python benchmarks/service_load.py throughput [--jobs 24]

load: `--requests` requests from `--concurrency` concurrent clients, mixed 10 % submit (a tiny
      scenario), 40 % job status, 25 % list, 25 % download (signals NPZ of one channel, the PDF
      report, the result summary) of jobs finished beforehand; latency percentiles per kind, and
      the count of 5xx answers (which must be 0).
throughput: jobs per minute of the paper's case A (outer race, 1 s at 20 kHz, analysis and report
      included), with 1 and 2 worker processes, on SQLite and on PostgreSQL, the four runs one after
      the other in this one command so that they share the machine's state.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from contextlib import contextmanager
from pathlib import Path

import httpx

TINY = {"operation": {"mode": "prescribed"}, "simulation": {"duration": 0.01, "sample_rate": 10000},
        "outputs": ["acc_x"]}
CASE_A = {"name": "case A outer", "defects": [{"location": "outer"}], "operation": {"mode": "prescribed"},
          "simulation": {"duration": 1.0, "sample_rate": 20000}}
MIX = {"submit": 0.10, "status": 0.40, "list": 0.25, "download": 0.25}


@contextmanager
def database(kind: str):
    """A fresh database URL of ``kind`` (PostgreSQL: a throwaway database on 127.0.0.1:5432)."""
    from tests.databases import throwaway_database

    with tempfile.TemporaryDirectory() as folder:
        with throwaway_database(kind, Path(folder)) as url:
            yield url


@contextmanager
def service(url: str, workers: int):
    """`bench serve --no-auth` with ``workers`` worker processes; yields the base URL once every
    worker has registered (so the runs measure warm workers, not their start-up)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    args = ["serve", "--no-auth", "--port", str(port), "--database-url", url]
    args += ["--workers", str(workers)] if workers else ["--no-workers"]
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", *args], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                ready = httpx.get(f"{base}/v1/workers", timeout=1).json()
                if sum(w["state"] == "idle" for w in ready) >= workers:
                    break
            except httpx.TransportError:
                pass
            time.sleep(0.2)
        yield base
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=90)


def wait_all(client: httpx.Client, tag: str, count: int, timeout: float = 900) -> None:
    """Wait until the ``count`` jobs tagged ``tag`` have finished: one list request every 0.5 s
    (polling each job would load the machine the workers need)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        jobs = client.get("/v1/jobs", params={"tag": tag, "limit": 500}).json()["jobs"]
        if sum(j["status"] in ("succeeded", "failed", "cancelled") for j in jobs) == count:
            return
        time.sleep(0.5)
    raise RuntimeError(f"jobs tagged {tag} unfinished after {timeout} s")


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


async def mixed_load(base: str, finished: list[str], requests: int, concurrency: int, seed: int = 0):
    """Fire ``requests`` mixed requests from ``concurrency`` clients; returns
    ({kind: [latency s]}, Counter of status codes, wall time s)."""
    rng = random.Random(seed)
    kinds = rng.choices(list(MIX), weights=list(MIX.values()), k=requests)
    downloads = ["/v1/jobs/{}/signals?format=npz&channels=acc_x", "/v1/jobs/{}/report.pdf", "/v1/jobs/{}/result"]
    plan = []
    for kind in kinds:
        job = rng.choice(finished)
        if kind == "submit":
            plan.append((kind, "POST", "/v1/jobs", {"scenario": TINY, "priority": -1}))
        elif kind == "status":
            plan.append((kind, "GET", f"/v1/jobs/{job}", None))
        elif kind == "list":
            plan.append((kind, "GET", f"/v1/jobs?limit={rng.choice((10, 50, 200))}", None))
        else:
            plan.append((kind, "GET", rng.choice(downloads).format(job), None))
    latencies: dict[str, list[float]] = defaultdict(list)
    codes: Counter = Counter()
    queue: asyncio.Queue = asyncio.Queue()
    for item in plan:
        queue.put_nowait(item)

    async def client():
        async with httpx.AsyncClient(base_url=base, timeout=120) as c:
            while not queue.empty():
                kind, method, path, body = queue.get_nowait()
                started = time.perf_counter()
                r = await c.request(method, path, json=body)
                latencies[kind].append(time.perf_counter() - started)
                codes[r.status_code] += 1

    started = time.perf_counter()
    await asyncio.gather(*(client() for _ in range(concurrency)))
    return latencies, codes, time.perf_counter() - started


def run_load(args) -> None:
    with database(args.database) as url, service(url, workers=1) as base:
        with httpx.Client(base_url=base, timeout=60) as c:
            finished = [c.post("/v1/jobs", json={"scenario": CASE_A, "tags": ["seed"]}).json()["id"] for _ in range(8)]
            wait_all(c, "seed", len(finished))
        latencies, codes, wall = asyncio.run(mixed_load(base, finished, args.requests, args.concurrency))
    every = [t for values in latencies.values() for t in values]
    print(f"{args.requests} requests, {args.concurrency} concurrent, {args.database}, 1 worker: "
          f"{args.requests / wall:.0f} requests/s; status codes {dict(sorted(codes.items()))}")
    print("| kind | requests | p50 ms | p90 ms | p99 ms | max ms |\n|---|---|---|---|---|---|")
    for kind, values in [*sorted(latencies.items()), ("all", every)]:
        print(f"| {kind} | {len(values)} | {1e3 * percentile(values, 0.5):.1f} | {1e3 * percentile(values, 0.9):.1f} "
              f"| {1e3 * percentile(values, 0.99):.1f} | {1e3 * max(values):.1f} |")
    server_errors = sum(n for code, n in codes.items() if code >= 500)
    if server_errors:
        sys.exit(f"{server_errors} server errors")


def run_throughput(args) -> None:
    print("| database | workers | jobs | wall s | jobs/min |\n|---|---|---|---|---|")
    for kind in ("sqlite", "postgresql"):
        for workers in (1, 2):
            with database(kind) as url, service(url, workers) as base, httpx.Client(base_url=base, timeout=60) as c:
                started = time.perf_counter()
                ids = [c.post("/v1/jobs", json={"scenario": CASE_A, "tags": ["run"]}).json()["id"]
                       for _ in range(args.jobs)]
                wait_all(c, "run", len(ids))
                wall = time.perf_counter() - started
                assert all(c.get(f"/v1/jobs/{i}").json()["status"] == "succeeded" for i in ids)
            print(f"| {kind} | {workers} | {args.jobs} | {wall:.1f} | {60 * args.jobs / wall:.1f} |", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("load")
    p.add_argument("--requests", type=int, default=5000)
    p.add_argument("--concurrency", type=int, default=50)
    p.add_argument("--database", choices=("sqlite", "postgresql"), default="sqlite")
    p.set_defaults(run=run_load)
    p = sub.add_parser("throughput")
    p.add_argument("--jobs", type=int, default=24)
    p.set_defaults(run=run_throughput)
    args = parser.parse_args()
    args.run(args)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # for tests.databases
    main()
