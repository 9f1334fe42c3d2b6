"""The bearing engine: a library first; the CLI and the service call it.

The public names below are resolved on first use (PEP 562): importing a light submodule such as
``app.engine.frequencies`` does not import numba, SciPy or the kernels.  Stale compiled kernels
are discarded when the first kernel module is imported (``jit_cache.discard_once``).
"""

from __future__ import annotations

import sys
import types
from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # what the names are, for readers and type checkers
    from app.engine.errors import SimulationCancelled, SimulationDiverged, SimulationError, UnsupportedScenario
    from app.engine.frequencies import FaultFrequencies, fault_frequencies
    from app.engine.simulate import SimulationResult, simulate
    from app.engine.version import ENGINE_VERSION

_SOURCES = {
    "app.engine.errors": ("SimulationCancelled", "SimulationDiverged", "SimulationError", "UnsupportedScenario"),
    "app.engine.frequencies": ("FaultFrequencies", "fault_frequencies"),
    "app.engine.simulate": ("SimulationResult", "simulate"),
    "app.engine.version": ("ENGINE_VERSION",),
}
_LAZY = {name: module for module, names in _SOURCES.items() for name in names}

__all__ = [
    "ENGINE_VERSION",
    "FaultFrequencies",
    "SimulationCancelled",
    "SimulationDiverged",
    "SimulationError",
    "SimulationResult",
    "UnsupportedScenario",
    "fault_frequencies",
    "simulate",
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
    """Importing the submodule ``app.engine.simulate`` binds it as the package's attribute
    ``simulate``; the package's ``simulate`` is the function, as it has always been."""

    def __setattr__(self, name: str, value) -> None:
        if isinstance(value, types.ModuleType) and _LAZY.get(name) == value.__name__:
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
