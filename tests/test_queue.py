"""The job queue on a real SQLite file and a real PostgreSQL database: claims, leases, rescue,
idempotency, completion."""

import json
import multiprocessing
import time
from datetime import timedelta

import pytest
from sqlalchemy import inspect, select, update

from app.jobs import queue
from app.jobs.kinds import kind_of
from app.scenario import load_scenario
from app.store import blobs
from app.store.db import make_engine, session_factory, utcnow
from app.store.migrate import downgrade, upgrade
from app.store.models import Artefact, Base, Job, Result

SCENARIO = load_scenario({"operation": {"mode": "prescribed"}, "simulation": {"duration": 0.01}})


@pytest.fixture
def database(database_url):
    url = database_url
    upgrade(url)
    engine = make_engine(url)
    yield url, session_factory(engine)
    engine.dispose()


def test_migrations_go_up_and_down_and_match_the_models(database_url):
    url = database_url
    upgrade(url)
    engine = make_engine(url)
    tables = set(inspect(engine).get_table_names())
    assert {"jobs", "results", "artefacts", "api_keys", "alembic_version"} <= tables
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    with engine.connect() as connection:
        differences = compare_metadata(MigrationContext.configure(connection), Base.metadata)
    assert differences == []
    engine.dispose()
    downgrade(url)
    engine = make_engine(url)
    assert set(inspect(engine).get_table_names()) == {"alembic_version"}
    engine.dispose()


def test_hosts_starting_together_migrate_one_after_the_other(database_url):
    # An API and worker hosts starting at once each migrate on start.
    with multiprocessing.get_context("spawn").Pool(4) as pool:
        pool.map(upgrade, [database_url] * 4)
    from alembic.script import ScriptDirectory

    from app.store.migrate import alembic_config

    head = ScriptDirectory.from_config(alembic_config(database_url)).get_current_head()
    engine = make_engine(database_url)
    with engine.connect() as connection:
        assert connection.exec_driver_sql("SELECT version_num FROM alembic_version").scalars().all() == [head]
    engine.dispose()


def test_jobs_are_claimed_by_priority_then_age_and_only_once(database):
    _, factory = database
    low, _ = queue.insert(factory, "simulation", SCENARIO, priority=0)
    high, _ = queue.insert(factory, "simulation", SCENARIO, priority=5)
    later, _ = queue.insert(factory, "simulation", SCENARIO, priority=0)
    order = [queue.claim(factory, "w1", 30).id for _ in range(3)]
    assert order == [high.id, low.id, later.id]
    assert queue.claim(factory, "w1", 30) is None
    job = queue.get(factory, high.id)
    assert job.status == "running" and job.attempts == 1 and job.worker_id == "w1"


def _claim_all(url, worker, out):
    factory = session_factory(make_engine(url))
    claimed = []
    while (job := queue.claim(factory, worker, 30)) is not None:
        claimed.append(job.id)
    out.put(claimed)


def test_concurrent_workers_never_claim_the_same_job(database):
    url, factory = database
    ids = {queue.insert(factory, "simulation", SCENARIO)[0].id for _ in range(120)}
    out = multiprocessing.get_context("spawn").Queue()
    procs = [multiprocessing.get_context("spawn").Process(target=_claim_all, args=(url, f"w{i}", out))
             for i in range(4)]
    for p in procs:
        p.start()
    claimed = [job for _ in procs for job in out.get(timeout=120)]
    for p in procs:
        p.join(timeout=30)
    assert len(claimed) == len(ids) and set(claimed) == ids  # each exactly once


