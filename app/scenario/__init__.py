"""The scenario: the one input object of the CLI, the Python API and the REST API.

The public names below are resolved on first use (PEP 562): importing ``app.scenario.catalog``
(a bearing's geometry) does not build the pydantic models.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.core.lazy import export_lazily

if TYPE_CHECKING:  # what the names are, for readers and type checkers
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

_SOURCES = {
    "app.scenario.catalog": ("BEARING_CATALOG", "CatalogBearing", "lookup_bearing"),
    "app.scenario.models": ("BallDefect", "Bearing", "Body", "Noise", "Operation", "RaceDefect", "Scenario",
                            "SimulationSettings", "Slip", "load_scenario"),
    "app.scenario.rig": ("Controller", "Drive", "Loading"),
}
export_lazily(__name__, _SOURCES)
