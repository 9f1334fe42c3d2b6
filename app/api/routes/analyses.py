"""/v1/analyses: a measured signal analysed and reported like a simulation."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from app.api.deps import Caller, Factory, get_caller, get_factory
from app.api.problems import Problem, documented
from app.api.schemas import JobView
from app.core.config import get_settings
from app.jobs import queue
from app.jobs.measured import AnalysisRequest, read_upload, stored_reference

router = APIRouter(prefix="/v1/analyses", tags=["analyses"], responses=documented(401, 503))


@router.post("", status_code=202, response_model=JobView,
             summary="Upload a measured signal (CSV, NPZ or WAV as the body) for the analysis and report of a simulation",
             openapi_extra={"requestBody": {"required": True, "content": {
                 "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
                 "text/csv": {"schema": {"type": "string"}}}}},
             responses=documented(413, 422))
async def submit_analysis(request: Request, response: Response, params: Annotated[AnalysisRequest, Query()],
                          factory: Factory = Depends(get_factory), caller: Caller = Depends(get_caller)) -> JobView:
    settings = get_settings()
    content = await request.body()
    if len(content) > settings.max_upload_bytes:
        raise Problem(413, f"the upload has {len(content)} bytes; the limit is {settings.max_upload_bytes}")
    from app.analysis import AnalysisError
    from app.scenario import lookup_bearing

    try:
        lookup_bearing(params.bearing)
    except KeyError as exc:
        raise Problem(422, exc.args[0], [{"field": "bearing", "message": exc.args[0]}]) from None
    if params.compare_with and await run_in_threadpool(stored_reference, factory, params.compare_with, False) is None:
        message = "not a succeeded simulation job with an analysed, unpruned result"
        raise Problem(422, f"compare_with: {message}", [{"field": "compare_with", "message": message}])
    try:
        await run_in_threadpool(read_upload, content, params)  # a malformed file is refused now, not later
    except AnalysisError as exc:
        raise Problem(422, f"body: {exc}", [{"field": "body", "message": str(exc)}]) from None
    job = await run_in_threadpool(queue.submit_analysis, factory, content, params, owner_id=caller.id,
                                  max_attempts=settings.max_attempts)
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return JobView.of(job)
