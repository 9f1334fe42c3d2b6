"""The scenario: the one input object of the CLI, the Python API and the REST API."""

from app.scenario.catalog import BEARING_CATALOG, CatalogBearing, lookup_bearing
from app.scenario.models import (
    BallDefect,
    Bearing,
    Body,
    Noise,
    Operation,
    RaceDefect,
    Scenario,
    SimulationSettings,
    Slip,
    load_scenario,
)
from app.scenario.rig import Controller, Drive, Loading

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
