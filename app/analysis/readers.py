"""Reading measured signals: CSV, NPZ and WAV files."""

from __future__ import annotations

import struct
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app import signals
from app.analysis.analyze import AnalysisError


@dataclass
class Signal:
    """One channel of a file, with its sample rate and, where the file has one, the speed."""

    x: np.ndarray
    fs: float
    channel: str
    omega: np.ndarray | None = None


def _sample_rate(given: float | None, time: np.ndarray | None, source: str) -> float:
    if given is not None:
        if not given > 0:
            raise AnalysisError("the sample rate must be positive")
        return float(given)
    if time is not None and time.size > 1:
        step = float(np.median(np.diff(time)))
        if step > 0:
            return 1.0 / step
    raise AnalysisError(f"{source} has no time column: its sample rate must be given")


def _one_line(message: str) -> str:
    """A parser's message on one line: numpy's "Some errors were detected! Line #4 (got 1 columns
    instead of 2)" becomes "line 4: got 1 columns instead of 2" (the first such line, and how many)."""
    import re

    lines = re.findall(r"Line #(\d+) \((.*?)\)", message)
    if lines:
        more = f" (and {len(lines) - 1} more lines)" if len(lines) > 1 else ""
        return f"line {lines[0][0]}: {lines[0][1]}{more}"
    return " ".join(message.split())


def _pick(columns: dict[str, np.ndarray], channel: str | None, source: str) -> str:
    names = [n for n in columns if n not in ("time", "omega")]
    if channel is None:
        for preferred in ("acc_sensor", "acc_x"):
            if preferred in columns:
                return preferred
        if not names:
            raise AnalysisError(f"{source} holds no signal column")
        return names[0]
    if channel in columns:
        return channel
    if channel.isdigit() and int(channel) < len(names):
        return names[int(channel)]
    raise AnalysisError(f"{source} has no channel {channel!r}; it has: {', '.join(names)}")


def read_signal(path: str | Path, channel: str | None = None, sample_rate: float | None = None,
                max_values: int | None = None) -> Signal:
    """Read one channel of a CSV (header row optional), NPZ or WAV file.

    CSV and NPZ columns named ``time`` and ``omega`` (rad/s) give the sample rate and the speed.
    An NPZ written by ``bench simulate`` also carries its sample rate in ``metadata``.  WAV integer
    samples are scaled to [-1, 1).  ``max_values`` bounds the values of the whole file (every
    column), checked before the data is parsed, decompressed or converted: an NPZ's declared sizes
    (8 bytes a value), a WAV's frames, a CSV's lines times its columns.

    Raises
    ------
    AnalysisError : unreadable file, unknown format or channel, no sample rate, too many values
    """
    path = Path(path)
    source = path.name
    suffix = path.suffix.lower()

    def bounded(values: int) -> None:
        if max_values is not None and values > max_values:
            raise AnalysisError(f"{source} holds {values} values; the limit is {max_values}")

    try:
        if suffix == ".wav":
            from scipy.io import wavfile

            try:
                rate, mapped = wavfile.read(path, mmap=True)  # the header only: nothing is read yet
                bounded(int(mapped.size))
                data = np.array(mapped)
                del mapped
            except ValueError as exc:
                if "mmap" not in str(exc):  # a format memory-mapping cannot take (24-bit): bound by size
                    raise
                bounded(path.stat().st_size // 3)
                rate, data = wavfile.read(path)
            if np.issubdtype(data.dtype, np.integer):
                data = data / float(np.iinfo(data.dtype).max + 1)
            data = data.reshape(len(data), -1)
            index = int(channel) if channel is not None and channel.isdigit() else 0
            if index >= data.shape[1]:
                raise AnalysisError(f"{source} has {data.shape[1]} channels; no channel {index}")
            return Signal(data[:, index].astype(float), float(sample_rate or rate), f"channel {index}")
        if suffix == ".npz":
            stored = signals.read(path, max_bytes=None if max_values is None else 8 * max_values)
            columns, meta = stored.channels, stored.metadata
            rate = sample_rate or meta.get("sample_rate")
        elif suffix in (".csv", ".txt"):
            with open(path) as handle:
                first = handle.readline()
            if not first.strip():
                raise AnalysisError(f"{source} is empty")
            with open(path, "rb") as handle:
                lines = sum(block.count(b"\n") for block in iter(lambda: handle.read(1 << 20), b""))
            bounded((lines + 1) * (first.count(",") + 1))
            has_header = any(c.isalpha() for c in first.replace("e", "").replace("E", ""))
            with warnings.catch_warnings():
                warnings.simplefilter("error")  # a malformed line is an error, not a warning
                table = np.genfromtxt(path, delimiter=",", names=True if has_header else None, dtype=float)
            if has_header:
                columns = {name: np.asarray(table[name], dtype=float) for name in table.dtype.names}
            else:
                table = table.reshape(len(table), -1)
                columns = {f"column {i}": table[:, i] for i in range(table.shape[1])}
            rate = sample_rate
        else:
            raise AnalysisError(f"{source}: unknown format {suffix!r} (CSV, NPZ or WAV)")
    except AnalysisError:
        raise
    except (OSError, ValueError, KeyError, UserWarning, EOFError, struct.error) as exc:
        # signals.SignalsFileError is a ValueError: not a zip, a lying header, over the limit
        raise AnalysisError(f"cannot read {source}: {_one_line(str(exc))}") from None
    name = _pick(columns, channel, source)
    fs = _sample_rate(rate, columns.get("time"), source)
    return Signal(np.asarray(columns[name], dtype=float), fs, name, columns.get("omega"))
