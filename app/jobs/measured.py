"""Measured signals (``POST /v1/analyses``): the upload's parameters, reading and analysing the
upload, and the stored simulation a report may compare it with.  The job that runs it is
:mod:`app.jobs.handlers.analysis`."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from app.analysis.constants import DEFAULT_NOISE_FLOOR

FORMATS = ("csv", "npz", "wav")


class AnalysisRequest(BaseModel):
    """The parameters of a measured-signal analysis (the query of ``POST /v1/analyses``)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    format: str = Field(pattern="^(csv|npz|wav)$", description="the upload's format")
    bearing: str = Field(min_length=1, max_length=50, description="catalog designation, e.g. 6205")
    speed_hz: float | None = Field(None, gt=0, description="shaft speed, Hz (default: the file's omega column)")
    sample_rate: float | None = Field(None, gt=0, description="Hz (default: the file's time column or WAV rate)")
    channel: str | None = Field(None, max_length=100, description="column name or index")
    band_low: float | None = Field(None, gt=0, description="demodulation band, Hz (with band_high)")
    band_high: float | None = Field(None, gt=0)
    full_band: bool = False
    prewhiten: bool | Literal["auto"] = Field("auto", description="cepstral pre-whitening: true, false, or auto "
                                              "(when discrete components dominate the spectrum)")
    noise_floor: float = Field(DEFAULT_NOISE_FLOOR, ge=0, description="sensor noise RMS in the signal's unit")
    unit: str = Field("m/s^2", max_length=20)
    name: str = Field("", max_length=200)
    report: bool = True
    compare_with: str | None = Field(None, pattern="^[0-9a-f]{32}$", description="a succeeded simulation job "
                                     "whose SES the report draws beside this one, in shaft orders")


def read_upload(content: bytes, request: AnalysisRequest, max_values: int | None):
    """The uploaded signal (raises AnalysisError for a file that cannot be read, or that holds
    more than ``max_values`` values)."""
    from app.analysis.readers import read_signal

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"upload.{request.format}"
        path.write_bytes(content)
        return read_signal(path, request.channel, request.sample_rate, max_values)


def analyse_upload(content: bytes, request: AnalysisRequest, max_values: int | None, checkpoint=None):
    """(signal, analysis, bearing entry); raises AnalysisError (bad file, too short) or KeyError
    (bearing).  ``checkpoint`` as for :func:`app.analysis.analyze`."""
    from app.analysis import analyze
    from app.scenario import lookup_bearing

    entry = lookup_bearing(request.bearing)
    signal = read_upload(content, request, max_values)
    band = None if request.full_band else ((request.band_low, request.band_high)
                                          if request.band_low and request.band_high else "kurtogram")
    omega = signal.omega if request.speed_hz is None else None
    analysis = analyze(signal.x, signal.fs, n_balls=entry.n_balls, ball_diameter=entry.ball_diameter,
                       pitch_diameter=entry.pitch_diameter, contact_angle_deg=entry.contact_angle_deg,
                       speed_hz=request.speed_hz, omega=omega, band=band, prewhitening=request.prewhiten,
                       noise_floor=request.noise_floor, checkpoint=checkpoint)
    return signal, analysis, entry


def request_json(request: AnalysisRequest) -> str:
    return json.dumps(request.model_dump(), sort_keys=True, separators=(",", ":"))


def stored_reference(factory, job_id: str, with_signals: bool = True):
    """(signals, summary, label) of a succeeded simulation job with an analysed, unpruned result, or
    None.  ``with_signals=False`` only checks (the API does, before queueing): signals None."""
    from sqlalchemy import select

    from app.store import blobs
    from app.store.models import Job, Result

    columns = [Job.kind, Job.scenario, Result.summary, Result.pruned_at]
    with factory() as session:  # a result exists only for a succeeded job
        row = session.execute(select(*columns).join(Result, Result.job_id == Job.id).where(Job.id == job_id)).first()
        if row is None or row.kind != "simulation" or row.pruned_at is not None:
            return None
        stored = blobs.signals_of(session, job_id) if with_signals else None
    summary = json.loads(row.summary)
    if "analysis" not in summary:
        return None
    name = json.loads(row.scenario).get("name") or "simulation"
    return stored, summary, f"simulated: {name} (job {job_id[:8]})"
