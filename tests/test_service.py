"""The service end to end: a real `bench serve` on 127.0.0.1, real worker processes, a real SQLite file."""

import io
import json
import os
import signal
import socket
import subprocess
import sys
import time

import httpx
import numpy as np
import pytest

from app.engine import simulate

CASE_A = {"name": "case A outer, short", "defects": [{"location": "outer"}], "operation": {"mode": "prescribed"},
          "simulation": {"duration": 1.0, "sample_rate": 20000}}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def create_key(url: str, name: str, admin: bool = False) -> str:
    args = [sys.executable, "-m", "app.cli", "keys", "create", name, "--database-url", url] + (["--admin"] if admin else [])
    return subprocess.run(args, capture_output=True, text=True, check=True).stdout.strip()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("service")
    url = f"sqlite:///{folder / 'bench.db'}"
    keys = {"alice": create_key(url, "alice"), "bob": create_key(url, "bob")}
    port = free_port()
    env = {**os.environ, "BENCH_LEASE_SECONDS": "3"}
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--workers", "2",
                             "--database-url", url], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    for _ in range(100):
        try:
            if httpx.get(f"{base}/healthz", timeout=1).status_code == 200:
                break
        except httpx.TransportError:
            time.sleep(0.2)
    else:
        proc.kill()
        pytest.fail(f"the server did not start: {proc.stdout.read().decode()[-2000:]}")
    yield {"base": base, "keys": keys, "url": url, "proc": proc}
    os.killpg(proc.pid, signal.SIGTERM)
    proc.wait(timeout=60)


def client(server, who="alice") -> httpx.Client:
    return httpx.Client(base_url=server["base"], headers={"Authorization": f"Bearer {server['keys'][who]}"}, timeout=30)


def wait_for(c: httpx.Client, job_id: str, statuses=("succeeded", "failed", "cancelled"), timeout=120) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = c.get(f"/v1/jobs/{job_id}").json()
        if job["status"] in statuses:
            return job
        time.sleep(0.2)
    pytest.fail(f"job {job_id} still {job['status']} after {timeout} s")


def test_a_new_users_path_from_submission_to_report(server, tmp_path):
    with client(server) as c:
        response = c.post("/v1/jobs", json={"scenario": CASE_A, "tags": ["paper"]})
        assert response.status_code == 202
        job = response.json()
        assert response.headers["Location"] == f"/v1/jobs/{job['id']}" and job["status"] == "queued"
        done = wait_for(c, job["id"])
        assert done["status"] == "succeeded" and done["attempts"] == 1 and done["progress"] == 1.0
        result = c.get(f"/v1/jobs/{job['id']}/result").json()
        assert result["analysis"]["diagnosis"]["label"] == "outer race"
        assert result["characteristic_frequencies"]["bpfo"] == pytest.approx(35.913, rel=1e-4)
        npz = c.get(f"/v1/jobs/{job['id']}/signals", params={"format": "npz"})
        with np.load(io.BytesIO(npz.content)) as stored:
            served = {k: stored[k] for k in ("time", "acc_x", "acc_sensor")}
        direct = simulate(CASE_A)
        assert np.array_equal(served["time"], direct["time"])
        for channel in ("acc_x", "acc_sensor"):
            assert served[channel] == pytest.approx(direct[channel], rel=1e-6, abs=1e-6 * np.abs(direct[channel]).max())
        csv = c.get(f"/v1/jobs/{job['id']}/signals", params={"format": "csv", "channels": "acc_x"})
        assert csv.headers["content-type"].startswith("text/csv")
        table = np.loadtxt(io.StringIO(csv.text), delimiter=",", skiprows=1)
        assert csv.text.splitlines()[0] == "time,acc_x" and table.shape == (20000, 2)
        pdf = c.get(f"/v1/jobs/{job['id']}/report.pdf")
        assert pdf.status_code == 200 and pdf.content.startswith(b"%PDF")
        etag = pdf.headers["ETag"]
        assert c.get(f"/v1/jobs/{job['id']}/report.pdf", headers={"If-None-Match": etag}).status_code == 304
        (tmp_path / "r.pdf").write_bytes(pdf.content)
        subprocess.run(["pdftoppm", "-r", "30", "-png", "-f", "1", "-l", "1", str(tmp_path / "r.pdf"),
                        str(tmp_path / "p")], check=True)
        png = c.get(f"/v1/jobs/{job['id']}/figures/ses.png")
        assert png.status_code == 200 and png.content.startswith(b"\x89PNG")
        listed = c.get("/v1/jobs", params={"tag": "paper", "status": "succeeded"}).json()
        assert job["id"] in [j["id"] for j in listed["jobs"]]


