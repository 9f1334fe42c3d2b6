"""/metrics (Prometheus) and /v1/workers: what operators watch."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Response

from app.api.deps import Caller, get_caller, get_factory
from app.api.problems import documented
from app.api.schemas import WorkerView
from app.core.config import get_settings
from app.jobs import metrics, registry
from app.store.db import utcnow

router = APIRouter()
PROMETHEUS_TEXT = "text/plain; version=0.0.4; charset=utf-8"


@router.get("/metrics", tags=["operations"], summary="Queue, job and worker metrics (Prometheus text format)",
            responses={200: {"content": {PROMETHEUS_TEXT: {}}}, **documented(503)})
def get_metrics(factory=Depends(get_factory)) -> Response:
    return Response(metrics.collect(factory, get_settings().lease_seconds), media_type=PROMETHEUS_TEXT)


@router.get("/v1/workers", tags=["operations"], response_model=list[WorkerView], responses=documented(401, 503),
            summary="Worker processes on every host, most recently seen first")
def list_workers(factory=Depends(get_factory), caller: Caller = Depends(get_caller)) -> list[WorkerView]:
    lease, now = get_settings().lease_seconds, utcnow()
    return [WorkerView(id=w.id, host=w.host, pid=w.pid, state=registry.worker_state(w, now, lease), started_at=w.started_at,
                       last_seen_at=w.last_seen_at, stopped_at=w.stopped_at, jobs_done=w.jobs_done,
                       current_job_id=w.current_job_id) for w in registry.workers(factory)]
