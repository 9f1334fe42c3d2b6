"""Reading measured signals: delimited text, NPZ, WAV and MAT (v5 and v7.3) files.

Every failure is an :class:`AnalysisError` with a one-line message (a file that cannot be read,
an unknown format or channel, no sample rate, too many values); a channel that is missing or
not named where the file holds several is a :class:`ChannelError`, whose message lists what the
file holds.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app import signals
from app.analysis.analyze import AnalysisError
from app.analysis.structure import (
    CWRU_CHANNEL,
    MATLAB_SKIPPED,
    MAX_CHANNELS,
    MIN_SIGNAL,
    RATE_NAMES,
    SPEED_HZ_NAMES,
    SPEED_RPM_NAMES,
    ReadLimits,
    Structure,
    hdf5_offset,
    inspect,
    text_layout,
    text_names,
)


class ChannelError(AnalysisError):
    """No channel of that name, or several signals and none named: the message lists the file's."""


@dataclass
class Signal:
    """One channel of a file, with its sample rate and, where the file has one, the speed:
    ``omega`` (rad/s, a value per sample) from a column or ``speed_hz`` (one value, Hz) from a
    scalar such as CWRU's ``X<nnn>RPM``, named in ``speed_source``."""

    x: np.ndarray
    fs: float
    channel: str
    omega: np.ndarray | None = None
    speed_hz: float | None = None
    speed_source: str | None = None


def _sample_rate(given: float | None, time: np.ndarray | None, source: str) -> float:
    if given is not None:
        if not given > 0:
            raise AnalysisError("the sample rate must be positive")
        return float(given)
    if time is not None and time.size > 1:
        # The span over the samples, not the median step: times written to 7 digits round each
        # step (12 kHz came out 12004.8 Hz); the median where the steps are not even (gaps).
        steps = np.diff(time)
        step = float((time[-1] - time[0]) / (time.size - 1))
        if not (step > 0 and np.all(np.abs(steps - step) <= 0.01 * step + 1e-6 * abs(float(time[-1])))):
            step = float(np.median(steps))
        if step > 0:
            return 1.0 / step
    raise AnalysisError(f"{source} has no time column: its sample rate must be given")


def _one_line(message: str) -> str:
    """A parser's message on one line: numpy's "Some errors were detected! Line #4 (got 1 columns
    instead of 2)" becomes "line 4: got 1 columns instead of 2" (the first such line, and how many)."""
    lines = re.findall(r"Line #(\d+) \((.*?)\)", message)
    if lines:
        more = f" (and {len(lines) - 1} more lines)" if len(lines) > 1 else ""
        return f"line {lines[0][0]}: {lines[0][1]}{more}"
    return " ".join(message.split())


def _pick(columns: Mapping[str, Any], channel: str | None, source: str, by_position: bool = False) -> str:
    """The column to analyse: ``channel`` by name or 0-based index (among the signal columns, or
    among all the file's columns with ``by_position``), by default acc_sensor, acc_x or the first."""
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
    folded = [n for n in columns if n.lower() == channel.lower()]
    if len(folded) == 1:
        return folded[0]
    candidates = list(columns) if by_position else names
    if channel.isdigit() and int(channel) < len(candidates):
        return candidates[int(channel)]
    raise ChannelError(f"{source} has no channel {channel!r}; it has: {', '.join(columns)}")


def _wav_channel(channels: int, channel: str | None, source: str) -> int:
    if channel is None:
        return 0
    if not channel.isdigit() or int(channel) >= channels:
        raise ChannelError(f"{source} has {channels} channels, numbered from 0; no channel {channel!r}")
    return int(channel)


def select_channel(structure: Structure, channel: str | None, source: str) -> str | None:
    """The channel :func:`read_signal` will read from a file of this structure, found from the
    names alone (None where they are known only once parsed: a MAT file with structs).

    Raises ChannelError where the reader would: an unknown channel, or several signals and none
    named."""
    if structure.channels is None:
        return None
    if structure.kind == "wav":
        return f"channel {_wav_channel(len(structure.channels), channel, source)}"
    if structure.kind == "mat":
        return _mat_channel(structure.channels, channel, source)
    return _pick(structure.channels, channel, source, by_position=structure.kind == "text")


