"""/v1/calibrations: a twin of a real rig fitted to an uploaded recording of a known condition."""

from __future__ import annotations

from functools import partial
from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from app.api.deps import CallerDep, FactoryDep, SettingsDep, admit, admit_upload, content_type, read_body
from app.api.problems import Problem, documented
from app.api.routes.analyses import UPLOAD_TYPES, inspected
from app.api.routes.jobs import artefact
from app.api.schemas import JobView
from app.jobs import queue
from app.jobs.calibration import CalibrationRequest
from app.jobs.measured import upload_limits
from app.twin.conditions import NO_FAULTY_RECORDING, CalibrationError, check_condition, check_length

router = APIRouter(prefix="/v1/calibrations", tags=["calibrations"], responses=documented(401, 503))


@router.post("", status_code=202, response_model=JobView,
             summary="Upload a recording of a known condition (the body) to fit a twin of its rig",
             openapi_extra={"requestBody": {"required": True, "content": {
                 "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
                 "application/x-matlab-data": {"schema": {"type": "string", "format": "binary"}},
                 "text/csv": {"schema": {"type": "string"}}}}},
             responses=documented(408, 413, 415, 422, 429))
async def submit_calibration(request: Request, response: Response, params: Annotated[CalibrationRequest, Query()],
                             factory: FactoryDep, caller: CallerDep, settings: SettingsDep) -> JobView:
    if content_type(request) not in UPLOAD_TYPES + ("",):
        raise Problem(415, f"the upload must be one of {', '.join(UPLOAD_TYPES)}, not {content_type(request)}")
    content = await read_body(request, settings.max_upload_bytes)
    try:
        defects = params.defects()
    except ValueError as exc:
        raise Problem.field("defect", f"neither a JSON defect nor none: {exc}") from None
    if not defects:  # one recording per calibration: it must be of a fault
        raise Problem.field("defect", NO_FAULTY_RECORDING)
    await run_in_threadpool(admit, factory, caller, settings, 1)
    await run_in_threadpool(admit_upload, factory, caller, settings, len(content))
    # What the worker would refuse is refused now, from the file's structure (nothing is parsed
    # here): a file it cannot read, a condition that does not validate, a recording too short.
    structure, channel = await run_in_threadpool(inspected, content, params, upload_limits(settings))
    fs = params.sample_rate or structure.rate
    try:
        check_condition({"designation": params.bearing}, defects, params.modes, speed_hz=params.speed_hz,
                        fs=fs, name=params.name or "upload")
        if fs and channel and structure.channels:
            check_length(structure.channels[channel], fs, params.speed_hz, params.name or "upload")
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
