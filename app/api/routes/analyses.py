"""/v1/analyses: a measured signal analysed and reported like a simulation."""

from __future__ import annotations

from functools import partial
from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

# The readers (and the analysis they raise from) load with the API, not on the first upload: what
# they cost in memory is the server's from its start, not a jump on some request.
from app.analysis.analyze import AnalysisError
from app.analysis.readers import ChannelError
from app.api.deps import (
    Caller,
    CallerDep,
    Factory,
    FactoryDep,
    SettingsDep,
    admit,
    admit_upload,
    content_type,
    read_body,
)
from app.api.problems import Problem, documented
from app.api.schemas import JobView
from app.jobs import queue
from app.jobs.measured import AnalysisRequest, UploadRefusal, inspect_upload, stored_reference, upload_limits

# What a measured file may be sent as (or untyped); a browser's cross-site form (text/plain, form types)
# is refused.
UPLOAD_TYPES = ("application/octet-stream", "text/csv", "text/tab-separated-values", "audio/wav", "audio/x-wav",
                "audio/wave", "application/zip", "application/x-matlab-data", "application/x-hdf5")
router = APIRouter(prefix="/v1/analyses", tags=["analyses"], responses=documented(401, 503))


@router.post("", status_code=202, response_model=JobView,
             summary="Upload a measured signal (MAT, delimited text, NPZ or WAV as the body) for the analysis "
                     "and report of a simulation",
             openapi_extra={"requestBody": {"required": True, "content": {
                 "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
                 "application/x-matlab-data": {"schema": {"type": "string", "format": "binary"}},
                 "text/csv": {"schema": {"type": "string"}},
                 "text/tab-separated-values": {"schema": {"type": "string"}}}}},
             responses=documented(408, 413, 415, 422, 429))
async def submit_analysis(request: Request, response: Response, params: Annotated[AnalysisRequest, Query()],
                          factory: FactoryDep, caller: CallerDep, settings: SettingsDep) -> JobView:
    if content_type(request) not in UPLOAD_TYPES + ("",):  # untyped is taken as octet-stream
        raise Problem(415, f"the upload must be one of {', '.join(UPLOAD_TYPES)}, not {content_type(request)}")
    content = await read_body(request, settings.max_upload_bytes)
    try:
        params.bearing_entry()
    except KeyError as exc:
        raise Problem.field("bearing", exc.args[0], detail=exc.args[0]) from None
    await run_in_threadpool(admit, factory, caller, settings, 1)
    await run_in_threadpool(admit_upload, factory, caller, settings, len(content))
    if params.compare_with and not await run_in_threadpool(_visible_reference, factory, caller, params.compare_with):
        message = "not a succeeded simulation job with an analysed, unpruned result"
        raise Problem.field("compare_with", message)
    # What the worker would refuse is refused now, from the file's structure alone (its headers and
    # a scan: nothing is parsed here, whatever the upload holds): a damaged file, one over the
    # limits, an unknown channel, no sample rate or speed.  The worker parses it.
    await run_in_threadpool(inspected, content, params, upload_limits(settings))
    job, _ = await run_in_threadpool(partial(queue.insert, factory, "analysis", params, content=content,
                                             owner_id=caller.id, team=caller.team,
                                             max_attempts=settings.max_attempts, report=params.report))
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return JobView.of(job)


def inspected(content: bytes, params, limits, needs_speed: bool = True):
    """:func:`app.jobs.measured.inspect_upload`, its refusals as 422 problems naming the field."""
    try:
        return inspect_upload(content, params, limits, needs_speed)
    except ChannelError as exc:  # an unknown channel, or several signals and none named: the file's listed
        raise Problem.field("channel", str(exc)) from None
    except UploadRefusal as exc:
        raise Problem.field(exc.field, str(exc)) from None
    except AnalysisError as exc:
        raise Problem.field("body", str(exc)) from None


def _visible_reference(factory: Factory, caller: Caller, job_id: str) -> bool:
    """Whether ``job_id`` is a simulation the caller may see with an analysed, unpruned result."""
    try:
        job = queue.get(factory, job_id)
    except queue.NotFound:
        return False
    return caller.sees(job) and stored_reference(factory, job_id, with_signals=False) is not None
