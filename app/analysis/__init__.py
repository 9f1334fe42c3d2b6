"""Signal analysis for bearing diagnosis: pure functions over arrays (SciPy style).

The public names below are resolved on first use (PEP 562): importing a light submodule such as
``app.analysis.constants`` does not import SciPy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.core.lazy import export_lazily

if TYPE_CHECKING:  # what the names are, for readers and type checkers
    from app.analysis.analyze import Analysis, AnalysisError, AnalysisOptions, analyze, analyze_result
    from app.analysis.envelope import amplitude_spectrum, bandpass, prewhiten, squared_envelope, squared_envelope_spectrum
    from app.analysis.faults import Diagnosis, FamilyResult, diagnose, evaluate_families, fault_families
    from app.analysis.kurtogram import Kurtogram, fast_kurtogram
    from app.analysis.metrics import SignalMetrics, signal_metrics
    from app.analysis.order import angle_resample, envelope_order_spectrum
    from app.engine.frequencies import BearingGeometry

_SOURCES = {
    "app.analysis.analyze": ("Analysis", "AnalysisError", "AnalysisOptions", "analyze", "analyze_result"),
    "app.engine.frequencies": ("BearingGeometry",),
    "app.analysis.envelope": ("amplitude_spectrum", "bandpass", "prewhiten", "squared_envelope",
                              "squared_envelope_spectrum"),
    "app.analysis.faults": ("Diagnosis", "FamilyResult", "diagnose", "evaluate_families", "fault_families"),
    "app.analysis.kurtogram": ("Kurtogram", "fast_kurtogram"),
    "app.analysis.metrics": ("SignalMetrics", "signal_metrics"),
    "app.analysis.order": ("angle_resample", "envelope_order_spectrum"),
}
export_lazily(__name__, _SOURCES)
