"""The bearing engine: a library first; the CLI and the service call it.

The public names below are resolved on first use (PEP 562): importing a light submodule such as
``app.engine.frequencies`` does not import numba, SciPy or the kernels.  Stale compiled kernels
are discarded when the first kernel module is imported (``jit_cache.discard_once``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.core.lazy import export_lazily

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
export_lazily(__name__, _SOURCES)
