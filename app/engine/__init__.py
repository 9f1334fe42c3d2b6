"""The bearing engine: a library first; the CLI and the service call it."""

from app.engine.errors import SimulationCancelled, SimulationDiverged, SimulationError, UnsupportedScenario
from app.engine.frequencies import FaultFrequencies, fault_frequencies
from app.engine.jit_cache import discard_stale_kernels, engine_cache_dir
from app.engine.simulate import ENGINE_VERSION, SimulationResult, simulate

# Before any kernel is called, hence loaded from the cache (jit_cache).
discard_stale_kernels(engine_cache_dir())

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
