"""The scenario: the one input object of the CLI, the Python API and the REST API.

The public names below are resolved on first use (PEP 562): importing ``app.scenario.catalog``
(a bearing's geometry) does not build the pydantic models.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # what the names are, for readers and type checkers
    from app.scenario.catalog import BEARING_CATALOG, CatalogBearing, lookup_bearing
    from app.scenario.models import (BallDefect, Bearing, Body, Noise, Operation, RaceDefect, Scenario,
                                     SimulationSettings, Slip, load_scenario)
    from app.scenario.rig import Controller, Drive, Loading

_SOURCES = {
    "app.scenario.catalog": ("BEARING_CATALOG", "CatalogBearing", "lookup_bearing"),
    "app.scenario.models": ("BallDefect", "Bearing", "Body", "Noise", "Operation", "RaceDefect", "Scenario",
                            "SimulationSettings", "Slip", "load_scenario"),
    "app.scenario.rig": ("Controller", "Drive", "Loading"),
}
_LAZY = {name: module for module, names in _SOURCES.items() for name in names}

__all__ = [
    "BEARING_CATALOG",
    "BallDefect",
    "Controller",
    "Drive",
    "Loading",
    "Bearing",
    "Body",
    "CatalogBearing",
    "Noise",
    "Operation",
    "RaceDefect",
    "Scenario",
    "SimulationSettings",
    "Slip",
    "load_scenario",
    "lookup_bearing",
]


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