def test_expired_leases_are_rescued_until_the_attempts_run_out(database):
    _, factory = database
    job, _ = queue.insert(factory, "simulation", SCENARIO, max_attempts=2)
    assert queue.claim(factory, "dead-1", lease_seconds=0.05).id == job.id
    time.sleep(0.1)
    assert queue.rescue_expired(factory) == (1, 0)
    rescued = queue.get(factory, job.id)
    assert rescued.status == "queued"
    # The first worker comes back too late: it no longer holds the job.
    assert queue.heartbeat(factory, job.id, "dead-1", 0.5, 30) is False
    # Queued again after its kind's back-off, and not claimed before.
    delay = (rescued.scheduled_at - utcnow()).total_seconds()
    assert 0 < delay <= kind_of("simulation").retry.delay(1)
    assert queue.claim(factory, "dead-2", lease_seconds=0.05) is None and not queue.has_claimable(factory)
    _reschedule_now(factory, job.id)
    assert queue.claim(factory, "dead-2", lease_seconds=0.05).id == job.id
    time.sleep(0.1)
    assert queue.rescue_expired(factory) == (0, 1)
    failed = queue.get(factory, job.id)
    assert failed.status == "failed" and failed.attempts == 2 and "lease expired" in failed.error


def _reschedule_now(factory, job_id: str) -> None:
    with factory() as session, session.begin():
        session.execute(update(Job).where(Job.id == job_id).values(scheduled_at=utcnow() - timedelta(seconds=1)))


def test_heartbeat_renews_the_lease_and_reports_cancellation(database):
    _, factory = database
    job, _ = queue.insert(factory, "simulation", SCENARIO)
    queue.claim(factory, "w", lease_seconds=1.0)
    for _ in range(3):  # 1.5 s in all, longer than one lease: only the renewals keep it
        time.sleep(0.5)
        assert queue.heartbeat(factory, job.id, "w", 0.3, lease_seconds=1.0) is True
        assert queue.rescue_expired(factory) == (0, 0)
    assert queue.get(factory, job.id).progress == pytest.approx(0.3)
    queue.cancel(factory, job.id)
    assert queue.heartbeat(factory, job.id, "w", 0.4, 1.0) is False  # stop
    assert queue.mark_cancelled(factory, job.id, "w")
    assert queue.get(factory, job.id).status == "cancelled"


def test_a_queued_job_is_cancelled_at_once_and_never_claimed(database):
    _, factory = database
    job, _ = queue.insert(factory, "simulation", SCENARIO)
    assert queue.cancel(factory, job.id).status == "cancelled"
    assert queue.claim(factory, "w", 30) is None
    with pytest.raises(queue.NotFound):
        queue.cancel(factory, "nope")


def test_idempotency_key_returns_the_first_job_or_refuses_another_request(database):
    _, factory = database
    first, created = queue.insert(factory, "simulation", SCENARIO, idempotency_key="k1")
    again, created_again = queue.insert(factory, "simulation", SCENARIO, idempotency_key="k1")
    assert created and not created_again and again.id == first.id
    with pytest.raises(queue.IdempotencyConflict):
        queue.insert(factory, "simulation", SCENARIO, priority=3, idempotency_key="k1")
    other, created_other = queue.insert(factory, "simulation", SCENARIO, idempotency_key="k2")
    assert created_other and other.id != first.id


def test_racing_retries_of_the_keyless_local_user_make_one_job(database):
    # owner NULL (a server without API keys): the unique (owner, key) constraint does not cover
    # NULLs on PostgreSQL; the partial unique index must.
    from concurrent.futures import ThreadPoolExecutor

    _, factory = database
    barrier = __import__("threading").Barrier(8)

    def retry(_):
        barrier.wait()
        return queue.insert(factory, "simulation", SCENARIO, idempotency_key="race")

    with ThreadPoolExecutor(8) as pool:
        outcomes = list(pool.map(retry, range(8)))
    assert len({job.id for job, _ in outcomes}) == 1 and sum(created for _, created in outcomes) == 1
    with factory() as session:
        assert len(session.scalars(select(Job).where(Job.idempotency_key == "race")).all()) == 1