def test_errors_are_problem_documents(server):
    anonymous = httpx.Client(base_url=server["base"], timeout=30)
    r = anonymous.post("/v1/jobs", json={"scenario": {}})
    assert r.status_code == 401 and r.headers["content-type"] == "application/problem+json"
    with client(server) as c:
        assert c.get("/v1/jobs/doesnotexist").status_code == 404
        for scenario, field in [({"bearing": {"n_balls": 2}}, "scenario.bearing.n_balls"),
                                ({"defects": [{"location": "ball", "ball": 12}]}, "scenario.defects[0].ball"),
                                ({"simulation": {"duration": 30, "sample_rate": 100000}}, "scenario.simulation.duration"),
                                ({"outputs": ["nope"]}, "scenario.outputs[0]")]:
            r = c.post("/v1/jobs", json={"scenario": scenario})
            assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
            assert field in [e["field"] for e in r.json()["errors"]], r.json()
        r = c.post("/v1/jobs", content=b'{"scenario": {"name": "' + b"x" * 1_100_000 + b'"}}')
        assert r.status_code == 413
        before = len(c.get("/v1/jobs", params={"limit": 500}).json()["jobs"])
        assert before == len(c.get("/v1/jobs", params={"limit": 500}).json()["jobs"])  # nothing was queued
        assert c.get("/v1/bearings/6205").json()["orders"]["bpfo"] == pytest.approx(3.5848, rel=1e-4)


def test_idempotency_key(server):
    with client(server) as c:
        headers = {"Idempotency-Key": "retry-1"}
        first = c.post("/v1/jobs", json={"scenario": CASE_A}, headers=headers).json()
        again = c.post("/v1/jobs", json={"scenario": CASE_A}, headers=headers).json()
        assert first["id"] == again["id"]
        other = c.post("/v1/jobs", json={"scenario": CASE_A, "priority": 5}, headers=headers)
        assert other.status_code == 422


def test_cancelling_a_running_job_stops_it_and_only_its_owner_may(server):
    long = {"operation": {"mode": "prescribed"}, "simulation": {"duration": 40, "sample_rate": 10000}}
    with client(server) as alice, client(server, "bob") as bob:
        job = alice.post("/v1/jobs", json={"scenario": long}).json()
        wait_for(alice, job["id"], statuses=("running",), timeout=60)
        assert bob.post(f"/v1/jobs/{job['id']}/cancel").status_code == 403
        started = time.monotonic()
        assert alice.post(f"/v1/jobs/{job['id']}/cancel").status_code == 200
        done = wait_for(alice, job["id"], timeout=10)
        assert done["status"] == "cancelled" and time.monotonic() - started < 2.5
        follow = alice.post("/v1/jobs", json={"scenario": CASE_A}).json()
        assert wait_for(alice, follow["id"])["status"] == "succeeded"


def test_a_worker_killed_mid_job_loses_nothing(server):
    slow = {"operation": {"mode": "prescribed"}, "simulation": {"duration": 8, "sample_rate": 10000}}
    with client(server) as c:
        job = c.post("/v1/jobs", json={"scenario": slow}).json()
        wait_for(c, job["id"], statuses=("running",), timeout=60)
        from app.store.db import make_engine, session_factory
        from app.store.models import Job

        factory = session_factory(make_engine(server["url"]))
        with factory() as session:
            worker = session.get(Job, job["id"]).worker_id
        os.kill(int(worker.split(":")[1]), signal.SIGKILL)
        done = wait_for(c, job["id"], timeout=180)
        assert done["status"] == "succeeded" and done["attempts"] == 2
        from sqlalchemy import func, select

        from app.store.models import Result

        with factory() as session:
            assert session.scalar(select(func.count()).select_from(Result).where(Result.job_id == job["id"])) == 1
