"""Measured signals (``POST /v1/analyses``): the upload's parameters, reading and analysing the
upload, and the stored simulation a report may compare it with.  The job that runs it is
:mod:`app.jobs.handlers.analysis`."""

from __future__ import annotations

import json
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from app.analysis.analyze import AnalysisError
from app.analysis.structure import ReadLimits, Structure
from app.analysis.units import DEFAULT_UNIT, Unit, spelled_unit

FORMATS = ("csv", "tsv", "txt", "dat", "npz", "wav", "mat")
GEOMETRY = ("n_balls", "ball_diameter", "pitch_diameter", "contact_angle_deg")


class AnalysisRequest(BaseModel):
    """The parameters of a measured-signal analysis (the query of ``POST /v1/analyses``)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    format: str = Field(pattern=f"^({'|'.join(FORMATS)})$",
                        description="the upload's format: delimited text (csv, tsv, txt, dat: comma, semicolon, "
                                    "tab or whitespace), npz, wav, or mat (MATLAB v5 or v7.3)")
    bearing: str | None = Field(None, min_length=1, max_length=50,
                                description="catalog designation, e.g. 6205; or give the bearing's geometry "
                                            "(n_balls, ball_diameter, pitch_diameter, contact_angle_deg) instead")
    n_balls: int | None = Field(None, ge=3, le=64, description="the bearing by its geometry: number of balls")
    ball_diameter: float | None = Field(None, gt=0, le=10, description="ball diameter, m (with n_balls)")
    pitch_diameter: float | None = Field(None, gt=0, le=10, description="pitch diameter, m (with n_balls)")
    contact_angle_deg: float | None = Field(None, ge=0, lt=90, description="contact angle, degrees (with "
                                            "n_balls; default 0)")
    speed_hz: float | None = Field(None, gt=0, description="shaft speed, Hz (default: the file's omega column, "
                                   "or the speed it stores, e.g. CWRU's X<nnn>RPM or a struct's rate)")
    sample_rate: float | None = Field(None, gt=0, description="Hz (default: the file's time column, WAV rate or "
                                      "MAT scalar sr/fs)")
    channel: str | None = Field(None, max_length=100, description="column name or 0-based index; a MAT "
                                "variable (X130_DE_time, or DE, FE, BA; a struct field such as bearing.gs)")
    band_low: float | None = Field(None, gt=0, description="demodulation band, Hz (with band_high)")
    band_high: float | None = Field(None, gt=0)
    full_band: bool = False
    prewhiten: bool | Literal["auto"] = Field("auto", description="cepstral pre-whitening: true, false, or auto "
                                              "(the same as true)")
    unit: Unit = Field(DEFAULT_UNIT, description="the signal's unit, stated in the "
                                                     "result and the report (m/s2 is taken as m/s^2)")
    name: str = Field("", max_length=200)
    report: bool = True
    compare_with: str | None = Field(None, pattern="^[0-9a-f]{32}$", description="a succeeded simulation job "
                                     "whose SES the report draws beside this one, in shaft orders")

    _spelling = field_validator("unit", mode="before")(spelled_unit)

    @model_validator(mode="after")
    def _one_bearing(self) -> AnalysisRequest:
        from app.scenario.catalog import GeometryError, custom_bearing
        from app.scenario.models import invalid

        given = [name for name in GEOMETRY if getattr(self, name) is not None]
        if self.bearing is not None and given:
            raise invalid("AnalysisRequest", [(("bearing",), self.bearing,
                                               f"give bearing or the geometry ({', '.join(given)}), not both")])
        if self.bearing is not None:
            return self
        if not given:
            raise invalid("AnalysisRequest", [(("bearing",), None, "the bearing is needed: bearing (a catalog "
                                               "designation) or its geometry n_balls, ball_diameter and "
                                               "pitch_diameter (m), with contact_angle_deg (default 0)")])
        missing = [name for name in GEOMETRY[:3] if getattr(self, name) is None]
        if missing:
            raise invalid("AnalysisRequest", [((name,), None, f"needed for a bearing by its geometry (with "
                                               f"{', '.join(given)})") for name in missing])
        try:
            custom_bearing(self.n_balls, self.ball_diameter, self.pitch_diameter,  # type: ignore[arg-type]
                           self.contact_angle_deg or 0.0)  # (checked for None just above)
        except GeometryError as exc:
            raise invalid("AnalysisRequest", [((exc.field,), getattr(self, exc.field), str(exc))]) from None
        return self

    def bearing_entry(self):
        """The catalog entry of ``bearing``, or the bearing of the geometry (KeyError: an unknown designation)."""
        from app.scenario.catalog import custom_bearing, lookup_bearing

        if self.bearing is not None:
            return lookup_bearing(self.bearing)
        return custom_bearing(self.n_balls, self.ball_diameter, self.pitch_diameter, self.contact_angle_deg or 0.0)


class UploadRefusal(AnalysisError):
    """An upload its structure shows cannot be used with its parameters; ``field`` names the
    parameter (sample_rate, speed_hz) or the body."""

    def __init__(self, message: str, field: str = "body"):
        super().__init__(message)
        self.field = field


def upload_limits(settings) -> ReadLimits:
    """What an upload may declare, from the service's settings (BENCH_MAX_UPLOAD_*)."""
    return ReadLimits(values=settings.max_upload_values, entries=settings.max_upload_entries,
                      columns=settings.max_upload_columns, line_bytes=settings.max_upload_line_bytes)


