"""Helpers of the tests that run the real service: ``bench serve`` and ``bench worker`` processes
on loopback, each logging to a file of its own (a pipe nobody reads would fill up and block it)."""

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time

import httpx
import pytest


def spawn(*args: str, **settings: str) -> subprocess.Popen:
    """``python -m app.cli ARGS`` in a session of its own, with the given ``BENCH_`` settings and a
    3 s lease; its output goes to ``proc.log_path``."""
    env = {**os.environ, "BENCH_LEASE_SECONDS": "3", **{f"BENCH_{k.upper()}": v for k, v in settings.items()}}
    log = tempfile.NamedTemporaryFile(prefix=f"bench-{args[0]}-", suffix=".log", delete=False)
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", *args], env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)
    proc.log_path = log.name
    log.close()
    return proc


def log_tail(proc: subprocess.Popen, chars: int = 3000) -> str:
    with open(proc.log_path, errors="replace") as f:
        return f.read()[-chars:]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def create_key(url: str, name: str, admin: bool = False, team: str = "default") -> str:
    args = [sys.executable, "-m", "app.cli", "keys", "create", name, "--team", team, "--database-url", url] + (
        ["--admin"] if admin else [])
    return subprocess.run(args, capture_output=True, text=True, check=True).stdout.strip()


def start_server(url: str, *options: str, **settings: str) -> tuple[subprocess.Popen, str]:
    """``bench serve`` on a free loopback port, with a 3 s lease and the given ``BENCH_`` settings;
    returns (process, base URL)."""
    port = free_port()
    proc = spawn("serve", "--port", str(port), "--database-url", url, *options, **settings)
    base = f"http://127.0.0.1:{port}"
    # Up to three minutes, not a count of tries: a loaded machine takes its time to import and migrate.
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if httpx.get(f"{base}/healthz", timeout=10).status_code == 200:
                return proc, base
        except httpx.TransportError:
            time.sleep(0.2)
    proc.kill()
    pytest.fail(f"the server did not start: {log_tail(proc)}")


def stop_server(proc: subprocess.Popen) -> None:
    os.killpg(proc.pid, signal.SIGTERM)
    proc.wait(timeout=90)


def wait_for(c: httpx.Client, job_id: str, statuses=("succeeded", "failed", "cancelled"), timeout=120) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = c.get(f"/v1/jobs/{job_id}").json()
        if job["status"] in statuses:
            return job
        time.sleep(0.2)
    pytest.fail(f"job {job_id} still {job['status']} after {timeout} s")


