"""What a worker does with one job: simulate, analyse, render; returns what to store."""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.jobs.queue import ArtefactData

# Channels the analysis prefers, in order (the housing accelerometer first).
ANALYSIS_CHANNELS = ("acc_sensor", "acc_pedestal_y", "acc_y", "acc_x")


@dataclass
class JobOutput:
    summary: dict
    signals: bytes
    sample_rate: float
    engine_version: str
    artefacts: list[ArtefactData]


def pack_signals(channels: dict[str, np.ndarray], scenario: dict, info: dict) -> bytes:
    """Compressed NPZ: float32 channels (time in float64), the scenario and provenance as JSON.

    Deflate level 1, not ``savez_compressed``'s 6: half the time (0.054 against 0.104 s for 2 s at
    20 kHz) for 1.4 % more bytes.
    """
    arrays = {name: (values if name == "time" else values.astype(np.float32)) for name, values in channels.items()}
    arrays.update(scenario=np.array(json.dumps(scenario)), metadata=np.array(json.dumps(info)))
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        for name, values in arrays.items():
            with archive.open(f"{name}.npy", "w") as entry:
                np.lib.format.write_array(entry, values, allow_pickle=False)
    return buffer.getvalue()


def run_scenario(scenario: dict, progress: Callable[[float], bool | None], report: bool = True) -> JobOutput:
    """Simulate (``progress`` may stop it), analyse the best vibration channel, and render the
    report and figures if ``report`` (they are most of a job's time: sweeps for datasets skip them).

    Raises the engine's errors (SimulationCancelled included) for the worker to record.
    """
    from app.analysis import AnalysisError, analyze_result
    from app.engine import simulate
    from app.engine.frequencies import fault_frequencies
    from app.reports import report_for_simulation

    result = simulate(scenario, progress=progress)
    b = result.scenario["bearing"]
    summary = {"provenance": result.info(),
               "characteristic_frequencies": fault_frequencies(
                   b["n_balls"], b["ball_diameter"], b["pitch_diameter"],
                   result.scenario["operation"]["speed_hz"], b["contact_angle_deg"]).as_dict()}
    artefacts = []
    channel = next((c for c in ANALYSIS_CHANNELS if c in result.channels), None)
    if channel is not None:
        try:
            analysis = analyze_result(result, channel)
        except AnalysisError as exc:
            summary["analysis_error"] = str(exc)
        else:
            summary["analysis"] = {"channel": channel, **analysis.summary()}
        if report and "analysis" in summary:
            artefacts = render_artefacts(report_for_simulation(result, channel, analysis=analysis))
    return JobOutput(summary=summary, signals=pack_signals(result.channels, result.scenario, result.info()),
                     sample_rate=result.sample_rate, engine_version=result.engine_version, artefacts=artefacts)


def render_artefacts(document) -> list[ArtefactData]:
    """The PDF report and the PNG figures of a ReportInput, as artefacts to store."""
    from app.reports import write_pdf, write_pngs

    with tempfile.TemporaryDirectory() as folder:
        pdf = Path(folder) / "report.pdf"
        write_pdf(document, pdf)
        artefacts = [ArtefactData("report.pdf", "application/pdf", pdf.read_bytes())]
        for png in write_pngs(document, Path(folder) / "figures"):
            artefacts.append(ArtefactData(f"{png.stem}.png", "image/png", png.read_bytes()))
    return artefacts


WARM_UP = {"operation": {"mode": "prescribed"}, "simulation": {"duration": 0.02, "sample_rate": 10000},
           "outputs": ["acc_x"]}


def warm_up() -> None:
    """Load the compiled kernels and the analysis code before a worker's first claim: the first
    job of a fresh process would otherwise pay about 1.4 s for them (measured, 2 s members)."""
    run_scenario(WARM_UP, lambda fraction: None, report=False)