@contextmanager
def _upload_file(content: bytes, request) -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"upload.{request.format}"
        path.write_bytes(content)
        yield path


def inspect_upload(content: bytes, request, limits: ReadLimits,
                   needs_speed: bool = True) -> tuple[Structure, str | None]:
    """The structure of an upload and the channel to be read (None: known once parsed).

    Refused where the structure shows the job would fail: over ``limits`` or damaged
    (AnalysisError), no such channel (ChannelError), no sample rate or (``needs_speed``) no speed
    where the request gives none (UploadRefusal naming the parameter).  Reads headers and scans,
    parses nothing: what the API does before it queues an upload (the worker parses it)."""
    from app.analysis.readers import select_channel
    from app.analysis.structure import inspect

    with _upload_file(content, request) as path:
        structure = inspect(path, limits)
        channel = select_channel(structure, request.channel, "the upload")
    if request.sample_rate is None and structure.has_rate is False:
        where = {"text": "a time column", "npz": "a time array or metadata sample_rate",
                 "wav": "a rate in its header", "mat": "a scalar sr, fs or sample_rate"}[structure.kind]
        raise UploadRefusal(f"the upload stores no sample rate ({where}): give sample_rate", "sample_rate")
    if needs_speed and request.speed_hz is None and structure.has_speed is False:
        raise UploadRefusal("the shaft speed is needed: give speed_hz, or upload a file that holds it (an omega "
                            "column, a speed or rpm scalar such as CWRU's X<nnn>RPM)", "speed_hz")
    return structure, channel


def read_upload(content: bytes, request, limits: ReadLimits | None):
    """The uploaded signal of a request with ``format``, ``channel`` and ``sample_rate`` (an
    analysis' or a calibration's); raises AnalysisError for a file that cannot be read, or that
    declares more than ``limits``."""
    from app.analysis.readers import read_signal

    with _upload_file(content, request) as path:
        return read_signal(path, request.channel, request.sample_rate, limits=limits)


def analyse_upload(content: bytes, request: AnalysisRequest, limits: ReadLimits | None, checkpoint=None):
    """(signal, analysis, bearing entry, where the speed came from or None); raises AnalysisError
    (bad file, too short, no speed) or KeyError (bearing).  ``checkpoint`` as for
    :func:`app.analysis.analyze`."""
    from app.analysis import AnalysisOptions
    from app.analysis.analyze import Band
    from app.analysis.recording import analyse_recording

    entry = request.bearing_entry()
    signal = read_upload(content, request, limits)
    band: Band = None if request.full_band else ((request.band_low, request.band_high)
                                                if request.band_low and request.band_high else "kurtogram")
    recording = analyse_recording(signal, entry.geometry, speed_hz=request.speed_hz,
                                  options=AnalysisOptions(band=band, prewhitening=request.prewhiten),
                                  checkpoint=checkpoint)
    return signal, recording.analysis, entry, recording.speed_source


def request_json(request: AnalysisRequest) -> str:
    return json.dumps(request.model_dump(), sort_keys=True, separators=(",", ":"))


def stored_reference(factory, job_id: str, with_signals: bool = True):
    """(signals, summary, label) of a succeeded simulation job with an analysed, unpruned result, or
    None.  ``with_signals=False`` only checks (the API does, before queueing): signals None."""
    from sqlalchemy import select

    from app.store import blobs
    from app.store.models import Job, Result

    columns = [Job.kind, Job.args, Result.summary, Result.pruned_at]
    with factory() as session:  # a result exists only for a succeeded job
        row = session.execute(select(*columns).join(Result, Result.job_id == Job.id).where(Job.id == job_id)).first()
        if row is None or row.kind != "simulation" or row.pruned_at is not None:
            return None
        stored = blobs.signals_of(session, job_id) if with_signals else None
    summary = json.loads(row.summary)
    if "analysis" not in summary:
        return None
    name = json.loads(row.args).get("name") or "simulation"
    return stored, summary, f"simulated: {name} (job {job_id[:8]})"
