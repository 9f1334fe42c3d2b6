"""Scale-out on PostgreSQL under faults: worker processes on several "hosts" (distinct worker names)
sharing one database, a worker host killed with SIGKILL midway, and the database server itself
restarted while jobs run.  Every job must succeed, and be stored exactly once."""

import json
import os
import signal
import time
from collections import Counter
from pathlib import Path

import httpx
import pytest
from sqlalchemy import func, select

from app.store.db import make_engine, session_factory
from app.store.models import Job, Result
from tests.databases import private_postgres, throwaway_database
from tests.service import free_port, spawn, start_server, stop_server

pytestmark = pytest.mark.service

SHORT = {"operation": {"mode": "prescribed"}, "defects": [{"location": "outer"}],
         "simulation": {"duration": 0.3, "sample_rate": 20000}, "outputs": ["acc_x", "acc_sensor"]}


def json_log(path: str) -> list[dict]:
    """The JSON log lines of a process (BENCH_LOG_FORMAT=json); anything else is skipped."""
    entries = []
    for line in Path(path).read_text(errors="replace").splitlines():
        if line.startswith("{"):
            entries.append(json.loads(line))
    return entries


def statuses(c: httpx.Client, ids: list[str]) -> Counter:
    return Counter(c.get(f"/v1/jobs/{i}").json()["status"] for i in ids)


def wait_until(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.25)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


def test_three_worker_hosts_share_sixty_jobs_and_survive_one_killed_midway(tmp_path):
    with throwaway_database("postgresql", tmp_path) as url:
        api, base = start_server(url, "--no-workers", "--no-auth", log_format="json")
        hosts = {name: spawn("worker", "--name", name, "--concurrency", "1", "--database-url", url, log_format="json")
                 for name in ("host-a", "host-b", "host-c")}
        engine = make_engine(url)
        factory = session_factory(engine)
        try:
            with httpx.Client(base_url=base, timeout=30) as c:
                ids = [c.post("/v1/jobs", json={"scenario": SHORT, "tags": ["scale-out"]}).json()["id"]
                       for _ in range(60)]

                def host_b_busy_after_a_third() -> bool:
                    with factory() as session:
                        done = session.scalar(select(func.count()).select_from(Job).where(Job.status == "succeeded"))
                        running_b = session.scalar(select(func.count()).select_from(Job).where(
                            Job.status == "running", Job.worker_id.like("host-b:%")))
                    return done >= 20 and running_b == 1

                # The host is frozen before its running job is read, so that the job cannot finish between
                # the read and the kill (one did, as the check passed); if it ended just before the freeze,
                # the host runs on and takes its next job.
                while True:
                    wait_until(host_b_busy_after_a_third, 300, "host-b to run a job after 20 jobs succeeded")
                    os.killpg(hosts["host-b"].pid, signal.SIGSTOP)
                    with factory() as session:
                        killed = session.scalar(select(Job.id).where(Job.status == "running",
                                                                     Job.worker_id.like("host-b:%")))
                    if killed is not None:
                        break
                    os.killpg(hosts["host-b"].pid, signal.SIGCONT)
                os.killpg(hosts["host-b"].pid, signal.SIGKILL)  # the whole host: supervisor and worker
                hosts["host-b"].wait(timeout=60)
                wait_until(lambda: statuses(c, ids)["succeeded"] == 60, 300, "all 60 jobs to succeed")

                def registry_settled() -> bool:
                    # The killed host silent, the two others seen within a lease: a loaded machine may
                    # delay a survivor's heartbeat for a moment, so wait for it rather than race it.
                    states = {w["host"]: w["state"] for w in c.get("/v1/workers").json() if w["state"] != "stopped"}
                    return states.get("host-b") == "silent" and {states.get("host-a"), states.get("host-c")} <= {
                        "idle", "busy"}

                wait_until(registry_settled, 120, "the registry to show host-b silent and the others alive")
                workers = {w["host"]: w for w in c.get("/v1/workers").json()}
                metrics = c.get("/metrics").text
            with factory() as session:
                jobs = session.scalars(select(Job).where(Job.id.in_(ids))).all()
                results = session.scalar(select(func.count()).select_from(Result).where(Result.job_id.in_(ids)))
            assert results == 60
            by_host = Counter(job.worker_id.split(":")[0] for job in jobs)
            assert set(by_host) == {"host-a", "host-b", "host-c"} and sum(by_host.values()) == 60
            # The killed host's job was run again and finished elsewhere.
            killed_job = next(job for job in jobs if job.id == killed)
            assert killed_job.attempts >= 2 and killed_job.worker_id.split(":")[0] != "host-b"
            # Exactly once: each surviving worker logged "succeeded" once for each job it holds, and
            # anything else only as "lost" (a lease that expired while a loaded machine did not beat:
            # the job was re-run by another worker, whose result is the one stored).
            finished = [e for name in ("host-a", "host-c") for e in json_log(hosts[name].log_path)
                        if e.get("message", "").startswith("job ") and "status" in e]
            succeeded = [e["job_id"] for e in finished if e["status"] == "succeeded"]
            assert len(succeeded) == len(set(succeeded)) == by_host["host-a"] + by_host["host-c"]
            assert {e["status"] for e in finished} <= {"succeeded", "lost"}
            assert workers["host-b"]["state"] == "silent"
            assert {workers[h]["state"] for h in ("host-a", "host-c")} <= {"idle", "busy"}
            assert 'bench_workers{state="silent"} 1' in metrics and 'bench_jobs{status="succeeded"} 60' in metrics
            requests = [e for e in json_log(api.log_path) if e.get("logger") == "bench.api"]
            assert requests and all({"method", "path", "status", "ms"} <= set(e) for e in requests)
        finally:
            engine.dispose()
            for name, proc in hosts.items():
                if proc.poll() is None:
                    os.killpg(proc.pid, signal.SIGTERM)
                    proc.wait(timeout=90)
            stop_server(api)


