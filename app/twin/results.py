"""What a calibration found: the twin, its fitted parameters, and each recording against it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.twin.compare import Comparison


@dataclass(frozen=True)
class Parameter:
    name: str
    value: float
    lower: float
    upper: float
    unit: str
    bounded: bool = True  # False: measured, not fitted within bounds (harmonics, noise level)

    def at_bound(self) -> bool:
        span = self.upper - self.lower
        return min(self.value - self.lower, self.upper - self.value) <= 1e-3 * span


FAMILY_OF = {"outer": "BPFO", "inner": "BPFI", "ball": "2xBSF"}


@dataclass(frozen=True)
class RecordFit:
    """One recording against the twin simulated for its condition: the spectra and levels
    (:class:`Comparison`) and the height of its fault family's first line over the squared
    envelope spectrum's local floor (dB; None for a healthy bearing)."""

    name: str
    defects: list[dict]
    comparison: Comparison
    line_db_recording: float | None
    line_db_twin: float | None
    twin: np.ndarray  # the twin's signal, m/s^2 (for the report)
    recording: np.ndarray
    fs: float
    speed_hz: float
    analyses: tuple | None = None  # (recording's, twin's) app.analysis.Analysis of a faulty recording

    def as_dict(self) -> dict:
        return {"id": self.name, "defects": self.defects, **self.comparison.as_dict(),
                "line_db_recording": self.line_db_recording, "line_db_twin": self.line_db_twin}


@dataclass
class Calibration:
    """The fitted twin (an ordinary scenario, without defects), each fitted parameter with its
    bounds, and each recording against the twin simulated for its condition."""

    scenario: dict
    parameters: list[Parameter]
    records: list[RecordFit]

    def summary(self) -> dict:
        """What ``bench calibrate --json`` prints and the calibration job stores."""
        return {"scenario": self.scenario,
                "parameters": [{"name": p.name, "value": p.value, "lower": p.lower,
                                "upper": None if math.isinf(p.upper) else p.upper, "unit": p.unit,
                                "at_bound": p.bounded and p.at_bound()} for p in self.parameters],
                "records": [r.as_dict() for r in self.records],
                "median": self.medians()}

    def medians(self) -> dict:
        c = [r.comparison for r in self.records]
        if not c:
            return {}
        return {"profile_rms_db": float(np.median([x.profile_rms_db for x in c])),
                "rms_ratio": float(np.median([x.rms_ratio for x in c])),
                "kurtosis_ratio": float(np.median([x.kurtosis_ratio for x in c]))}

    def table(self) -> str:
        """The fitted parameters with their bounds, and each recording against the twin."""
        lines = ["fitted parameter                          value        bounds"]
        for p in self.parameters:
            bounds = f"[{p.lower:g}, {p.upper:g}]" if p.bounded else ""
            flag = "  at its bound" if p.bounded and p.at_bound() else ""
            lines.append(f"  {p.name:38s} {p.value:11.4g} {p.unit:6s} {bounds}{flag}")
        if not self.records:
            return "\n".join(lines + ["", "(the twin was not simulated for the recordings: no comparison)"])
        lines.append("")
        lines.append("recording      band profile   RMS (m/s^2)          kurtosis         fault line (dB)")
        lines.append("               RMS/worst dB   record  twin  ratio  record twin ratio  record  twin")
        for r in self.records:
            c = r.comparison
            line = ("   -      -" if r.line_db_recording is None else
                    f"{r.line_db_recording:6.1f} {r.line_db_twin:5.1f}")
            lines.append(f"  {r.name:12s} {c.profile_rms_db:5.1f}/{c.profile_worst_db:5.1f}   {c.rms_recording:6.2f} "
                         f"{c.rms_twin:6.2f} {c.rms_ratio:5.2f}  {c.kurtosis_recording:5.2f} {c.kurtosis_twin:5.2f} "
                         f"{c.kurtosis_ratio:4.2f}  {line}")
        m = self.medians()
        lines.append(f"  {'median':12s} {m['profile_rms_db']:5.1f}{'':23s}{m['rms_ratio']:5.2f}{'':13s}"
                     f"{m['kurtosis_ratio']:4.2f}")
        return "\n".join(lines)
