"""What a calibration is given, checked before any work (no engine import: the API uses it).

The twin's scenario for one condition (:func:`twin_scenario`) is the rig (the catalog bearing,
the fitted shaft damping and measurement chain) plus a recording's defects and speed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from app.scenario import load_scenario
from app.scenario.models import Bearing
from app.scenario.transmission import MAX_MODES

LOAD_N = -2000.0  # radial load of the twin, N: the path's gains carry the rest of the amplitude
SHAFT_DAMPING_RATIOS = (0.044, 0.1, 0.2, 0.35, 0.5, 0.7)  # 0.044: the paper's shaft
N_MODES = 6  # path modes: a steep-sided resonance band takes several
SOURCE_SECONDS = 1.0  # simulated per faulty recording and shaft damping, for the fit


class CalibrationError(ValueError):
    """The recordings cannot be fitted as given (too short, no faulty one, a defect that does not
    validate...); ``field`` names the input at fault where there is one (the API's problem field)."""

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class Recording:
    """One recording of a known condition: ``x`` in m/s^2 at ``fs``, the shaft at ``speed_hz``,
    ``defects`` as a scenario's (``[]``: a healthy bearing)."""

    x: np.ndarray
    fs: float
    speed_hz: float
    defects: list[dict] = field(default_factory=list)
    name: str = ""


MIN_SECONDS = 0.5
NO_FAULTY_RECORDING = ("no recording of a faulty bearing: the path from the bearing to the sensor is fitted to "
                       "impacts (give --defect, or a manifest with faulty records)")


def parse_defects(text: str) -> list[dict]:
    """A condition as text: a scenario defect as JSON (an object, or a list of them), or
    ``none`` for a healthy bearing.  ValueError otherwise."""
    if text.strip().lower() == "none":
        return []
    value = json.loads(text)  # a JSONDecodeError is a ValueError
    value = value if isinstance(value, list) else [value]
    if not all(isinstance(d, dict) for d in value):
        raise ValueError('a defect is a JSON object, e.g. {"location": "outer", "width": 0.000178}')
    return value


def check_recordings(recordings: Sequence[Recording], bearing: dict, n_modes: int = N_MODES) -> None:
    """Raise :class:`CalibrationError` for recordings that cannot be fitted, before any work."""
    if not recordings:
        raise CalibrationError("no recording given")
    for r in recordings:
        check_condition(bearing, r.defects, n_modes, speed_hz=r.speed_hz, fs=r.fs, name=r.name)
        check_length(r.x.size, r.fs, r.speed_hz, r.name)
        if not np.all(np.isfinite(r.x)) or np.ptp(r.x) == 0:
            raise CalibrationError(f"recording {r.name or '?'} is constant or not finite", "body")
    if not any(r.defects for r in recordings):
        raise CalibrationError(NO_FAULTY_RECORDING, "defect")


def check_condition(bearing: dict, defects: Sequence[dict], n_modes: int = N_MODES, *, speed_hz: float | None = None,
                    fs: float | None = None, name: str = "") -> None:
    """Raise :class:`CalibrationError` for a condition the twin's scenario does not take (the
    defects as scenario defects, with the recording's speed and rate where they are known)."""
    from pydantic import ValidationError

    from app.scenario.errors import one_line

    if not 1 <= n_modes <= MAX_MODES:
        raise CalibrationError(f"modes {n_modes}: from 1 to {MAX_MODES} path modes are fitted", "modes")
    try:  # unknown yet (the API, before the file is parsed): a speed and rate any bearing runs at
        load_scenario(twin_scenario(bearing, SHAFT_DAMPING_RATIOS[0], None, speed_hz=speed_hz or 25.0,
                                    fs=fs or 12000.0, duration=SOURCE_SECONDS, defects=defects))
    except ValidationError as exc:
        raise CalibrationError(f"recording {name or '?'}: {one_line(exc)}", "defect") from None


def check_length(samples: int, fs: float, speed_hz: float | None, name: str = "") -> None:
    """Raise :class:`CalibrationError` for a recording too short to fit: under MIN_SECONDS, or
    (where the speed is known) under ten shaft revolutions."""
    seconds = samples / fs
    if seconds < MIN_SECONDS or (speed_hz is not None and seconds * speed_hz < 10):
        raise CalibrationError(f"recording {name or '?'} holds {seconds:.3g} s: at least {MIN_SECONDS} s and "
                               "ten shaft revolutions are needed", "body")


def _shaft(bearing: dict, ratio: float) -> dict:
    base = Bearing.model_validate(bearing).shaft
    return {"mass": base.mass, "stiffness": base.stiffness,
            "damping": round(ratio * 2 * math.sqrt(base.stiffness * base.mass), 3)}


def twin_scenario(bearing: dict, shaft_ratio: float, transmission: dict | None, *, speed_hz: float, fs: float,
                  duration: float, defects: Sequence[dict] = (), seed: int = 0) -> dict:
    """The twin as a scenario for one condition (``transmission`` None: the bare housing signal)."""
    scenario = {"name": "twin", "bearing": {**bearing, "slip": {"mode": "random"}, "shaft": _shaft(bearing, shaft_ratio)},
                "defects": list(defects), "operation": {"mode": "prescribed", "speed_hz": speed_hz, "load_n": LOAD_N},
                "simulation": {"duration": duration, "sample_rate": fs, "seed": seed}, "outputs": ["acc_sensor"]}
    if transmission is not None:
        scenario["transmission"] = transmission
    return scenario
