"""The signals file: one NPZ per run, the only place that writes or reads its layout.

One ``.npy`` entry per channel (``time`` first, in s; every other channel in its unit of
:mod:`app.scenario.channels`), plus two reserved entries that are not channels: ``scenario`` (the
validated scenario, or the parameters of a measured signal's analysis) and ``metadata`` (the
provenance: engine version, sample rate, step, units...), each a JSON string.  The CLI writes it
(``bench simulate -o run.npz``, float64), a worker stores it with a job's result (float32 for
the channels: a tenth of a sensor's resolution, half the bytes), the API serves it, datasets and
the analysis of an uploaded NPZ read it.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

RESERVED = ("scenario", "metadata")


def write_npz(target: str | Path | BinaryIO, channels: dict[str, np.ndarray], scenario: dict | str,
              metadata: dict | str, *, single_precision: bool = False, level: int = 6) -> None:
    """Write the signals file to ``target`` (a path or a binary file object).

    ``single_precision`` stores the channels as float32 (``time`` stays float64); ``level`` is
    the deflate level (1 takes half the time of 6 for 1.4 % more bytes: a job's blob uses it).
    ``scenario`` and ``metadata`` are dicts, or JSON text already formed.
    """
    arrays = {name: (values.astype(np.float32) if single_precision and name != "time" else values)
              for name, values in channels.items()}
    clash = set(arrays) & set(RESERVED)
    if clash:
        raise ValueError(f"{', '.join(sorted(clash))}: reserved entries of the signals file, not channels")
    for name, document in (("scenario", scenario), ("metadata", metadata)):
        arrays[name] = np.array(document if isinstance(document, str) else json.dumps(document))
    with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=level) as archive:
        for name, values in arrays.items():
            with archive.open(f"{name}.npy", "w", force_zip64=True) as entry:
                np.lib.format.write_array(entry, np.asanyarray(values), allow_pickle=False)


def pack(channels: dict[str, np.ndarray], scenario: dict, metadata: dict) -> bytes:
    """A job's stored signals: float32 channels, deflate level 1."""
    buffer = io.BytesIO()
    write_npz(buffer, channels, scenario, metadata, single_precision=True, level=1)
    return buffer.getvalue()


@dataclass(frozen=True)
class SignalsFile:
    """What a signals file holds: its channels (``time`` included) and its two JSON documents
    (``{}`` where a file, e.g. one a user wrote, lacks them)."""

    channels: dict[str, np.ndarray]
    scenario: dict
    metadata: dict
    scenario_text: str = "{}"
    metadata_text: str = "{}"

    @property
    def names(self) -> list[str]:
        return list(self.channels)


def read(source: bytes | str | Path, channels: list[str] | None = None) -> SignalsFile:
    """Read a signals file (its bytes or a path); ``channels`` selects some (default: all).

    Raises KeyError naming a requested channel the file does not hold.
    """
    with np.load(io.BytesIO(source) if isinstance(source, bytes) else source, allow_pickle=False) as npz:
        available = [k for k in npz.files if k not in RESERVED]
        wanted = available if channels is None else list(channels)
        missing = [c for c in wanted if c not in available]
        if missing:
            raise KeyError(", ".join(missing))
        texts = {k: str(npz[k]) if k in npz.files else "{}" for k in RESERVED}
        data = {c: npz[c] for c in wanted}
    return SignalsFile(data, json.loads(texts["scenario"]), json.loads(texts["metadata"]),
                       texts["scenario"], texts["metadata"])


def channel_names(source: bytes | str | Path) -> list[str]:
    """The channels of a signals file, in its order, without reading them."""
    with np.load(io.BytesIO(source) if isinstance(source, bytes) else source, allow_pickle=False) as npz:
        return [k for k in npz.files if k not in RESERVED]
