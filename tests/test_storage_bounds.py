"""Bounded storage and bounded sweeps (second hardening review, findings 2, 4 and 6), against a
real server and real SQLite files: uploads counted and held only while their job may run, a
team's quota, the write-ahead log cut back; a large sweep queued in batches by a job of its own,
resumed after a crash and stopped by a cancel; a sweep's report rendered once and stored."""

import sqlite3
import time

import httpx
import pytest

from app.core.config import Settings
from app.jobs import queue
from app.scenario.limits import ScenarioLimits
from app.store.db import checkpoint, make_engine, session_factory
from app.store.migrate import upgrade
from app.store.models import Job, SweepMember
from app.sweeps import service
from app.sweeps.models import SweepRequest
from tests.service import create_key, start_server, stop_server

SHORT = {"defects": [{"location": "outer"}], "operation": {"mode": "prescribed"},
         "simulation": {"duration": 0.05, "sample_rate": 10000}, "outputs": ["acc_sensor"]}
UPLOAD = b"time,acc\n" + b"".join(b"%.5f,%d\n" % (i / 20000, i % 7 - 3) for i in range(60_000))  # ~0.9 MB


def big_sweep(members: int, name: str = "big") -> dict:
    return {"name": name, "base": SHORT, "report": False,
            "parameters": [{"path": "operation.speed_hz", "range": {"start": 10, "stop": 40, "num": members}}]}


@pytest.fixture()
def factory(tmp_path):
    url = f"sqlite:///{tmp_path / 'bench.db'}"
    upgrade(url)
    return session_factory(make_engine(url))


def test_a_large_sweep_is_queued_in_batches_and_goes_on_after_a_crash(factory):
    request = SweepRequest.model_validate(big_sweep(3 * service.FILL_BATCH + 7))
    limits = ScenarioLimits.of(Settings())
    sweep = service.create(factory, request, owner_id=None, max_members=10_000, limits=limits, max_attempts=3)
    status = service.get(factory, sweep.id)
    assert status.filled == 0 and status.fill == "queued" and status.status == "queued"

    class Crash(Exception):
        pass

    calls = []

    def crash_after_two_batches(progress=None):
        calls.append(progress)
        if len(calls) == 3:
            raise Crash

    with pytest.raises(Crash):
        service.fill(factory, sweep.id, max_members=10_000, limits=limits, max_attempts=3,
                     checkpoint=crash_after_two_batches)
    assert service.get(factory, sweep.id).filled == 2 * service.FILL_BATCH  # whole batches, committed
    queued = service.fill(factory, sweep.id, max_members=10_000, limits=limits, max_attempts=3)
    assert queued == service.FILL_BATCH + 7
    with factory() as session:
        pairs = session.query(SweepMember.member, SweepMember.repetition).filter_by(sweep_id=sweep.id).all()
    assert len(pairs) == len(set(pairs)) == request_members(request)
    assert service.get(factory, sweep.id).status == "queued"  # the filler itself is still queued here


def request_members(request: SweepRequest) -> int:
    return request.parameters[0].range.num * request.repetitions


def test_a_cancelled_sweep_queues_no_more_members(factory):
    request = SweepRequest.model_validate(big_sweep(2 * service.FILL_BATCH + 1))
    limits = ScenarioLimits.of(Settings())
    sweep = service.create(factory, request, owner_id=None, max_members=10_000, limits=limits, max_attempts=3)
    with factory() as session:  # the filler has claimed its job and queued a first batch
        session.get(Job, sweep.fill_job_id).status = "running"
        session.commit()

    def cancel_after_the_first_batch(progress=None):
        if progress and progress > 0:
            service.cancel(factory, sweep.id)

    service.fill(factory, sweep.id, max_members=10_000, limits=limits, max_attempts=3,
                 checkpoint=cancel_after_the_first_batch)
    status = service.get(factory, sweep.id)
    assert status.filled == service.FILL_BATCH and status.counts == {"cancelled": service.FILL_BATCH}


def test_the_write_ahead_log_is_cut_back_by_a_checkpoint(factory, tmp_path):
    with factory() as session:
        session.add_all([queue.new("analysis", _analysis(), content=bytes(4_000_000)) for _ in range(5)])
        session.commit()
    wal = tmp_path / "bench.db-wal"
    assert wal.stat().st_size > 10_000_000
    checkpoint(factory)
    assert wal.stat().st_size == 0
    assert sqlite3.connect(tmp_path / "bench.db").execute("SELECT count(*) FROM jobs").fetchone() == (5,)