def read_signal(path: str | Path, channel: str | None = None, sample_rate: float | None = None,
                max_values: int | None = None, limits: ReadLimits | None = None) -> Signal:
    """Read one channel of a delimited text, NPZ, WAV or MAT file.

    - Delimited text (``.csv``, ``.tsv``, ``.txt``, ``.dat``, or any file of text): comma,
      semicolon, tab or whitespace separators, found from the first lines (a decimal comma where
      the separator is not a comma); a header row is optional.  ``channel`` is a column's name or
      its 0-based index in the file.  Columns named ``time`` and ``omega`` (rad/s) give the sample
      rate and the speed.
    - NPZ: one array per channel, ``time`` and ``omega`` as in text; an NPZ written by ``bench
      simulate`` also carries its sample rate in ``metadata``.
    - WAV: integer samples scaled to [-1, 1); ``channel`` is the 0-based channel index.
    - MAT, v5 (``scipy.io``) or v7.3 (HDF5, told by its signature): the signals are the numeric
      vectors of the file (a matrix with at most 64 rows or columns holds one channel in each:
      ``name[i]``), at the top level or as fields of a struct (``bearing.gs``).  ``channel`` is a
      variable's name, a struct field's, or for the CWRU layout (``X<nnn>_DE_time``,
      ``_FE_time``, ``_BA_time``) ``DE``, ``FE`` or ``BA``; by default the file's only signal or
      its drive-end (``DE``) one, else a :class:`ChannelError` lists the signals.  Scalars beside
      the signal give the sample rate (``sr``, ``fs``, ``sample_rate``) and the speed (``rate``,
      ``speed_hz`` in Hz; ``rpm`` or a name ending in ``RPM``, such as CWRU's ``X<nnn>RPM``).

    The file's structure is inspected first (:func:`app.analysis.structure.inspect`): ``limits``
    (or ``max_values`` alone) bounds what it declares (its values, entries, columns and longest
    line) before anything is parsed, decompressed or converted; and no compressed MAT variable
    (v5) or HDF5 chunk (v7.3) may decompress beyond its declared size.

    Raises
    ------
    AnalysisError : unreadable file, unknown format, no sample rate, over a limit
    ChannelError : an unknown channel, or several signals and none named
    """
    path = Path(path)
    source = path.name
    limits = limits or ReadLimits(values=max_values)
    try:
        structure = inspect(path, limits)
        select_channel(structure, channel, source)  # an unknown channel is refused before the parse
        if structure.kind == "mat":
            return _read_mat(path, channel, sample_rate, limits)
        if structure.kind == "wav":
            return _read_wav(path, channel, sample_rate, structure)
        if structure.kind == "npz":
            stored = signals.read(path)
            columns = {k: v for k, v in stored.channels.items() if v.dtype.kind in "iuf"}
            rate = sample_rate or structure.rate
            by_position = False
        else:
            columns = _read_text(path)
            rate, by_position = sample_rate, True
    except AnalysisError:
        raise
    except Exception as exc:  # numpy's, scipy's and zipfile's many kinds for a damaged file; none passes as such
        message = _one_line(str(exc).replace(f'"{path}"', source).replace(str(path), source))
        raise AnalysisError(f"cannot read {source}: {message or type(exc).__name__}") from None
    name = _pick(columns, channel, source, by_position)
    time = next((v for k, v in columns.items() if k.lower() == "time"), None)
    fs = _sample_rate(rate, time, source)
    x = np.asarray(columns[name], dtype=float).reshape(-1)
    if x.size < MIN_SIGNAL:
        raise AnalysisError(f"{source}: {name} holds {x.size} values: a signal needs at least {MIN_SIGNAL}")
    omega = columns.get("omega")
    return Signal(x, fs, name, None if omega is None else np.asarray(omega, dtype=float).reshape(-1))


