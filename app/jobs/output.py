"""What a job hands back to the queue, and how a job is stopped: shared by every job kind."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ArtefactData:
    """A file stored with a result (the PDF report, a PNG figure)."""

    name: str
    media_type: str
    content: bytes


@dataclass
class JobOutput:
    """A finished job's result: the summary (JSON), the signals file (:mod:`app.signals`), its
    sample rate, the engine version that made it, and the artefacts."""

    summary: dict
    signals: bytes | None  # None: a kind without signals (a sweep's own jobs)
    sample_rate: float
    engine_version: str
    artefacts: list[ArtefactData]


class JobStopped(Exception):
    """Raised inside a job's handler at a checkpoint: the job was cancelled, ran over its time
    limit, or its worker is shutting down (the worker knows which)."""