def test_the_service_rides_out_a_postgresql_restart(tmp_path):
    with private_postgres(free_port()) as server, throwaway_database("postgresql", tmp_path, server.admin_url) as url:
        api, base = start_server(url, "--workers", "2", "--no-auth")
        engine = make_engine(url)
        try:
            with httpx.Client(base_url=base, timeout=30) as c:
                ids = [c.post("/v1/jobs", json={"scenario": {**SHORT, "simulation": {"duration": 1.0}}}).json()["id"]
                       for _ in range(12)]
                wait_until(lambda: statuses(c, ids)["succeeded"] >= 2, 180, "two jobs to succeed")
                engine.dispose()
                server.stop("fast")  # every connection is cut
                down = c.get(f"/v1/jobs/{ids[0]}")
                assert down.status_code == 503 and down.headers["content-type"] == "application/problem+json"
                assert "Retry-After" in down.headers and c.get("/healthz").status_code == 503
                stopped = time.monotonic()
                # The workers meet the outage (a claim, a heartbeat or a completion says so), and it
                # lasts longer than the 3 s lease, so that running jobs' leases expire meanwhile.
                log = Path(api.log_path)
                wait_until(lambda: "database unavailable" in log.read_text(errors="replace")
                           and time.monotonic() - stopped > 4, 120, "the workers to meet the outage")
                server.start()
                wait_until(lambda: c.get("/healthz").status_code == 200, 60, "the API to reconnect")
                wait_until(lambda: statuses(c, ids)["succeeded"] == 12, 300, "all 12 jobs to succeed")
            factory = session_factory(engine)
            with factory() as session:
                assert session.scalar(select(func.count()).select_from(Result).where(Result.job_id.in_(ids))) == 12
                assert all(j.attempts <= 2 for j in session.scalars(select(Job).where(Job.id.in_(ids))))
        finally:
            engine.dispose()
            stop_server(api)