def _read_wav(path: Path, channel: str | None, sample_rate: float | None, structure: Structure) -> Signal:
    from scipy.io import wavfile

    source = path.name
    index = _wav_channel(len(structure.channels or {}), channel, source)
    try:
        rate, mapped = wavfile.read(path, mmap=True)  # the header only: nothing is read yet
        data = np.array(mapped)
        del mapped
    except ValueError as exc:
        if "mmap" not in str(exc):  # a format memory-mapping cannot take (24-bit); the size is checked
            raise
        rate, data = wavfile.read(path)
    if np.issubdtype(data.dtype, np.integer):
        data = data / float(np.iinfo(data.dtype).max + 1)
    data = data.reshape(len(data), -1)
    if index >= data.shape[1]:
        raise ChannelError(f"{source} has {data.shape[1]} channels; no channel {index}")
    fs = float(sample_rate or rate)
    if not fs > 0:
        raise AnalysisError(f"{source} declares a sample rate of 0: it must be given")
    return Signal(data[:, index].astype(float), fs, f"channel {index}")


# --- delimited text ---------------------------------------------------------------------------

def _read_text(path: Path) -> dict[str, np.ndarray]:
    """The columns of a delimited text whose structure has been inspected (its size bounded)."""
    source = path.name
    layout = text_layout(path)
    # the header is skipped with every line before it (blank or comment lines count as lines)
    options: dict[str, Any] = {"delimiter": layout.separator, "skip_header": layout.header_line, "dtype": float}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a malformed line is an error, not a warning
        if layout.decimal_comma:
            with open(path, encoding=layout.encoding) as handle:
                table = np.genfromtxt((line.replace(",", ".") for line in handle), **options)
        else:
            try:  # numpy's fast parser first; genfromtxt says which line is wrong
                table = np.loadtxt(path, delimiter=layout.separator, skiprows=layout.header_line, dtype=float,
                                   quotechar='"', ndmin=2, encoding=layout.encoding)
            except ValueError:
                table = np.genfromtxt(path, encoding=layout.encoding, **options)
    table = np.asarray(table, dtype=float)
    if table.size == 0:
        raise AnalysisError(f"{source} holds no values")
    table = table.reshape(len(table), -1) if table.ndim > 1 else table.reshape(-1, max(layout.columns, 1))
    names = text_names(layout)
    names += [f"column {i}" for i in range(len(names), table.shape[1])]
    return {name: table[:, i] for i, name in enumerate(names[:table.shape[1]])}


# --- MAT files -------------------------------------------------------------------------------

@dataclass
class _Group:
    """The top level of a MAT file, or one struct in it: its signals and its scalars."""

    vectors: dict[str, np.ndarray]  # the full name (bearing.gs, data[2]) -> samples
    scalars: dict[str, float]  # the short name -> value


def _read_mat(path: Path, channel: str | None, sample_rate: float | None, limits: ReadLimits) -> Signal:
    with open(path, "rb") as handle:
        head = handle.read(2056)
    parse = _mat73_groups if hdf5_offset(head) is not None else _mat5_groups
    return _choose(_isolated(parse, path, limits), path.name, channel, sample_rate)


def _isolated(parse, path: Path, limits: ReadLimits) -> dict[str, _Group]:
    """``parse(path, limits)`` in a child process: scipy's MAT v5 reader can crash the process on
    a damaged file (a segmentation fault the property tests found), and HDF5's C library is no
    safer; a crash must fail this read, not the worker or the command.  Any exception of the
    parser is an AnalysisError."""
    import multiprocessing

    context = multiprocessing.get_context("fork")  # the parent's imports and memory, in milliseconds
    receiver, sender = context.Pipe(duplex=False)
    child = context.Process(target=_parse_into, args=(sender, parse, path, limits))
    child.start()
    sender.close()
    try:
        ok, value = receiver.recv()
    except EOFError:  # the child died without an answer
        child.join()
        raise AnalysisError(f"cannot read {path.name}: the MAT parser stopped (exit code {child.exitcode}) on "
                            "this file, which is damaged") from None
    finally:
        receiver.close()
    child.join()
    if not ok:
        raise AnalysisError(value)
    return value


