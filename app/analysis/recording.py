"""A recorded signal analysed, the one use case of ``bench analyze`` and the analysis job: the
shaft speed from the caller, else from the file (an omega column, a stored speed or rpm), then
:func:`app.analysis.analyze`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from app.analysis.analyze import DEFAULT_OPTIONS, Analysis, AnalysisError, AnalysisOptions, analyze
from app.analysis.readers import Signal
from app.engine.frequencies import BearingGeometry


class MissingSpeed(AnalysisError):
    """Neither the caller nor the file gives the shaft speed."""

    def __init__(self, message: str = "the shaft speed is needed: give it, or a file that holds it (an omega "
                                      "column, a speed or rpm scalar such as CWRU's X<nnn>RPM)"):
        super().__init__(message)


def shaft_speed(signal: Signal, speed_hz: float | None = None) -> tuple[float | None, np.ndarray | None, str | None]:
    """(speed_hz, omega, source): the given speed, else the file's omega column (rad/s per sample),
    else the speed the file stores; ``source`` names where it came from (None: given).

    Raises
    ------
    MissingSpeed
        Where there is none.
    """
    if speed_hz is not None:
        return speed_hz, None, None
    if signal.omega is not None:
        return None, signal.omega, "the omega column"
    if signal.speed_hz is not None:
        return signal.speed_hz, None, f"the file's {signal.speed_source}"
    raise MissingSpeed()


@dataclass(frozen=True)
class RecordingAnalysis:
    """The analysis of a recording, with where its speed came from (None: given) and the speed
    per sample where the file had one (rad/s)."""

    analysis: Analysis
    speed_source: str | None
    omega: np.ndarray | None


def analyse_recording(signal: Signal, bearing: BearingGeometry, *, speed_hz: float | None = None,
                      options: AnalysisOptions = DEFAULT_OPTIONS,
                      checkpoint: Callable[[], None] | None = None) -> RecordingAnalysis:
    """:func:`~app.analysis.analyze` of ``signal`` (as :func:`~app.analysis.readers.read_signal`
    reads it) at the speed :func:`shaft_speed` finds.  Raises AnalysisError (MissingSpeed)."""
    speed, omega, source = shaft_speed(signal, speed_hz)
    analysis = analyze(signal.x, signal.fs, bearing, speed_hz=speed, omega=omega, options=options,
                       checkpoint=checkpoint)
    return RecordingAnalysis(analysis, source, omega)
