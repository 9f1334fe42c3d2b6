"""Recordings of one rig with their conditions, as ``bench calibrate`` reads them.

A manifest is a JSON file ``{"files": [entry, ...]}`` (at most MAX_ENTRIES); each entry names a
recording by ``file`` (relative to the manifest; ``"compression": "xz"`` for an xz-compressed
one) and gives what the file may not hold: ``channel``, ``fs`` (Hz), ``speed_hz`` (else the
file's, or ``rpm`` / 60), ``unit`` (g, m/s^2; default m/s^2), ``bearing`` (a designation) and
the condition, either as ``defects`` (a scenario's list; ``[]`` for a healthy bearing) or, for
records of electro-discharge-machined faults as CWRU makes them, as ``truth`` (healthy, outer
race, inner race, ball) with ``fault_size_in`` (the fault's width, inches), mapped by
:func:`edm_defects`.  ``id`` names the entry in the output.
"""

from __future__ import annotations

import json
import lzma
import math
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from app.twin.conditions import CalibrationError, Recording

G = 9.80665  # m/s^2
UNIT_SCALE = {"g": G, "m/s^2": 1.0}
MAX_ENTRIES = 200
MAX_MANIFEST_BYTES = 1 << 20
MAX_DECOMPRESSED_BYTES = 1 << 30
EDM_DEPTH_M = 0.000279  # CWRU: every fault 0.011 in deep
INCH = 0.0254
SPEED_TOLERANCE = 0.05  # a given speed may differ from the file's by this much


def edm_defects(truth: str, fault_size_in: float | None) -> list[dict]:
    """The scenario defects of an electro-discharge-machined fault: an outer-race notch at 6
    o'clock (the load zone's centre, ``angle_deg`` 270), an inner-race notch, or a ball's, of
    width ``fault_size_in`` and CWRU's depth; ``[]`` for ``healthy``.

    >>> edm_defects("outer race", 0.007)
    [{'location': 'outer', 'angle_deg': 270, 'width': 0.0001778, 'depth': 0.000279}]
    """
    if truth == "healthy":
        return []
    if truth not in ("outer race", "inner race", "ball") or not fault_size_in or fault_size_in <= 0:
        raise CalibrationError(f"truth {truth!r} with fault_size_in {fault_size_in!r}: truth is healthy, outer race, "
                               "inner race or ball, and a fault needs its size (inches)")
    width = round(fault_size_in * INCH, 7)
    if truth == "outer race":
        return [{"location": "outer", "angle_deg": 270, "width": width, "depth": EDM_DEPTH_M}]
    if truth == "inner race":
        return [{"location": "inner", "width": width, "depth": EDM_DEPTH_M}]
    return [{"location": "ball", "width": width}]


@contextmanager
def _plain(path: Path, compression: str | None) -> Iterator[Path]:
    """The file itself, or its xz-decompressed copy in a temporary folder (bounded)."""
    if compression in (None, "", "none"):
        yield path
        return
    if compression != "xz":
        raise CalibrationError(f"{path.name}: compression {compression!r} is not read (xz or none)")
    with tempfile.TemporaryDirectory(prefix="bench-calibrate-") as folder:
        plain = Path(folder) / path.with_suffix("").name
        with lzma.open(path) as source, open(plain, "wb") as target:
            while block := source.read(1 << 20):
                if target.tell() + len(block) > MAX_DECOMPRESSED_BYTES:
                    raise CalibrationError(f"{path.name} decompresses to more than {MAX_DECOMPRESSED_BYTES} bytes")
                target.write(block)
        yield plain


def recording_of(signal, *, speed_hz: float | None, unit: str, defects: list[dict], name: str) -> Recording:
    """A read signal (:class:`app.analysis.readers.Signal`) as a recording in m/s^2, its speed
    the caller's or, by :func:`app.analysis.recording.shaft_speed`'s rule, the file's (an omega
    column's mean); a given speed may differ from the file's by SPEED_TOLERANCE."""
    from app.analysis.recording import MissingSpeed, shaft_speed

    if unit not in UNIT_SCALE:
        raise CalibrationError(f"{name}: unit {unit!r}: the fit needs an acceleration, g or m/s^2", "unit")
    try:
        in_file, omega, source = shaft_speed(signal)
    except MissingSpeed:
        in_file, omega, source = None, None, None
    if omega is not None:
        in_file = float(omega.mean()) / (2 * math.pi)
    speed = speed_hz or in_file
    if not speed or speed <= 0:
        raise CalibrationError(f"{name}: the shaft speed is needed (the file holds none): give it", "speed_hz")
    if speed_hz and in_file and abs(speed_hz / in_file - 1) > SPEED_TOLERANCE:
        raise CalibrationError(f"{name}: speed {speed_hz:g} Hz contradicts the file's {in_file:g} Hz ({source}) "
                               f"by more than {SPEED_TOLERANCE:.0%}", "speed_hz")
    return Recording(signal.x * UNIT_SCALE[unit], signal.fs, float(speed), defects, name)


def read_recording(path: Path, *, channel: str | None, fs: float | None, speed_hz: float | None, unit: str,
                   defects: list[dict], name: str, compression: str | None = None) -> Recording:
    """One recording of a file (:func:`recording_of`)."""
    from app.analysis import AnalysisError
    from app.analysis.readers import ChannelError, read_signal

    try:
        with _plain(path, compression) as plain:
            signal = read_signal(plain, channel, fs)
    except ChannelError as exc:
        raise CalibrationError(f"{name}: {exc}", "channel") from None
    except (AnalysisError, OSError) as exc:
        raise CalibrationError(f"{name}: {exc}", "body") from None
    return recording_of(signal, speed_hz=speed_hz, unit=unit, defects=defects, name=name)


def read_manifest(path: str | Path) -> tuple[list[Recording], str | None]:
    """The recordings of a manifest and the bearing designation its entries share (or None)."""
    path = Path(path)
    if path.stat().st_size > MAX_MANIFEST_BYTES:
        raise CalibrationError(f"manifest {path.name} is larger than {MAX_MANIFEST_BYTES} bytes")
    try:
        document = json.loads(path.read_text())
        entries = document["files"]
    except (ValueError, KeyError, TypeError):
        raise CalibrationError(f"manifest {path.name}: a JSON object with a 'files' list is expected") from None
    if not isinstance(entries, list) or not entries or len(entries) > MAX_ENTRIES:
        raise CalibrationError(f"manifest {path.name}: 'files' holds 1 to {MAX_ENTRIES} entries")
    recordings, bearings = [], set()
    for i, entry in enumerate(entries):
        name = str(entry.get("id", f"files[{i}]"))
        if "defects" in entry:
            defects = entry["defects"]
        else:
            defects = edm_defects(entry.get("truth", ""), entry.get("fault_size_in"))
        speed = entry.get("speed_hz") or (entry["rpm"] / 60 if entry.get("rpm") else None)
        recordings.append(read_recording(path.parent / entry["file"], channel=entry.get("channel"), fs=entry.get("fs"),
                                         speed_hz=speed, unit=entry.get("unit", "m/s^2"), defects=defects,
                                         name=name, compression=entry.get("compression")))
        if entry.get("bearing"):
            bearings.add(entry["bearing"])
    return recordings, (bearings.pop() if len(bearings) == 1 else None)
