"""The jobs of a sweep itself (not its members): filling a large one (``sweep_fill``) and
rendering its report once (``sweep_report``).  Their handlers are
:mod:`app.jobs.handlers.sweeps`."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

REPORT_NAME = "report.pdf"  # the artefact of a sweep_report job


class SweepJob(BaseModel):
    """The arguments of a sweep's own job: the sweep."""

    model_config = ConfigDict(extra="forbid")

    sweep_id: str = Field(pattern="^[0-9a-f]{32}$")


def request_json(request: SweepJob) -> str:
    return request.model_dump_json()
