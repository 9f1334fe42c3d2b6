"""/v1/calibrations: a twin of a real rig fitted to an uploaded recording of a known condition."""

from __future__ import annotations

from functools import partial
from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from app.analysis.analyze import AnalysisError
from app.analysis.readers import ChannelError
from app.api.deps import CallerDep, FactoryDep, SettingsDep, admit, content_type, read_body
from app.api.problems import Problem, documented
from app.api.routes.analyses import UPLOAD_TYPES
from app.api.routes.jobs import artefact
from app.api.schemas import JobView
from app.jobs import queue
from app.jobs.calibration import CalibrationRequest, read_recording
from app.twin.conditions import CalibrationError, check_recordings

router = APIRouter(prefix="/v1/calibrations", tags=["calibrations"], responses=documented(401, 503))


@router.post("", status_code=202, response_model=JobView,
             summary="Upload a recording of a known condition (the body) to fit a twin of its rig",
             openapi_extra={"requestBody": {"required": True, "content": {
                 "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
                 "application/x-matlab-data": {"schema": {"type": "string", "format": "binary"}},
                 "text/csv": {"schema": {"type": "string"}}}}},
             responses=documented(413, 415, 422, 429))
async def submit_calibration(request: Request, response: Response, params: Annotated[CalibrationRequest, Query()],
                             factory: FactoryDep, caller: CallerDep, settings: SettingsDep) -> JobView:
    if content_type(request) not in UPLOAD_TYPES + ("",):
        raise Problem(415, f"the upload must be one of {', '.join(UPLOAD_TYPES)}, not {content_type(request)}")
    content = await read_body(request, settings.max_upload_bytes)
    try:
        params.defects()
    except ValueError as exc:
        raise Problem.field("defect", f"neither a JSON defect nor none: {exc}") from None
    await run_in_threadpool(admit, factory, caller, settings, 1)
    try:
        # What the worker would refuse is refused now: a file it cannot read, a condition that does
        # not validate, a speed it cannot use, a recording too short.
        recording = await run_in_threadpool(read_recording, content, params, settings.max_upload_values)
        check_recordings([recording], {"designation": params.bearing}, params.modes)
    except ChannelError as exc:
        raise Problem.field("channel", str(exc)) from None
    except AnalysisError as exc:
        raise Problem.field("body", str(exc)) from None
    except CalibrationError as exc:
        raise Problem.field(exc.field or "body", str(exc)) from None
    job, _ = await run_in_threadpool(partial(queue.insert, factory, "calibration", params, content=content,
                                             owner_id=caller.id, team=caller.team,
                                             max_attempts=settings.max_attempts, report=params.report))
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return JobView.of(job)


@router.get("/{job_id}/twin.json", summary="The fitted twin: a scenario that bench simulate and POST /v1/jobs run",
            responses={200: {"content": {"application/json": {}}}, 304: {"description": "Not modified (ETag)"},
                       **documented(404, 409, 410)})
def get_twin(job_id: str, factory: FactoryDep, caller: CallerDep, if_none_match: str | None = Header(None)) -> Response:
    return artefact(factory, job_id, caller, "twin.json", if_none_match)