def test_completion_stores_result_and_artefacts_atomically_and_only_for_the_holder(database):
    _, factory = database
    job, _ = queue.insert(factory, "simulation", SCENARIO)
    queue.claim(factory, "w", 30)
    artefacts = [queue.ArtefactData("report.pdf", "application/pdf", b"%PDF-1.4 test")]
    assert not queue.complete(factory, job.id, "intruder", summary={}, signals=b"x", sample_rate=1.0,
                              engine_version="0", artefacts=artefacts)
    with factory() as session:
        assert session.scalar(select(Result).where(Result.job_id == job.id)) is None
    assert queue.complete(factory, job.id, "w", summary={"ok": 1}, signals=b"npz", sample_rate=50000.0,
                          engine_version="0.2.0", artefacts=artefacts)
    with factory() as session:
        done = session.get(Job, job.id)
        assert done.status == "succeeded" and done.progress == 1.0
        assert blobs.signals_of(session, job.id) == b"npz"
        stored = session.scalar(select(Artefact).where(Artefact.job_id == job.id))
        assert stored.name == "report.pdf" and len(stored.etag) == 64
    # A second completion (a late duplicate) changes nothing.
    assert not queue.complete(factory, job.id, "w", summary={}, signals=b"", sample_rate=1.0, engine_version="0")


