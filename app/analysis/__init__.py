"""Signal analysis for bearing diagnosis: pure functions over arrays (SciPy style)."""

from app.analysis.analyze import Analysis, AnalysisError, analyze, analyze_result
from app.analysis.envelope import amplitude_spectrum, bandpass, prewhiten, squared_envelope, squared_envelope_spectrum
from app.analysis.faults import Diagnosis, FamilyResult, diagnose, evaluate_families, fault_families
from app.analysis.kurtogram import Kurtogram, fast_kurtogram
from app.analysis.metrics import SignalMetrics, signal_metrics
from app.analysis.order import angle_resample, envelope_order_spectrum

__all__ = [
    "Analysis", "AnalysisError", "Diagnosis", "FamilyResult", "Kurtogram", "SignalMetrics",
    "amplitude_spectrum", "analyze", "analyze_result", "angle_resample", "bandpass", "diagnose",
    "envelope_order_spectrum", "evaluate_families", "fast_kurtogram", "fault_families", "prewhiten",
    "signal_metrics", "squared_envelope", "squared_envelope_spectrum",
]