def _parse_into(sender, parse, path: Path, limits: ReadLimits) -> None:
    import faulthandler

    faulthandler.disable()  # a crash here is the parent's AnalysisError, not a traceback on stderr
    try:
        groups = parse(path, limits)
    except AnalysisError as exc:
        sender.send((False, str(exc)))
    except Exception as exc:  # scipy.io and h5py raise many kinds for a damaged file; none passes as such
        sender.send((False, f"cannot read {path.name}: {_one_line(str(exc)) or type(exc).__name__}"))
    else:
        sender.send((True, groups))
    sender.close()


def _classify(name: str, value, group: _Group) -> None:
    """File ``value`` (a numeric array) in ``group`` as a signal, the channels of a matrix, or a scalar."""
    array = np.asarray(value)
    if array.dtype == bool:
        return
    if not np.issubdtype(array.dtype, np.number) or np.iscomplexobj(array):
        return
    short = name.rsplit(".", 1)[-1]
    if array.size == 1:
        group.scalars[short] = float(array.reshape(-1)[0])
        return
    shape = [n for n in array.shape if n != 1]
    if len(shape) == 1 and shape[0] >= MIN_SIGNAL:
        group.vectors[name] = array.reshape(-1)
    elif len(shape) == 2 and min(shape) <= MAX_CHANNELS and max(shape) >= MIN_SIGNAL:
        matrix = array.reshape(shape)
        if matrix.shape[0] < matrix.shape[1]:
            matrix = matrix.T  # samples along the first axis, a channel in each column
        for i in range(matrix.shape[1]):
            group.vectors[f"{name}[{i}]"] = matrix[:, i]


def _mat_channel(sizes: Mapping[str, int], channel: str | None, source: str) -> str:
    """The signal of a MAT file (its signals' names and sizes) that ``channel`` names, or by
    default its only one or its drive-end one."""
    listing = ", ".join(f"{name} ({size})" for name, size in sizes.items())
    if not sizes:
        raise AnalysisError(f"{source} holds no signal (a numeric vector of at least {MIN_SIGNAL} values)")
    if channel is not None:
        return _match(list(sizes), channel, source, listing)
    drive_end = [n for n in sizes if (m := CWRU_CHANNEL.match(n.rsplit(".", 1)[-1])) and m[2].upper() == "DE"]
    if len(sizes) == 1:
        return next(iter(sizes))
    if len(drive_end) == 1:
        return drive_end[0]
    raise ChannelError(f"{source} holds several signals: {listing}; name one as the channel")


def _choose(groups: dict[str, _Group], source: str, channel: str | None, sample_rate: float | None) -> Signal:
    where = {name: prefix for prefix, group in groups.items() for name in group.vectors}
    every = {name: groups[prefix].vectors[name] for name, prefix in where.items()}
    name = _mat_channel({n: v.size for n, v in every.items()}, channel, source)
    group = groups[where[name]]
    top = groups.get("", _Group({}, {}))
    scalars = {**top.scalars, **group.scalars}  # a struct's own fields first
    rate = sample_rate
    if rate is None:
        found = [(k, v) for k, v in scalars.items() if k.lower() in RATE_NAMES]
        if not found:
            raise AnalysisError(f"{source} stores no sample rate (a scalar sr, fs or sample_rate): "
                                f"it must be given")
        rate = found[0][1]
        if not (np.isfinite(rate) and rate > 0):
            raise AnalysisError(f"{source} gives a sample rate of {rate:g} ({found[0][0]})")
    elif not rate > 0:
        raise AnalysisError("the sample rate must be positive")
    speed_hz, speed_source = _speed(scalars, name)
    return Signal(np.asarray(every[name], dtype=float), float(rate), name, None, speed_hz, speed_source)