def test_bench_migrate_creates_the_schema(tmp_path):
    import subprocess
    import sys

    url = f"sqlite:///{tmp_path / 'sub' / 'cli.db'}"
    done = subprocess.run([sys.executable, "-m", "app.cli", "migrate", "--database-url", url],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    engine = make_engine(url)
    assert "jobs" in inspect(engine).get_table_names()
    engine.dispose()
    bad = subprocess.run([sys.executable, "-m", "app.cli", "migrate", "--database-url", "postgresql+nodriver://x/y"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and len(bad.stderr.strip().splitlines()) == 1


def test_one_owner_s_backlog_does_not_starve_another_s_first_job(database):
    from app.auth.keys import create_key

    _, database = database
    (a, _), (b, _) = create_key(database, "a", team="t"), create_key(database, "b", team="t")
    backlog = [queue.insert(database, "simulation", SCENARIO, owner_id=a.id, team="t", reuse=False, tags=[str(i)])[0].id
               for i in range(20)]
    late, _ = queue.insert(database, "simulation", SCENARIO, owner_id=b.id, team="t", reuse=False)
    claimed = [queue.claim(database, "w", 30).id for _ in range(3)]
    assert claimed == [backlog[0], late.id, backlog[1]]
    urgent, _ = queue.insert(database, "simulation", SCENARIO, owner_id=a.id, team="t", priority=5, reuse=False)
    assert queue.claim(database, "w", 30).id == urgent.id  # priority still comes first


def test_a_cached_result_shares_the_stored_signals_and_pruning_keeps_what_is_shared(database):
    from datetime import timedelta

    from sqlalchemy import func, update

    from app.engine import ENGINE_VERSION
    from app.jobs.retention import prune
    from app.store.models import Blob

    _, factory = database
    first, _ = queue.insert(factory, "simulation", SCENARIO, report=False)
    queue.claim(factory, "w", 30)
    signals = b"signals " * 10_000
    assert queue.complete(factory, first.id, "w", summary={}, signals=signals, sample_rate=1.0,
                          engine_version=ENGINE_VERSION)
    copies = [queue.insert(factory, "simulation", SCENARIO, report=False)[0] for _ in range(5)]
    assert all(c.cached_from == first.id and c.status == "succeeded" for c in copies)
    with factory() as session:
        assert session.scalar(select(func.count()).select_from(Blob)) == 1  # one copy, six results
        assert all(blobs.signals_of(session, c.id) == signals for c in copies)
    with factory() as session, session.begin():  # the first job is old, its copies are not
        session.execute(update(Job).where(Job.id == first.id).values(finished_at=Job.finished_at - timedelta(days=10)))
    report = prune(factory, 5)
    assert report.results == 1 and report.bytes == 0  # its signals are still named by the copies
    with factory() as session:
        assert blobs.signals_of(session, first.id) is None and blobs.signals_of(session, copies[0].id) == signals
    with factory() as session, session.begin():
        session.execute(update(Job).values(finished_at=Job.finished_at - timedelta(days=10)))
    assert prune(factory, 5).bytes == len(signals)
    with factory() as session:
        assert session.scalar(select(func.count()).select_from(Blob)) == 0


def test_the_blob_migration_moves_stored_signals_and_back(database_url):
    from sqlalchemy import text

    upgrade(database_url, "0006")
    engine = make_engine(database_url)
    with engine.begin() as connection:
        for job_id, content in (("a" * 32, b"same"), ("b" * 32, b"same"), ("c" * 32, b"other")):
            connection.execute(text("INSERT INTO jobs (id, status, priority, scenario, scenario_hash, tags, attempts, "
                                    "max_attempts, progress, cancel_requested, created_at, kind, report, fair_rank) "
                                    "VALUES (:id, 'succeeded', 0, '{}', 'h', '[]', 1, 3, 1.0, false, "
                                    "CURRENT_TIMESTAMP, 'simulation', true, 0)"), {"id": job_id})
            connection.execute(text("INSERT INTO results (job_id, summary, signals, sample_rate, engine_version, "
                                    "created_at) VALUES (:id, '{}', :s, 1.0, '0', CURRENT_TIMESTAMP)"),
                               {"id": job_id, "s": content})
    engine.dispose()
    upgrade(database_url)
    factory = session_factory(make_engine(database_url))
    with factory() as session:
        assert [blobs.signals_of(session, j * 32) for j in "abc"] == [b"same", b"same", b"other"]
        assert session.execute(text("SELECT count(*) FROM blobs")).scalar() == 2
    downgrade(database_url, "0006")
    engine = make_engine(database_url)
    with engine.connect() as connection:
        assert connection.execute(text("SELECT signals FROM results ORDER BY job_id")).scalars().all() == [
            b"same", b"same", b"other"]
    engine.dispose()


def test_jobs_added_together_reuse_stored_results_of_their_own_team_only(database, monkeypatch):
    from app.engine import ENGINE_VERSION
    from app.jobs import cache

    _, factory = database
    first, _ = queue.insert(factory, "simulation", SCENARIO, report=False, team="lab")
    queue.claim(factory, "w", 30)
    assert queue.complete(factory, first.id, "w", summary={}, signals=b"s", sample_rate=1.0,
                          engine_version=ENGINE_VERSION)
    other = load_scenario({"operation": {"mode": "prescribed"}, "simulation": {"duration": 0.01, "seed": 9}})
    monkeypatch.setattr(cache, "HASHES_PER_QUERY", 1)  # one scenario per query: the chunks are joined
    jobs = [queue.new("simulation", scenario, team=team, report=False)
            for scenario, team in ((SCENARIO, "lab"), (other, "lab"), (SCENARIO, "elsewhere"), (SCENARIO, "lab"))]
    with factory() as session, session.begin():
        queue.add_jobs(session, jobs)
    with factory() as session:
        stored = {job.id: session.get(Job, job.id) for job in jobs}
        assert [(stored[j.id].status, stored[j.id].cached_from) for j in jobs] == [
            ("succeeded", first.id), ("queued", None), ("queued", None), ("succeeded", first.id)]
        assert stored[jobs[0].id].input_hash == SCENARIO.content_hash()


def test_every_migration_up_and_down_keeps_the_stored_results(database_url):
    from sqlalchemy import text

    revisions = [f"{n:04d}" for n in range(3, 11)]
    upgrade(database_url, "0002")
    engine = make_engine(database_url)
    with engine.begin() as connection:
        connection.execute(text("INSERT INTO jobs (id, status, priority, scenario, scenario_hash, tags, attempts, "
                                "max_attempts, progress, cancel_requested, created_at) VALUES ('j', 'succeeded', 0, "
                                "'{}', 'h', '[]', 1, 3, 1.0, false, CURRENT_TIMESTAMP)"))
        connection.execute(text("INSERT INTO results (job_id, summary, signals, sample_rate, engine_version, "
                                "created_at) VALUES ('j', '{}', :s, 1.0, '0', CURRENT_TIMESTAMP)"), {"s": b"x"})
    engine.dispose()

    def results() -> int:
        engine = make_engine(database_url)
        with engine.connect() as connection:
            count = connection.execute(text("SELECT count(*) FROM results")).scalar()
        engine.dispose()
        return count

    # On SQLite a batch migration recreates ``jobs``; with foreign keys on while it did, the
    # cascade deleted every result (0003 did, before migrations ran with them off).
    for revision in revisions:
        upgrade(database_url, revision)
        assert results() == 1, f"up to {revision}"
    for revision in reversed(["0002"] + revisions[:-1]):
        downgrade(database_url, revision)
        assert results() == 1, f"down to {revision}"


def test_a_job_is_labelled_at_insert_and_stored_jobs_by_the_migration(database_url):
    """The filter columns: a simulation's catalog bearing and where its defects are.  Without a
    designation the bearing is the default, the paper's, unless its geometry is its own (0013)."""
    from sqlalchemy import text

    upgrade(database_url, "0009")
    engine = make_engine(database_url)
    stored = {"a" * 32: ({"defects": [{"location": "inner"}], "bearing": {"designation": "6205"}}, ("6205", "inner")),
              "b" * 32: ({"defects": [{"location": "outer"}, {"location": "ball"}], "bearing": {}}, ("paper", "mixed")),
              "c" * 32: ({"defects": [], "bearing": {"designation": None}}, ("paper", "none")),
              "d" * 32: ({"defects": [], "bearing": {"designation": None, "n_balls": 8}}, (None, "none")),
              "e" * 32: ({"defects": [], "bearing": {"designation": None, "n_balls": 9, "ball_diameter": 0.00794,
                                                     "pitch_diameter": 0.03932, "contact_angle_deg": 0.0}},
                         ("paper", "none"))}
    with engine.begin() as connection:
        for job_id, (args, _) in stored.items():
            connection.execute(text("INSERT INTO jobs (id, status, priority, args, input_hash, tags, attempts, "
                                    "max_attempts, progress, cancel_requested, created_at, kind, report, fair_rank) "
                                    "VALUES (:id, 'succeeded', 0, :args, 'h', '[]', 1, 3, 1.0, false, "
                                    "CURRENT_TIMESTAMP, 'simulation', true, 0)"), {"id": job_id, "args": json.dumps(args)})
    engine.dispose()
    upgrade(database_url)
    engine = make_engine(database_url)
    factory = session_factory(engine)
    with factory() as session:
        for job_id, (_, labels) in stored.items():
            job = session.get(Job, job_id)
            assert (job.bearing, job.defect) == labels, job_id
    both = load_scenario({"defects": [{"location": "outer"}, {"location": "outer", "angle_deg": 90}],
                          "bearing": {"designation": "6205"}, "simulation": {"duration": 0.01}})
    job, _ = queue.insert(factory, "simulation", both)
    assert (job.bearing, job.defect) == ("6205", "outer")
    for bearing, label in (({}, "paper"), ({"pitch_diameter": 0.04}, None), ({"designation": "paper", "n_balls": 8},
                                                                            "paper")):
        job, _ = queue.insert(factory, "simulation", load_scenario({"bearing": bearing, "simulation": {"duration": 0.01}}))
        assert job.bearing == label, bearing
    engine.dispose()
    downgrade(database_url, "0012")  # 0013 takes its labels off again; 0010's stay
    engine = make_engine(database_url)
    with engine.connect() as connection:
        labels = dict(connection.execute(text("SELECT id, bearing FROM jobs")).all())
    assert (labels["a" * 32], labels["b" * 32], labels["e" * 32]) == ("6205", None, None)
    engine.dispose()