def _analysis():
    from app.jobs.measured import AnalysisRequest

    return AnalysisRequest(format="csv", bearing="6205", speed_hz=30)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('storage') / 'bench.db'}"
    keys = {"a": create_key(url, "a", team="lab-a"), "b": create_key(url, "b", team="lab-b"),
            "ops": create_key(url, "ops", admin=True)}
    # No workers: the jobs stay queued, holding their uploads.
    proc, base = start_server(url, "--no-workers", max_team_upload_bytes=str(3 * len(UPLOAD) + len(UPLOAD) // 2))
    yield base, keys
    stop_server(proc)


def client(server, who: str) -> httpx.Client:
    base, keys = server
    return httpx.Client(base_url=base, headers={"Authorization": f"Bearer {keys[who]}"}, timeout=60)


@pytest.mark.service
def test_uploads_count_against_the_team_quota_until_their_job_finishes(server):
    params = {"format": "csv", "bearing": "6205", "speed_hz": 30, "report": "false"}
    with client(server, "a") as a, client(server, "b") as b, client(server, "ops") as ops:
        held = [a.post("/v1/analyses", params=params, content=UPLOAD) for _ in range(3)]
        assert [r.status_code for r in held] == [202] * 3
        over = a.post("/v1/analyses", params=params, content=UPLOAD)
        assert over.status_code == 413 and "quota" in over.json()["detail"], over.text
        assert b.post("/v1/analyses", params=params, content=UPLOAD).status_code == 202  # another team's own
        metrics = ops.get("/metrics").text
        line = next(x for x in metrics.splitlines() if x.startswith('bench_storage_bytes{team="lab-a"}'))
        assert float(line.split()[-1]) >= 3 * len(UPLOAD)
        assert a.post(f"/v1/jobs/{held[0].json()['id']}/cancel").status_code == 200  # finished: its upload dropped
        assert a.post("/v1/analyses", params=params, content=UPLOAD).status_code == 202


@pytest.mark.service
def test_a_large_sweep_answers_at_once_and_is_filled_by_its_job(server):
    with client(server, "a") as a, client(server, "b") as b:
        created = a.post("/v1/sweeps", json=big_sweep(2 * service.FILL_BATCH + 3, "filled later"))
        assert created.status_code == 202, created.text
        view = created.json()
        assert view["members"] == 2 * service.FILL_BATCH + 3 and view["filled"] == 0 and view["status"] == "queued"
        fillers = [j for j in a.get("/v1/jobs", params={"limit": 500}).json()["jobs"] if j["kind"] == "sweep_fill"]
        assert len(fillers) == 1 and fillers[0]["priority"] == service.FILL_PRIORITY
        assert b.post("/v1/jobs", json={"scenario": SHORT}).status_code == 202  # others are not held up
        assert a.post(f"/v1/sweeps/{view['id']}/cancel").status_code == 200
        assert a.get(f"/v1/sweeps/{view['id']}").json()["status"] == "cancelled"  # nothing will be queued


@pytest.mark.service
def test_a_sweeps_report_is_rendered_once_and_served_stored(tmp_path):
    url = f"sqlite:///{tmp_path / 'bench.db'}"
    proc, base = start_server(url, "--workers", "1", "--no-auth")
    try:
        with httpx.Client(base_url=base, timeout=60) as c:
            # filled by its job in the worker, then each member run there (signals only: quick)
            sweep = c.post("/v1/sweeps", json={**big_sweep(service.FILL_BATCH + 1, "reported"), "analysis": False}).json()
            wait(lambda: c.get(f"/v1/sweeps/{sweep['id']}").json()["status"] == "succeeded")
            assert c.get(f"/v1/sweeps/{sweep['id']}").json()["filled"] == service.FILL_BATCH + 1
            first = c.get(f"/v1/sweeps/{sweep['id']}/report.pdf")
            assert first.status_code == 202 and first.json()["kind"] == "sweep_report"
            job = first.json()["id"]
            assert c.get(f"/v1/sweeps/{sweep['id']}/report.pdf").json()["id"] == job  # the same job, once
            wait(lambda: c.get(f"/v1/jobs/{job}").json()["status"] == "succeeded")
            served = [c.get(f"/v1/sweeps/{sweep['id']}/report.pdf") for _ in range(2)]
            assert all(r.status_code == 200 and r.content.startswith(b"%PDF") for r in served)
            assert served[0].headers["etag"] == served[1].headers["etag"]
            again = c.get(f"/v1/sweeps/{sweep['id']}/report.pdf", headers={"If-None-Match": served[0].headers["etag"]})
            assert again.status_code == 304
            reports = [j for j in c.get("/v1/jobs").json()["jobs"] if j["kind"] == "sweep_report"]
            assert [j["id"] for j in reports] == [job]
    finally:
        stop_server(proc)


def wait(condition, timeout: float = 300) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail("condition not met in time")
        time.sleep(0.3)