def _match(every: list[str], channel: str, source: str, listing: str) -> str:
    """The signal ``channel`` names: its full name, its short name (a struct's field), its 0-based
    index, or a CWRU position (DE, FE, BA, DE_time), case-insensitively where that is unique."""
    if channel in every:
        return channel
    wanted = channel.lower()
    for key in (lambda n: n.lower(), lambda n: n.rsplit(".", 1)[-1].lower()):
        found = [n for n in every if key(n) == wanted]
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            raise ChannelError(f"{source}: channel {channel!r} is ambiguous: {', '.join(found)}")
    position = wanted.removesuffix("_time").upper()
    found = [n for n in every if (m := CWRU_CHANNEL.match(n.rsplit(".", 1)[-1])) and m[2].upper() == position]
    if len(found) == 1:
        return found[0]
    if len(found) > 1:
        raise ChannelError(f"{source}: channel {channel!r} is ambiguous: {', '.join(found)}")
    if channel.isdigit() and int(channel) < len(every):
        return list(every)[int(channel)]
    raise ChannelError(f"{source} has no channel {channel!r}; it holds: {listing}")


def _speed(scalars: dict[str, float], channel: str) -> tuple[float | None, str | None]:
    """The shaft speed (Hz) the scalars give, and which one: for a CWRU channel X<nnn>_..._time its
    own X<nnn>RPM, else the only speed scalar there is."""
    record = CWRU_CHANNEL.match(channel.rsplit(".", 1)[-1])
    if record:
        own = next((k for k in scalars if k.lower() == f"{record[1]}rpm".lower()), None)
        if own is not None and np.isfinite(scalars[own]) and scalars[own] > 0:
            return scalars[own] / 60.0, own
    found = []
    for key, value in scalars.items():
        lower = key.lower()
        if lower in SPEED_HZ_NAMES:
            found.append((value, key))
        elif lower in SPEED_RPM_NAMES or lower.endswith("rpm"):
            found.append((value / 60.0, key))
    found = [(v, k) for v, k in found if np.isfinite(v) and v > 0]
    if len(found) == 1:
        return found[0]
    return None, None


def _mat5_groups(path: Path, limits: ReadLimits) -> dict[str, _Group]:
    """The signals and scalars of a MAT v5 file whose structure has been inspected (no variable
    inflates beyond what it declares)."""
    from scipy.io import loadmat

    source = path.name

    content = loadmat(path, simplify_cells=True)
    groups: dict[str, _Group] = {"": _Group({}, {})}
    values = 0

    def walk(prefix: str, name: str, value) -> None:
        nonlocal values
        full = f"{prefix}.{name}" if prefix else name
        if isinstance(value, dict):
            groups.setdefault(full, _Group({}, {}))
            for key, item in value.items():
                walk(full, key, item)
        elif isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.dtype == object):
            for i, item in enumerate(value):
                walk(prefix, f"{name}[{i}]", item)
        elif isinstance(value, (int, float, np.number, np.ndarray)) and not isinstance(value, bool):
            values += int(np.size(value))
            _classify(full, value, groups.setdefault(prefix, _Group({}, {})))

    for name, value in content.items():
        if not name.startswith("__"):
            walk("", name, value)
    if limits.values is not None and values > limits.values:
        raise AnalysisError(f"{source} holds {values} values; the limit is {limits.values}")
    return groups


def _mat73_groups(path: Path, limits: ReadLimits) -> dict[str, _Group]:
    import h5py

    groups: dict[str, _Group] = {"": _Group({}, {})}
    with h5py.File(path, "r") as f:
        datasets = []

        def visit(name: str, item) -> None:
            if any(part.startswith("#") for part in name.split("/")):
                return  # MATLAB's #refs# and #subsystem#: what cells and objects point to
            if isinstance(item, h5py.Dataset):
                kind = item.attrs.get("MATLAB_class", b"")
                kind = kind.decode() if isinstance(kind, bytes) else str(kind)
                if kind in MATLAB_SKIPPED or "MATLAB_empty" in item.attrs or item.dtype.kind not in "iuf":
                    return
                datasets.append((name, item))

        f.visititems(visit)  # the objects and values were bounded by the inspection
        for name, item in datasets:
            prefix, _, short = name.rpartition("/")
            full = f"{prefix.replace('/', '.')}.{short}" if prefix else short
            _classify(full, item[()], groups.setdefault(prefix.replace("/", "."), _Group({}, {})))
    return groups
