"""``bench sweep``: run a sweep on this machine's cores, without a server, into the same dataset
format as ``GET /v1/sweeps/{id}/dataset``."""

from __future__ import annotations

import json
import multiprocessing
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from app.core.processes import single_threaded_children
from app.scenario.limits import ScenarioLimits
from app.sweeps.dataset import labels, write_dataset
from app.sweeps.models import SweepRequest, expand


def _simulate(scenario_json: str) -> dict[str, np.ndarray]:
    from app.engine import simulate

    result = simulate(json.loads(scenario_json))
    return {k: (v if k == "time" else v.astype(np.float32)) for k, v in result.channels.items()}


def run_sweep(request: SweepRequest, output: str | Path, fmt: str, *, processes: int | None = None,
              max_members: int, channels: list[str] | None = None,
              limits: ScenarioLimits = ScenarioLimits(),
              progress: Callable[[float], None] | None = None) -> int:
    """Simulate every member on ``processes`` cores (default: all) and write the dataset; returns
    the number of members.  Raises SweepInvalid before anything runs if a member is invalid."""
    from app.engine import ENGINE_VERSION

    members = expand(request, max_members, limits)
    first = members[0].scenario
    channels = channels or [c for c in first.outputs if all(c in m.scenario.outputs for m in members)]
    attrs = {"sample_rate": first.simulation.sample_rate, "engine_version": ENGINE_VERSION, "channels": channels,
             "members": len(members), "sweep": request.model_dump_json()}
    scenarios = [m.scenario.canonical_json() for m in members]
    processes = max(1, min(processes or os.cpu_count() or 1, len(members)))
    single_threaded_children()
    with multiprocessing.get_context("spawn").Pool(processes) as pool:
        # imap keeps the design order; each result is written as soon as it is its turn.
        results = pool.imap(_simulate, scenarios, chunksize=1)
        rows = ((labels(json.loads(s), f"local-{m.index}-{m.repetition}", m.index, m.repetition, m.values), data)
                for m, s, data in zip(members, scenarios, results))
        return write_dataset(output, fmt, rows, len(members), channels, attrs, progress)
