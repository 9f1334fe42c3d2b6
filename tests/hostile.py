"""Hostile uploads: files that are cheap to send and were dear to accept (each a finding of the
second hardening review), with what the API must answer.  ``tests/test_hostile_uploads.py``
sends them to a real server; ``benchmarks/hostile_uploads.py`` times them and the API's memory."""

from __future__ import annotations

import io
import json
import struct
import zipfile
from dataclasses import dataclass, field

import numpy as np

PARAMS = {"bearing": "6205", "speed_hz": 30}


@dataclass(frozen=True)
class Upload:
    name: str
    format: str
    content: bytes
    status: int  # what the API answers
    at_fault: str | None = None  # the problem's field, for a 422
    words: str = ""  # in the problem's message
    params: dict = field(default_factory=dict)

    def query(self) -> dict:
        query = {**PARAMS, "format": self.format, "report": "false", **self.params}
        return {k: v for k, v in query.items() if v is not None}


def npz(entries: dict[str, np.ndarray]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, value in entries.items():
            entry = io.BytesIO()
            np.lib.format.write_array(entry, np.asarray(value), allow_pickle=False)
            archive.writestr(f"{name}.npy", entry.getvalue())
    return buffer.getvalue()


def wav(channels: int, rate: int, frames: int, declared: int | None = None) -> bytes:
    """A 16-bit PCM WAV of ``frames`` frames whose header declares ``declared`` data bytes."""
    data = bytes(2 * max(channels, 1) * frames)
    size = len(data) if declared is None else declared
    fmt = struct.pack("<HHIIHH", 1, channels, rate, rate * 2 * channels, 2 * channels, 16)
    return (b"RIFF" + struct.pack("<I", 36 + size) + b"WAVE" + b"fmt " + struct.pack("<I", 16) + fmt
            + b"data" + struct.pack("<I", size) + data)


SIGNAL = np.random.default_rng(7).normal(size=4000)


def metadata(value) -> np.ndarray:
    return np.array(json.dumps(value) if not isinstance(value, str) else value)


def uploads(max_values: int) -> list[Upload]:
    """The hostile uploads, for a server whose BENCH_MAX_UPLOAD_VALUES is ``max_values``."""
    cr = b"\r".join(b"%d" % (i % 10) for i in range(3 * max_values))
    return [
        Upload("one line of 2,000,000 columns (4 MB)", "csv", b"1," * 2_000_000 + b"1\n", 422, "body", "columns"),
        Upload("one line of 200 kB", "csv", b"time,acc\n" + b"0" * 200_000 + b",1\n" + b"0.1,1\n" * 40, 422, "body",
               "a line of"),
        Upload("an NPZ of 50,000 one-value entries", "npz", npz({f"v{i}": np.zeros(1) for i in range(50_000)}),
               422, "body", "50000 entries"),
        Upload(f"{3 * max_values} values on CR line endings", "csv", cr, 422, "body",
               f"the limit is {max_values}", {"sample_rate": 1000}),
        Upload("a string channel", "npz", npz({"acc": np.array(["a"] * 100), "other": SIGNAL}), 422, "channel",
               "no channel 'acc'", {"channel": "acc", "sample_rate": 1000}),
        Upload("a string time", "npz", npz({"time": np.array(["0"] * 100), "acc": SIGNAL}), 422, "body",
               "time is not numeric"),
        Upload("metadata [] (a list)", "npz", npz({"acc": SIGNAL, "metadata": metadata([])}), 422, "body",
               "not an object"),
        Upload('metadata sample_rate "abc"', "npz", npz({"acc": SIGNAL, "metadata": metadata({"sample_rate": "abc"})}),
               422, "body", "sample_rate"),
        Upload("metadata sample_rate [1]", "npz", npz({"acc": SIGNAL, "metadata": metadata({"sample_rate": [1]})}),
               422, "body", "sample_rate"),
        Upload("metadata sample_rate Infinity", "npz",
               npz({"acc": SIGNAL, "metadata": metadata('{"sample_rate": Infinity}')}), 422, "body", "sample_rate"),
        Upload("a WAV of 0 channels", "wav", wav(0, 20000, 100), 422, "body", "0 channels"),
        Upload("a WAV whose header claims 2 GB", "wav", wav(1, 20000, 1000, declared=2_000_000_000), 422, "body",
               "declares 2000000000 bytes"),
        Upload("a WAV at rate 0", "wav", wav(1, 0, 1000), 422, "sample_rate", "no sample rate"),
        Upload("a CSV of one value", "csv", b"1\n", 422, "body", "needs at least 16", {"sample_rate": 1000}),
        Upload("a CSV of three rows", "csv", b"time,acc\n0,1\n0.1,2\n0.2,3\n", 422, "body", "3 rows"),
        Upload("a CSV without a time column or sample_rate", "csv", b"acc\n" + b"1\n" * 100, 422, "sample_rate",
               "give sample_rate"),
        Upload("a CSV without a speed", "csv", b"time,acc\n" + b"".join(b"%d,1\n" % i for i in range(100)), 422,
               "speed_hz", "speed is needed", {"speed_hz": None}),
        Upload("an honest CSV of 1,000,000 values", "csv", b"1\n-1\n" * 500_000, 202, params={"sample_rate": 20000}),
    ]
