"""Errors a simulation can end with; each message says when and why."""


class SimulationError(RuntimeError):
    """Base class of the engine's errors."""


class UnsupportedScenario(SimulationError):
    """The scenario is valid but asks for something this engine version cannot simulate."""


class SimulationDiverged(SimulationError):
    """The integration produced a non-finite or runaway state."""

    def __init__(self, message: str, time: float):
        super().__init__(message)
        self.time = time


class SimulationCancelled(SimulationError):
    """The progress callback asked the simulation to stop."""
