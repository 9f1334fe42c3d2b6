"""Signal analysis for bearing diagnosis: pure functions over arrays (SciPy style).

The public names below are resolved on first use (PEP 562): importing a light submodule such as
``app.analysis.constants`` does not import SciPy.
"""

from __future__ import annotations

import sys
import types
from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # what the names are, for readers and type checkers
    from app.analysis.analyze import Analysis, AnalysisError, analyze, analyze_result
    from app.analysis.envelope import (amplitude_spectrum, bandpass, prewhiten, squared_envelope,
                                       squared_envelope_spectrum)
    from app.analysis.faults import Diagnosis, FamilyResult, diagnose, evaluate_families, fault_families
    from app.analysis.kurtogram import Kurtogram, fast_kurtogram
    from app.analysis.metrics import SignalMetrics, signal_metrics
    from app.analysis.order import angle_resample, envelope_order_spectrum

_SOURCES = {
    "app.analysis.analyze": ("Analysis", "AnalysisError", "analyze", "analyze_result"),
    "app.analysis.envelope": ("amplitude_spectrum", "bandpass", "prewhiten", "squared_envelope",
                              "squared_envelope_spectrum"),
    "app.analysis.faults": ("Diagnosis", "FamilyResult", "diagnose", "evaluate_families", "fault_families"),
    "app.analysis.kurtogram": ("Kurtogram", "fast_kurtogram"),
    "app.analysis.metrics": ("SignalMetrics", "signal_metrics"),
    "app.analysis.order": ("angle_resample", "envelope_order_spectrum"),
}
_LAZY = {name: module for module, names in _SOURCES.items() for name in names}

__all__ = [
    "Analysis", "AnalysisError", "Diagnosis", "FamilyResult", "Kurtogram", "SignalMetrics",
    "amplitude_spectrum", "analyze", "analyze_result", "angle_resample", "bandpass", "diagnose",
    "envelope_order_spectrum", "evaluate_families", "fast_kurtogram", "fault_families", "prewhiten",
    "signal_metrics", "squared_envelope", "squared_envelope_spectrum",
]


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """Importing the submodule ``app.analysis.analyze`` binds it as the package's attribute
    ``analyze``; the package's ``analyze`` is the function, as it has always been."""

    def __setattr__(self, name: str, value) -> None:
        if isinstance(value, types.ModuleType) and _LAZY.get(name) == value.__name__:
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
