"""/metrics (Prometheus) and /v1/workers: what operators watch."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Header, Request, Response

from app.api.deps import FactoryDep, SettingsDep, get_caller
from app.api.problems import Problem, documented
from app.api.schemas import WorkerView
from app.jobs import metrics, registry
from app.store.db import utcnow

router = APIRouter()
PROMETHEUS_TEXT = "text/plain; version=0.0.4; charset=utf-8"


def _operator(request: Request, settings: SettingsDep, authorization: str | None = Header(None)) -> None:
    """Operators only: an admin key (or the local user), unless BENCH_METRICS_PUBLIC opens /metrics."""
    if request.url.path == "/metrics" and settings.metrics_public:
        return
    if not get_caller(request, authorization).admin:
        raise Problem(403, "an admin key is needed: this names hosts and counts every team's jobs")


@router.get("/metrics", tags=["operations"], summary="Queue, job and worker metrics (Prometheus text format)",
            responses={200: {"content": {PROMETHEUS_TEXT: {}}}, **documented(401, 403, 503)},
            dependencies=[Depends(_operator)])
def get_metrics(factory: FactoryDep, settings: SettingsDep) -> Response:
    return Response(metrics.collect(factory, settings.lease_seconds), media_type=PROMETHEUS_TEXT)


@router.get("/v1/workers", tags=["operations"], response_model=list[WorkerView], responses=documented(401, 403, 503),
            summary="Worker processes on every host, most recently seen first (admins)",
            dependencies=[Depends(_operator)])
def list_workers(factory: FactoryDep, settings: SettingsDep) -> list[WorkerView]:
    lease, now = settings.lease_seconds, utcnow()
    return [WorkerView(id=w.id, host=w.host, pid=w.pid, state=registry.worker_state(w, now, lease), started_at=w.started_at,
                       last_seen_at=w.last_seen_at, stopped_at=w.stopped_at, jobs_done=w.jobs_done,
                       current_job_id=w.current_job_id) for w in registry.workers(factory)]
