"""Worker processes: claim a job, run it, store the outcome; a supervisor keeps N of them alive.

``bench worker --concurrency N`` runs the supervisor.  Each worker process takes jobs one at a time,
renews its lease from a heartbeat thread for as long as a job runs, stops when the job is cancelled,
and exits after ``max_jobs`` jobs to be replaced (so no per-process cache or leak grows without
bound).  On SIGTERM a worker stops its simulation between chunks and hands the job back.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import signal
import socket
import threading
import time
import traceback
import uuid

from app.core.config import Settings, get_settings
from app.jobs import queue

log = logging.getLogger("bench.worker")
HEARTBEAT_SECONDS = 1.0
IDLE_SLEEP = 0.05  # s between claims on an empty queue: the latency floor of a job


def worker_identity() -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:6]}"


def run_one(factory, job, worker_id: str, settings: Settings, stopping) -> str:
    """Run a claimed job to its end; returns the final status.

    A heartbeat thread renews the lease every HEARTBEAT_SECONDS for the whole job, analysis and
    report rendering included, and raises the stop flag when the job is cancelled or lost; the
    simulation's progress callback reads that flag between chunks.
    """
    from app.engine import SimulationCancelled
    from app.jobs.execute import run_scenario

    state = {"progress": 0.0, "stop": False}
    finished = threading.Event()

    def beat():
        while not finished.wait(HEARTBEAT_SECONDS):
            try:
                alive = queue.heartbeat(factory, job.id, worker_id, state["progress"], settings.lease_seconds)
            except Exception as exc:  # a database hiccup: try again at the next beat
                log.warning("heartbeat of job %s failed: %s", job.id, exc)
                continue
            if not alive:
                state["stop"] = True
                return

    heart = threading.Thread(target=beat, name=f"heartbeat-{job.id[:8]}", daemon=True)
    heart.start()

    def progress(fraction: float):
        state["progress"] = 0.9 * fraction  # the rest is analysis and report
        return False if (state["stop"] or stopping()) else None

    try:
        output = run_scenario(json.loads(job.scenario), progress)
    except SimulationCancelled:
        finished.set()
        if stopping():
            queue.release(factory, job.id, worker_id)
            return "queued"
        queue.mark_cancelled(factory, job.id, worker_id)
        return "cancelled"
    except Exception as exc:  # the job fails, the worker lives on
        finished.set()
        log.warning("job %s failed: %s", job.id, exc)
        queue.fail(factory, job.id, worker_id, f"{exc.__class__.__name__}: {exc}")
        log.debug("%s", traceback.format_exc())
        return "failed"
    finally:
        finished.set()
        heart.join()
    stored = queue.complete(factory, job.id, worker_id, summary=output.summary, signals=output.signals,
                            sample_rate=output.sample_rate, engine_version=output.engine_version,
                            artefacts=output.artefacts)
    return "succeeded" if stored else "lost"


def worker_main(database_url: str, max_jobs: int, worker_id: str | None = None) -> None:
    """One worker process: claim and run until ``max_jobs`` are done or SIGTERM."""
    from app.store.db import make_engine, session_factory

    settings = get_settings()
    factory = session_factory(make_engine(database_url))
    worker_id = worker_id or worker_identity()
    parent = os.getppid()
    stop = {"flag": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(flag=True))
    signal.signal(signal.SIGINT, lambda *_: stop.update(flag=True))

    def stopping() -> bool:
        # An orphan (the supervisor died) stops too, rather than run on unsupervised.
        return stop["flag"] or os.getppid() != parent

    done = 0
    while not stopping() and done < max_jobs:
        queue.rescue_expired(factory)
        job = queue.claim(factory, worker_id, settings.lease_seconds)
        if job is None:
            time.sleep(IDLE_SLEEP)
            continue
        status = run_one(factory, job, worker_id, settings, stopping)
        log.info("job %s %s", job.id, status)
        done += 1


def supervise(database_url: str, concurrency: int, max_jobs: int = 50) -> None:
    """Keep ``concurrency`` worker processes running until SIGTERM/SIGINT; replace any that exits."""
    context = multiprocessing.get_context("spawn")
    stopping = {"flag": False}

    def stop(*_):
        stopping["flag"] = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    parent = os.getppid()
    procs: list[multiprocessing.Process] = []
    while not stopping["flag"] and os.getppid() == parent:  # bench serve gone: stop too
        procs = [p for p in procs if p.is_alive()]
        while len(procs) < concurrency and not stopping["flag"]:
            p = context.Process(target=worker_main, args=(database_url, max_jobs), daemon=False)
            p.start()
            procs.append(p)
        time.sleep(0.2)
    for p in procs:
        if p.is_alive():
            p.terminate()  # SIGTERM: the worker hands its job back
    deadline = time.monotonic() + 60
    for p in procs:
        p.join(timeout=max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
