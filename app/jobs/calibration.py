"""Twin calibrations (``POST /v1/calibrations``): the upload's parameters and its reading into a
recording of a known condition.  The job that fits it is :mod:`app.jobs.handlers.calibration`."""

from __future__ import annotations

import json
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from app.analysis.structure import ReadLimits
from app.analysis.units import spelled_unit
from app.jobs.measured import FORMATS, read_upload
from app.scenario.transmission import MAX_MODES
from app.twin.conditions import parse_defects


class CalibrationRequest(BaseModel):
    """The parameters of a calibration (the query of ``POST /v1/calibrations``): one recording
    of a known condition, uploaded as the body."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    format: str = Field(pattern=f"^({'|'.join(FORMATS)})$", description="the upload's format, as for an analysis")
    bearing: str = Field(min_length=1, max_length=50, description="catalog designation, e.g. 6205")
    defect: str = Field(max_length=2000, description="the recording's condition: a scenario defect as JSON (an "
                        "object, or a list of them), or none for a healthy bearing")
    speed_hz: float | None = Field(None, gt=0, le=1000, description="shaft speed, Hz (default: the file's)")
    sample_rate: float | None = Field(None, gt=0, le=1e6, description="Hz (default: the file's)")
    channel: str | None = Field(None, max_length=100, description="column or MAT variable, as for an analysis")
    unit: Literal["g", "m/s^2"] = Field("m/s^2", description="the recording's unit (m/s2 is taken as m/s^2)")
    modes: int = Field(6, ge=1, le=MAX_MODES, description="path modes to fit")
    name: str = Field("", max_length=200)
    report: bool = True

    _spelling = field_validator("unit", mode="before")(spelled_unit)

    def defects(self) -> list[dict]:
        """The condition as scenario defects (ValueError: neither JSON nor none)."""
        return parse_defects(self.defect)


def request_json(request: CalibrationRequest) -> str:
    return json.dumps(request.model_dump(), sort_keys=True, separators=(",", ":"))


def read_recording(content: bytes, request: CalibrationRequest, limits: ReadLimits | None):
    """The upload as a :class:`app.twin.conditions.Recording` (raises AnalysisError, ChannelError
    for a file that cannot be read, CalibrationError for a condition or speed that cannot be
    used)."""
    from app.twin.manifest import recording_of

    return recording_of(read_upload(content, request, limits), speed_hz=request.speed_hz, unit=request.unit,
                        defects=request.defects(), name=request.name or "upload")
