"""Reading measured signals: delimited text, NPZ, WAV and MAT (v5 and v7.3) files.

Every failure is an :class:`AnalysisError` with a one-line message (a file that cannot be read,
an unknown format or channel, no sample rate, too many values); a channel that is missing or
not named where the file holds several is a :class:`ChannelError`, whose message lists what the
file holds.
"""

from __future__ import annotations

import re
import struct
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app import signals
from app.analysis.analyze import AnalysisError

TEXT_SUFFIXES = (".csv", ".txt", ".tsv", ".dat")
FORMATS = "delimited text (CSV, TSV, TXT, DAT), NPZ, WAV or MAT"
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
HDF5_OFFSETS = (0, 512, 1024, 2048)  # where HDF5 looks for its superblock (MAT v7.3: after 512 bytes)
MIN_SIGNAL = 16  # samples: a shorter vector is not a signal (nor a scalar)
MAX_CHANNELS = 64  # a matrix with at most this many rows or columns holds one channel in each

# Scalars of a MAT file (or of the struct beside the signal) that give the sample rate or the
# speed, by name (case-insensitive).  A bare "speed" is not taken: its unit is anyone's guess.
RATE_NAMES = {"sr", "fs", "sample_rate", "samplerate", "sampling_rate", "sampling_frequency", "fsample", "fsamp"}
SPEED_HZ_NAMES = {"rate", "shaft_rate", "speed_hz", "shaft_hz", "shaft_speed_hz", "rotation_hz"}
SPEED_RPM_NAMES = {"rpm", "speed_rpm", "shaft_rpm", "shaft_speed_rpm"}  # and any name ending in RPM (CWRU)
CWRU_CHANNEL = re.compile(r"^(X\d+)_(DE|FE|BA)_time$", re.IGNORECASE)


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
        step = float(np.median(np.diff(time)))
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


def _pick(columns: dict[str, np.ndarray], channel: str | None, source: str, by_position: bool = False) -> str:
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


def _kind(path: Path) -> str:
    """wav, npz, mat or text: by the suffix, or for another suffix by the content."""
    suffix = path.suffix.lower()
    if suffix in (".wav", ".npz", ".mat"):
        return suffix[1:]
    if suffix in TEXT_SUFFIXES:
        return "text"
    with open(path, "rb") as handle:
        head = handle.read(2056)
    if head.startswith(b"RIFF"):
        return "wav"
    if head.startswith(b"PK\x03\x04"):
        return "npz"
    if head.startswith(b"MATLAB") or _hdf5_offset(head) is not None:
        return "mat"
    if head and b"\0" not in head[:1024]:
        return "text"  # e.g. the IMS set's files, named by their date
    raise AnalysisError(f"{path.name}: unknown format {suffix!r} ({FORMATS})")


def _hdf5_offset(head: bytes) -> int | None:
    return next((o for o in HDF5_OFFSETS if head[o:o + 8] == HDF5_SIGNATURE), None)


def read_signal(path: str | Path, channel: str | None = None, sample_rate: float | None = None,
                max_values: int | None = None) -> Signal:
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

    ``max_values`` bounds the values of the whole file (every column, every variable), checked
    before the data is parsed, decompressed or converted: an NPZ's declared sizes (8 bytes a
    value), a WAV's frames, a text's lines (LF, CR or CRLF) times its columns, a MAT file's
    declared array sizes; and no compressed MAT variable (v5) or HDF5 chunk (v7.3) may decompress
    beyond its declared size.

    Raises
    ------
    AnalysisError : unreadable file, unknown format, no sample rate, too many values
    ChannelError : an unknown channel, or several signals and none named
    """
    path = Path(path)
    source = path.name

    def bounded(values: int) -> None:
        if max_values is not None and values > max_values:
            raise AnalysisError(f"{source} holds {values} values; the limit is {max_values}")

    try:
        kind = _kind(path)
        if kind == "mat":
            return _read_mat(path, channel, sample_rate, max_values)
        if kind == "wav":
            return _read_wav(path, channel, sample_rate, bounded)
        if kind == "npz":
            stored = signals.read(path, max_bytes=None if max_values is None else 8 * max_values)
            columns, meta = stored.channels, stored.metadata
            rate = sample_rate or meta.get("sample_rate")
            by_position = False
        else:
            columns = _read_text(path, bounded)
            rate, by_position = sample_rate, True
    except AnalysisError:
        raise
    except (OSError, ValueError, KeyError, UserWarning, EOFError, struct.error, MemoryError) as exc:
        # signals.SignalsFileError is a ValueError: not a zip, a lying header, over the limit
        message = _one_line(str(exc).replace(f'"{path}"', source).replace(str(path), source))
        raise AnalysisError(f"cannot read {source}: {message or type(exc).__name__}") from None
    name = _pick(columns, channel, source, by_position)
    time = next((v for k, v in columns.items() if k.lower() == "time"), None)
    fs = _sample_rate(rate, time, source)
    return Signal(np.asarray(columns[name], dtype=float), fs, name, columns.get("omega"))


def _read_wav(path: Path, channel: str | None, sample_rate: float | None, bounded) -> Signal:
    from scipy.io import wavfile

    source = path.name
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
        raise ChannelError(f"{source} has {data.shape[1]} channels; no channel {index}")
    return Signal(data[:, index].astype(float), float(sample_rate or rate), f"channel {index}")


# --- delimited text ---------------------------------------------------------------------------

def _is_number(field: str) -> bool:
    try:
        float(field)
    except ValueError:
        return False
    return True


def _split(line: str, separator: str | None) -> list[str]:
    return [f.strip().strip('"').strip("'").strip() for f in (line.split(separator) if separator else line.split())]


def _sniff(lines: list[str]) -> tuple[str | None, bool]:
    """The separator of these lines (tab, semicolon, comma, or None for whitespace) and whether
    their numbers have a decimal comma: the first candidate that most lines (the first, maybe a
    header, aside) have equally often, and at least once (a ragged line is the parser's to report)."""
    from collections import Counter

    data = lines[1:] or lines
    separator = None
    for candidate in ("\t", ";", ","):
        count, lines_with_it = Counter(line.count(candidate) for line in data).most_common(1)[0]
        if count > 0 and 2 * lines_with_it > len(data):
            separator = candidate
            break
    body = "".join(data)
    decimal_comma = separator != "," and "," in body and "." not in body
    return separator, decimal_comma


def _count_lines(path: Path) -> int:
    """Lines ended by LF, CR or CRLF (and a last one without an end)."""
    lines, previous, last = 0, b"", b""
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            lines += block.count(b"\n") + block.count(b"\r") - block.count(b"\r\n")
            if previous == b"\r" and block.startswith(b"\n"):
                lines -= 1  # a CRLF across two blocks
            previous = last = block[-1:]
    return lines + (last not in (b"\n", b"\r", b""))


def _read_text(path: Path, bounded) -> dict[str, np.ndarray]:
    source = path.name
    with open(path, "rb") as handle:
        head = handle.read(1 << 16)
    if b"\0" in head:
        raise AnalysisError(f"cannot read {source}: binary data, not delimited text")
    try:  # UTF-8 (a character cut at the end of the head aside), else Latin-1, which reads any byte
        head[:-4 if len(head) == 1 << 16 else None].decode("utf-8")
        encoding = "utf-8-sig"
    except UnicodeDecodeError:
        encoding = "latin-1"
    raw = head.decode(encoding, errors="replace").lstrip("\ufeff").splitlines()[:200]
    if len(head) == 1 << 16 and len(raw) > 1:
        raw = raw[:-1]  # the last one may be cut
    meaningful = [i for i, line in enumerate(raw) if line.strip() and not line.lstrip().startswith("#")]
    lines = [raw[i] for i in meaningful[:41]]
    if not lines:
        raise AnalysisError(f"{source} is empty")
    separator, decimal_comma = _sniff(lines)
    first = _split(lines[0], separator)
    header = any(f and not _is_number(f.replace(",", ".") if decimal_comma else f) for f in first)
    columns = len(_split(lines[1] if header and len(lines) > 1 else lines[0], separator))
    bounded(_count_lines(path) * max(columns, len(first)))
    # the header is skipped with every line before it (blank or comment lines count as lines)
    options: dict[str, Any] = {"delimiter": separator, "skip_header": meaningful[0] + 1 if header else 0, "dtype": float}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a malformed line is an error, not a warning
        if decimal_comma:
            with open(path, encoding=encoding) as handle:
                table = np.genfromtxt((line.replace(",", ".") for line in handle), **options)
        else:
            try:  # numpy's fast parser first; genfromtxt says which line is wrong
                table = np.loadtxt(path, delimiter=separator, skiprows=options["skip_header"], dtype=float,
                                   quotechar='"', ndmin=2, encoding=encoding)
            except ValueError:
                table = np.genfromtxt(path, encoding=encoding, **options)
    table = np.asarray(table, dtype=float)
    if table.size == 0:
        raise AnalysisError(f"{source} holds no values")
    table = table.reshape(len(table), -1) if table.ndim > 1 else table.reshape(-1, max(columns, 1))
    names = [f or f"column {i}" for i, f in enumerate(first)] if header else []
    names += [f"column {i}" for i in range(len(names), table.shape[1])]
    if len(set(names)) < len(names):
        seen: dict[str, int] = {}
        names = [n if not (seen.setdefault(n, 0) or seen.update({n: 1})) else f"{n} ({i})"
                 for i, n in enumerate(names)]
    return {name: table[:, i] for i, name in enumerate(names[:table.shape[1]])}


# --- MAT files -------------------------------------------------------------------------------

@dataclass
class _Group:
    """The top level of a MAT file, or one struct in it: its signals and its scalars."""

    vectors: dict[str, np.ndarray]  # the full name (bearing.gs, data[2]) -> samples
    scalars: dict[str, float]  # the short name -> value


def _read_mat(path: Path, channel: str | None, sample_rate: float | None, max_values: int | None) -> Signal:
    source = path.name
    with open(path, "rb") as handle:
        head = handle.read(2056)
    if not head:
        raise AnalysisError(f"{source} is empty")
    try:
        if _hdf5_offset(head) is not None:
            groups = _mat73_groups(path, max_values)
        elif head.startswith(b"MATLAB 7.3"):
            raise AnalysisError(f"cannot read {source}: a MAT 7.3 file without its HDF5 part (truncated?)")
        else:
            groups = _mat5_groups(path, head, max_values)
    except AnalysisError:
        raise
    except Exception as exc:  # scipy.io and h5py raise many kinds for a damaged file; none passes as such
        message = _one_line(str(exc)) or type(exc).__name__
        raise AnalysisError(f"cannot read {source}: {message}") from None
    return _choose(groups, source, channel, sample_rate)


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


def _choose(groups: dict[str, _Group], source: str, channel: str | None, sample_rate: float | None) -> Signal:
    where = {name: prefix for prefix, group in groups.items() for name in group.vectors}
    every = {name: groups[prefix].vectors[name] for name, prefix in where.items()}
    listing = ", ".join(f"{name} ({vector.size})" for name, vector in every.items())
    if not every:
        raise AnalysisError(f"{source} holds no signal (a numeric vector of at least {MIN_SIGNAL} values)")
    if channel is None:
        drive_end = [n for n in every if (m := CWRU_CHANNEL.match(n.rsplit(".", 1)[-1])) and m[2].upper() == "DE"]
        if len(every) == 1:
            name = next(iter(every))
        elif len(drive_end) == 1:
            name = drive_end[0]
        else:
            raise ChannelError(f"{source} holds several signals: {listing}; name one as the channel")
    else:
        name = _match(every, channel, source, listing)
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


def _match(every: dict[str, np.ndarray], channel: str, source: str, listing: str) -> str:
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


# MAT v5: the data elements (level 5 MAT-file format).  A top-level element is a matrix
# (miMATRIX), possibly compressed (miCOMPRESSED: a zlib stream of one miMATRIX element).
MI_INT8, MI_INT32, MI_UINT32, MI_MATRIX, MI_COMPRESSED = 1, 5, 6, 14, 15
NUMERIC_CLASSES = {4: 2, 6: 8, 7: 4, 8: 1, 9: 1, 10: 2, 11: 2, 12: 4, 13: 4, 14: 8, 15: 8}  # class: bytes
MATRIX_SLACK = 1024  # bytes a matrix element takes beyond its values: tags, flags, dims, name, padding


def _tag(data: bytes, at: int, order: str) -> tuple[int, int, int, int]:
    """(type, bytes, offset of the data, offset of the next element) of the element at ``at``:
    a full tag (8 bytes, the data padded to 8) or a small one (4 bytes, at most 4 of data)."""
    first, second = struct.unpack_from(order + "II", data, at)
    if first >> 16:
        return first & 0xFFFF, first >> 16, at + 4, at + 8
    return first, second, at + 8, at + 8 + (second + 7) // 8 * 8


def _matrix_header(data: bytes, order: str) -> tuple[str, int, int, bool]:
    """(name, class, values, complex) of a miMATRIX element from its first bytes."""
    mdtype, size, at, _ = _tag(data, 0, order)
    if mdtype != MI_MATRIX:
        raise AnalysisError(f"a variable of unknown type {mdtype}")
    if size == 0:
        return "", 0, 0, False
    kind, size, start, at = _tag(data, at, order)
    if kind != MI_UINT32 or size != 8:
        raise AnalysisError("a variable with malformed array flags")
    flags = struct.unpack_from(order + "I", data, start)[0]
    kind, size, start, at = _tag(data, at, order)
    if kind != MI_INT32 or size % 4 or not 8 <= size <= 4 * 32:
        raise AnalysisError("a variable with malformed dimensions")
    dims = struct.unpack_from(f"{order}{size // 4}i", data, start)
    kind, size, start, at = _tag(data, at, order)
    name = data[start:start + size].decode("latin-1") if kind == MI_INT8 else ""
    values = 1
    for d in dims:
        values *= max(d, 0)
    return name, flags & 0xFF, values, bool(flags & 0x800)


def _mat5_groups(path: Path, head: bytes, max_values: int | None) -> dict[str, _Group]:
    """The signals and scalars of a MAT v5 file, its sizes checked first (see read_signal)."""
    source = path.name
    if len(head) < 128:
        raise AnalysisError(f"cannot read {source}: not a MAT file (shorter than its 128-byte header)")
    order = {b"IM": "<", b"MI": ">"}.get(head[126:128])
    if order is None or struct.unpack_from(order + "H", head, 124)[0] != 0x0100:
        raise AnalysisError(f"cannot read {source}: not a MAT file of version 5 or 7.3")
    size = path.stat().st_size
    declared, decompressed = 0, 0
    budget = None if max_values is None else 8 * max_values + (1 << 20)
    with open(path, "rb") as handle:
        position = 128
        while position + 8 <= size:
            handle.seek(position)
            mdtype, nbytes = struct.unpack(order + "II", handle.read(8))
            if position + 8 + nbytes > size:
                raise AnalysisError(f"cannot read {source}: truncated (a variable runs past the end of the file)")
            if mdtype == MI_COMPRESSED:
                name, cls, values, complex_ = _compressed_header(handle, nbytes, order, source)
            elif mdtype == MI_MATRIX:
                handle.seek(position)
                name, cls, values, complex_ = _matrix_header(handle.read(min(8 + nbytes, 1024)), order)
            else:
                raise AnalysisError(f"cannot read {source}: an element of type {mdtype} where a variable belongs")
            declared += values if cls in NUMERIC_CLASSES else 1
            if max_values is not None and declared > max_values:
                raise AnalysisError(f"{source} holds at least {declared} values (as its variables declare "
                                    f"them); the limit is {max_values}")
            if mdtype == MI_COMPRESSED:
                limit = None
                if cls in NUMERIC_CLASSES:  # what it declares, at most 8 bytes a value (16 if complex)
                    limit = values * 8 * (2 if complex_ else 1) + MATRIX_SLACK
                if budget is not None:
                    limit = budget - decompressed if limit is None else min(limit, budget - decompressed)
                handle.seek(position + 8)
                decompressed += _inflated_size(handle, nbytes, limit, name, source)
            position += 8 + nbytes
    if position == 128:
        raise AnalysisError(f"{source} holds no variables")
    from scipy.io import loadmat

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
    if max_values is not None and values > max_values:
        raise AnalysisError(f"{source} holds {values} values; the limit is {max_values}")
    return groups


def _compressed_header(handle, nbytes: int, order: str, source: str) -> tuple[str, int, int, bool]:
    """The header of a compressed variable, decompressing no more than its first kilobytes."""
    inflater = zlib.decompressobj()
    data, left = b"", nbytes
    while len(data) < 1024 and left > 0 and not inflater.eof:
        block = handle.read(min(left, 4096))
        if not block:
            break
        left -= len(block)
        data += inflater.decompress(inflater.unconsumed_tail + block, 1024 - len(data))
    try:
        return _matrix_header(data, order)
    except struct.error:
        raise AnalysisError(f"cannot read {source}: a compressed variable too short to hold its header") from None


def _inflated_size(handle, nbytes: int, limit: int | None, name: str, source: str) -> int:
    """The decompressed size of the zlib stream of ``nbytes`` at the handle, refused (without
    holding it) as soon as it passes ``limit``."""
    inflater, total, left = zlib.decompressobj(), 0, nbytes
    piece = 1 << 20
    while left > 0 and not inflater.eof:
        block = handle.read(min(left, 1 << 16))
        if not block:
            break
        left -= len(block)
        pending = block
        while pending and not inflater.eof:
            try:
                total += len(inflater.decompress(pending, piece))
            except zlib.error as exc:
                raise AnalysisError(f"cannot read {source}: variable {name!r} is damaged ({exc})") from None
            pending = inflater.unconsumed_tail
            if limit is not None and total > limit:
                raise AnalysisError(f"{source}: variable {name!r} decompresses to more than its declared "
                                    f"size or the limit ({limit} bytes)")
    return total


# MAT v7.3: HDF5 with a 512-byte MATLAB header; MATLAB writes arrays transposed (an n x 1 column
# is a 1 x n dataset) and a struct as a group with the attribute MATLAB_class = "struct".
H5_FILTERS = {1: "deflate", 2: "shuffle", 3: "fletcher32"}
MATLAB_SKIPPED = {"char", "cell", "logical", "function_handle", "struct"}


def _mat73_groups(path: Path, max_values: int | None) -> dict[str, _Group]:
    import h5py

    source = path.name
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

        f.visititems(visit)
        declared = sum(int(item.size) for _, item in datasets)
        if max_values is not None and declared > max_values:
            raise AnalysisError(f"{source} holds {declared} values; the limit is {max_values}")
        for name, item in datasets:
            _check_chunks(item, name, source)
        for name, item in datasets:
            prefix, _, short = name.rpartition("/")
            full = f"{prefix.replace('/', '.')}.{short}" if prefix else short
            _classify(full, item[()], groups.setdefault(prefix.replace("/", "."), _Group({}, {})))
    return groups


def _check_chunks(item, name: str, source: str) -> None:
    """Refuse a dataset whose filters are not deflate, shuffle or fletcher32, or one of whose
    chunks would inflate beyond the chunk's size (HDF5 would grow its buffer to hold it)."""
    plist = item.id.get_create_plist()
    filters = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
    unknown = [code for code in filters if code not in H5_FILTERS]
    if unknown:
        raise AnalysisError(f"cannot read {source}: {name} uses HDF5 filter {unknown[0]} (deflate, shuffle "
                            f"and fletcher32 are read)")
    if 1 not in filters or item.chunks is None:
        return
    deflate = filters.index(1)
    chunk_bytes = int(np.prod(item.chunks)) * item.dtype.itemsize
    offsets = []
    try:
        item.id.chunk_iter(lambda info: offsets.append(info.chunk_offset))
    except (AttributeError, RuntimeError, NotImplementedError):
        offsets = [item.id.get_chunk_info(i).chunk_offset for i in range(item.id.get_num_chunks())]
    for offset in offsets:
        mask, raw = item.id.read_direct_chunk(offset)
        if mask & (1 << deflate):
            continue  # stored without deflate: as large as it is
        inflater, total, pending = zlib.decompressobj(), 0, raw
        while pending and not inflater.eof:
            total += len(inflater.decompress(pending, 1 << 20))
            pending = inflater.unconsumed_tail
            if total > chunk_bytes:
                raise AnalysisError(f"{source}: {name} has a chunk that decompresses beyond its size "
                                    f"({chunk_bytes} bytes)")
