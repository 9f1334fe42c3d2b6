"""What a measured file holds, found without parsing it: the format's headers and a streaming scan.

An upload is inspected here before anything else happens to it.  The API does only this (it
answers within a second whatever the file holds), and the worker does it again before the full
parse of :mod:`app.analysis.readers`, so that both refuse the same files for the same reasons:

- delimited text: its lines (LF, CR or CRLF) and their longest, counted by a scan over blocks; its
  columns from the first lines;
- NPZ: the number of entries, from the zip's end record, before its directory is read; then each
  array's header (shape and type) and the small JSON ``metadata``;
- WAV: the RIFF chunks' headers (channels, rate, sample width, the data's declared size against
  the file's);
- MAT v5: each top-level variable's tag and header (decompressing a kilobyte of each); MAT v7.3:
  the HDF5 objects, at most ``entries`` of them.

Everything a file declares is bounded by :class:`ReadLimits` (documented settings of the service)
before it is believed.  Every failure is an :class:`~app.analysis.analyze.AnalysisError`.
"""

from __future__ import annotations

import json
import math
import re
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.analysis.analyze import AnalysisError

TEXT_SUFFIXES = (".csv", ".txt", ".tsv", ".dat")
FORMATS = "delimited text (CSV, TSV, TXT, DAT), NPZ, WAV or MAT"
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
HDF5_OFFSETS = (0, 512, 1024, 2048)  # where HDF5 looks for its superblock (MAT v7.3: after 512 bytes)
MIN_SIGNAL = 16  # samples: a shorter vector is not a signal (nor a scalar)
MAX_CHANNELS = 64  # a matrix with at most this many rows or columns holds one channel in each
TEXT_HEAD = 1 << 16  # bytes of a text file its layout (separator, header, columns) is told from
SCAN_BLOCK = 1 << 20
MAX_METADATA_BYTES = 1 << 20  # an NPZ's metadata JSON (a simulation's is a few kilobytes)

# Scalars of a MAT file (or of the struct beside the signal) that give the sample rate or the
# speed, by name (case-insensitive).  A bare "speed" is not taken: its unit is anyone's guess.
RATE_NAMES = {"sr", "fs", "sample_rate", "samplerate", "sampling_rate", "sampling_frequency", "fsample", "fsamp"}
SPEED_HZ_NAMES = {"rate", "shaft_rate", "speed_hz", "shaft_hz", "shaft_speed_hz", "rotation_hz"}
SPEED_RPM_NAMES = {"rpm", "speed_rpm", "shaft_rpm", "shaft_speed_rpm"}  # and any name ending in RPM (CWRU)
NPZ_RESERVED = ("scenario", "metadata")  # the JSON documents of a signals file, not channels


@dataclass(frozen=True)
class ReadLimits:
    """What a measured file may declare (the service's BENCH_MAX_UPLOAD_* settings).

    values : int
        Values of the whole file (every column, entry or variable), as declared.
    entries : int
        NPZ entries, MAT variables or HDF5 objects, WAV chunks.
    columns : int
        Columns of delimited text, channels of a WAV file.
    line_bytes : int
        Bytes of the longest line of delimited text.
    """

    values: int | None = None
    entries: int = 1024
    columns: int = 256
    line_bytes: int = 1 << 16


@dataclass
class Structure:
    """What a file holds, as its headers declare it.

    ``channels`` maps each numeric column, entry or variable (``time`` and ``omega`` included) to
    its samples where the file's every one is known (None: a MAT file with structs, cells or
    objects, known only once parsed); ``has_rate`` and
    ``has_speed`` say whether it stores a sample rate and a speed (None: cannot tell without
    parsing).
    """

    kind: str
    values: int
    channels: dict[str, int] | None = field(default_factory=dict)
    has_rate: bool | None = None
    has_speed: bool | None = None
    rate: float | None = None  # the stored sample rate, where the header gives it (WAV, NPZ metadata)


def file_kind(path: Path) -> str:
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
    if head.startswith(b"MATLAB") or hdf5_offset(head) is not None:
        return "mat"
    if head and b"\0" not in head[:1024]:
        return "text"  # e.g. the IMS set's files, named by their date
    raise AnalysisError(f"{path.name}: unknown format {suffix!r} ({FORMATS})")


def hdf5_offset(head: bytes) -> int | None:
    return next((o for o in HDF5_OFFSETS if head[o:o + 8] == HDF5_SIGNATURE), None)


def inspect(path: str | Path, limits: ReadLimits = ReadLimits()) -> Structure:
    """The structure of a delimited text, NPZ, WAV or MAT file, each declared size checked against
    ``limits`` before it is believed; nothing is parsed, decompressed or converted beyond headers.

    Raises
    ------
    AnalysisError
        An unknown or damaged format, or a file over ``limits``: the message names the file and
        the limit.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "rig.csv"
    >>> _ = path.write_text("time,acc\\n" + "".join(f"{i / 1000},{i % 7}\\n" for i in range(100)))
    >>> s = inspect(path)
    >>> s.kind, s.values, s.channels, s.has_rate, s.has_speed
    ('text', 200, {'acc': 100}, True, False)
    """
    path = Path(path)
    kind = file_kind(path)
    try:
        if kind == "text":
            return _text(path, limits)
        if kind == "npz":
            return _npz(path, limits)
        if kind == "wav":
            return _wav(path, limits)
        return _mat(path, limits)
    except AnalysisError:
        raise
    except Exception as exc:  # zipfile, numpy, h5py raise many kinds for a damaged file; none passes as such
        message = " ".join(str(exc).replace(str(path), path.name).split()) or type(exc).__name__
        raise AnalysisError(f"cannot read {path.name}: {message}") from None


def _over(source: str, what: str, count: int, limit: int | None) -> None:
    if limit is not None and count > limit:
        raise AnalysisError(f"{source} holds {count} {what}; the limit is {limit}")


# --- delimited text ---------------------------------------------------------------------------

@dataclass(frozen=True)
class TextLayout:
    """How a delimited text is laid out, from its first lines."""

    encoding: str
    separator: str | None  # tab, semicolon, comma, or None for whitespace
    decimal_comma: bool
    header: list[str] | None  # the header row's fields, None without one
    header_line: int  # lines before the data (the header and what precedes it), 0 without a header
    columns: int
    rows: tuple[tuple[str, ...], ...] = ()  # the fields of the first data rows (up to 40)


def is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def split_fields(line: str, separator: str | None) -> list[str]:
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


def text_layout(path: Path) -> TextLayout:
    """The layout of a delimited text, told from its first TEXT_HEAD bytes."""
    source = path.name
    with open(path, "rb") as handle:
        head = handle.read(TEXT_HEAD)
    if b"\0" in head:
        raise AnalysisError(f"cannot read {source}: binary data, not delimited text")
    try:  # UTF-8 (a character cut at the end of the head aside), else Latin-1, which reads any byte
        head[:-4 if len(head) == TEXT_HEAD else None].decode("utf-8")
        encoding = "utf-8-sig"
    except UnicodeDecodeError:
        encoding = "latin-1"
    raw = head.decode(encoding, errors="replace").lstrip("\ufeff").splitlines()[:200]
    if len(head) == TEXT_HEAD and len(raw) > 1:
        raw = raw[:-1]  # the last one may be cut
    meaningful = [i for i, line in enumerate(raw) if line.strip() and not line.lstrip().startswith("#")]
    lines = [raw[i] for i in meaningful[:41]]
    if not lines:
        raise AnalysisError(f"{source} is empty")
    separator, decimal_comma = _sniff(lines)
    first = split_fields(lines[0], separator)
    header = any(f and not is_number(f.replace(",", ".") if decimal_comma else f) for f in first)
    columns = len(split_fields(lines[1] if header and len(lines) > 1 else lines[0], separator))
    rows = tuple(tuple(split_fields(line, separator)) for line in lines[1 if header else 0:])
    return TextLayout(encoding, separator, decimal_comma, first if header else None,
                      meaningful[0] + 1 if header else 0, max(columns, len(first)), rows)


def scan_lines(path: Path) -> tuple[int, int]:
    """(lines, bytes of the longest) of a text, lines ended by LF, CR or CRLF (and a last one
    without an end), by a scan over blocks: nothing of it is held but one block."""
    lines, longest, run = 0, 0, 0  # run: bytes of the line still open at the end of the last block
    previous = b""
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(SCAN_BLOCK), b""):
            lines += block.count(b"\n") + block.count(b"\r") - block.count(b"\r\n")
            if previous == b"\r" and block.startswith(b"\n"):
                lines -= 1  # a CRLF across two blocks
            data = np.frombuffer(block, dtype=np.uint8)
            ends = np.flatnonzero((data == 10) | (data == 13))
            if ends.size == 0:
                run += len(block)
            else:
                gaps = np.diff(ends) - 1
                longest = max(longest, run + int(ends[0]), int(gaps.max()) if gaps.size else 0)
                run = len(block) - int(ends[-1]) - 1
            longest = max(longest, run)
            previous = block[-1:]
    return lines + (previous not in (b"\n", b"\r", b"")), longest


def _text(path: Path, limits: ReadLimits) -> Structure:
    source = path.name
    layout = text_layout(path)
    _over(source, "columns", layout.columns, limits.columns)
    lines, longest = scan_lines(path)
    if longest > limits.line_bytes:
        raise AnalysisError(f"{source} has a line of {longest} bytes; the limit is {limits.line_bytes}")
    values = lines * layout.columns
    _over(source, "values", values, limits.values)
    rows = lines - layout.header_line
    if rows < MIN_SIGNAL:
        raise AnalysisError(f"{source} holds {max(rows, 0)} rows: a signal needs at least {MIN_SIGNAL} samples")
    names = text_names(layout)
    lowered = [n.lower() for n in names]
    return Structure("text", values, {n: rows for n in names}, has_rate="time" in lowered, has_speed="omega" in lowered,
                     rate=_head_rate(layout, lowered.index("time")) if "time" in lowered else None)


def _head_rate(layout: TextLayout, column: int) -> float | None:
    """The sample rate the time column's first rows give (the parse takes all of them)."""
    try:
        times = [float(row[column].replace(",", ".") if layout.decimal_comma else row[column]) for row in layout.rows]
    except (ValueError, IndexError):
        return None  # the parse will say which line is wrong
    steps = np.diff(times)
    step = float(np.median(steps)) if steps.size else 0.0
    return 1.0 / step if step > 0 and math.isfinite(step) else None


def text_names(layout: TextLayout) -> list[str]:
    """The columns' names: the header's (``column i`` where a field is empty), else ``column i``;
    repeated names numbered."""
    names = [f or f"column {i}" for i, f in enumerate(layout.header)] if layout.header else []
    names += [f"column {i}" for i in range(len(names), layout.columns)]
    if len(set(names)) < len(names):
        seen: set[str] = set()
        unique = []
        for i, n in enumerate(names):
            unique.append(f"{n} ({i})" if n in seen else n)
            seen.add(n)
        names = unique
    return names


# --- NPZ --------------------------------------------------------------------------------------

EOCD = b"PK\x05\x06"
ZIP64_LOCATOR = b"PK\x06\x07"


def zip_entries(path: Path) -> int:
    """The entries a zip declares in its end record (zip64's where it has one), read from the
    file's last 64 kB before zipfile reads its directory."""
    size = path.stat().st_size
    with open(path, "rb") as handle:
        handle.seek(max(0, size - (1 << 16) - 22))
        tail = handle.read()
    at = tail.rfind(EOCD)
    if at < 0 or at + 22 > len(tail):
        raise AnalysisError(f"cannot read {path.name}: not an NPZ (zip) file: no end of central directory")
    entries = struct.unpack_from("<H", tail, at + 10)[0]
    locator = tail.rfind(ZIP64_LOCATOR, 0, at)
    if entries == 0xFFFF and locator >= 0:
        offset = struct.unpack_from("<Q", tail, locator + 8)[0]
        with open(path, "rb") as handle:
            handle.seek(offset)
            record = handle.read(56)
        if len(record) < 56 or not record.startswith(b"PK\x06\x06"):
            raise AnalysisError(f"cannot read {path.name}: a damaged zip64 end record")
        entries = struct.unpack_from("<Q", record, 32)[0]
    return entries


def _npz(path: Path, limits: ReadLimits) -> Structure:
    import zipfile

    source = path.name
    _over(source, "entries", zip_entries(path), limits.entries)
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile as exc:
        raise AnalysisError(f"cannot read {source}: not an NPZ (zip) file: {exc}") from None
    values = 0
    metadata: dict = {}
    with archive:
        infos = archive.infolist()
        _over(source, "entries", len(infos), limits.entries)
        numeric: dict[str, int] = {}
        for info in infos:
            if not info.filename.endswith(".npy") or info.is_dir():
                raise AnalysisError(f"cannot read {source}: entry {info.filename[:100]!r} is not an array (.npy)")
            name = info.filename[:-4]
            shape, dtype = _npy_header(archive, info, source)
            count = math.prod(shape)
            if name in NPZ_RESERVED:
                if name == "metadata":
                    metadata = _metadata(archive, info, dtype, count, source)
                continue
            if dtype.kind in "iuf":
                values += count
                _over(source, "values", values, limits.values)
                numeric[name] = count
            elif name.lower() in ("time", "omega"):
                raise AnalysisError(f"{source}: its {name} is not numeric ({dtype})")
        if not any(c >= MIN_SIGNAL for n, c in numeric.items() if n.lower() not in ("time", "omega")):
            raise AnalysisError(f"{source} holds no signal (a numeric array of at least {MIN_SIGNAL} values)")
    rate = metadata.get("sample_rate")
    if rate is not None and (isinstance(rate, bool) or not isinstance(rate, (int, float))
                             or not math.isfinite(rate) or rate <= 0):
        raise AnalysisError(f"{source}: its metadata's sample_rate {str(rate)[:40]} is not a positive number")
    lowered = [n.lower() for n in numeric]
    return Structure("npz", values, numeric, has_rate=rate is not None or "time" in lowered,
                     has_speed="omega" in lowered, rate=None if rate is None else float(rate))


def _npy_header(archive, info, source: str) -> tuple[tuple[int, ...], np.dtype]:
    """An entry's shape and type, from its header (the first bytes decompressed), checked against
    the entry's declared size."""
    with archive.open(info) as entry:
        try:
            version = np.lib.format.read_magic(entry)
            if version not in ((1, 0), (2, 0)):
                raise AnalysisError(f"{source}: {info.filename} is NPY format {version}, not read here")
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = read(entry)
        except AnalysisError:
            raise
        except Exception as exc:  # numpy's header parser raises ValueError, SyntaxError, TypeError
            raise AnalysisError(f"cannot read {source}: {info.filename} has a damaged header ({exc})") from None
    if dtype.hasobject:
        raise AnalysisError(f"{source}: {info.filename} is an object array, not a signal")
    if math.prod(shape) * dtype.itemsize > info.file_size:
        raise AnalysisError(f"{source}: {info.filename} declares {math.prod(shape) * dtype.itemsize} bytes; "
                            f"the entry holds {info.file_size}")
    return tuple(shape), dtype


def _metadata(archive, info, dtype: np.dtype, count: int, source: str) -> dict:
    """An NPZ's metadata: a JSON object in a string array of one element, at most a megabyte."""
    if dtype.kind not in "US" or count != 1 or info.file_size > MAX_METADATA_BYTES:
        raise AnalysisError(f"{source}: its metadata is not one JSON string of at most {MAX_METADATA_BYTES} bytes")
    with archive.open(info) as entry:
        text = str(np.lib.format.read_array(entry, allow_pickle=False))
    try:
        document = json.loads(text, parse_constant=lambda name: None)  # Infinity, NaN: no number
    except ValueError:
        raise AnalysisError(f"{source}: its metadata is not JSON") from None
    if not isinstance(document, dict):
        raise AnalysisError(f"{source}: its metadata is a JSON {type(document).__name__}, not an object")
    if "sample_rate" in document and document["sample_rate"] is None:
        raise AnalysisError(f"{source}: its metadata's sample_rate is not a finite number")
    return document


# --- WAV --------------------------------------------------------------------------------------

WAV_FORMATS = {1: "PCM", 3: "IEEE float", 0xFFFE: "extensible"}
WAV_BITS = (8, 16, 24, 32, 64)


def _wav(path: Path, limits: ReadLimits) -> Structure:
    source = path.name
    size = path.stat().st_size
    with open(path, "rb") as handle:
        head = handle.read(12)
        if len(head) < 12 or head[:4] not in (b"RIFF", b"RIFX") or head[8:12] != b"WAVE":
            raise AnalysisError(f"cannot read {source}: not a WAV file (no RIFF/WAVE header)")
        order = "<" if head[:4] == b"RIFF" else ">"
        fmt, data, chunks, position = None, None, 0, 12
        while position + 8 <= size and data is None:
            chunks += 1
            _over(source, "chunks", chunks, limits.entries)
            handle.seek(position)
            chunk_id, chunk_size = struct.unpack(order + "4sI", handle.read(8))
            if chunk_id == b"fmt ":
                fmt = handle.read(min(chunk_size, 40))
            elif chunk_id == b"data":
                data = (position + 8, chunk_size)
            position += 8 + chunk_size + (chunk_size & 1)
    if fmt is None or len(fmt) < 16:
        raise AnalysisError(f"cannot read {source}: a WAV file without its format chunk before the data")
    tag, channels, rate, _, _, bits = struct.unpack_from(order + "HHIIHH", fmt)
    if tag not in WAV_FORMATS:
        raise AnalysisError(f"cannot read {source}: WAV format {tag} ({', '.join(WAV_FORMATS.values())} are read)")
    if channels == 0:
        raise AnalysisError(f"cannot read {source}: its header declares 0 channels")
    _over(source, "channels", channels, limits.columns)
    if bits not in WAV_BITS:
        raise AnalysisError(f"cannot read {source}: {bits}-bit samples ({', '.join(map(str, WAV_BITS))} are read)")
    if data is None:
        raise AnalysisError(f"cannot read {source}: a WAV file without a data chunk")
    start, declared = data
    if start + declared > size:
        raise AnalysisError(f"cannot read {source}: its header declares {declared} bytes of data; the file holds "
                            f"{size - start}")
    frames = declared // (channels * bits // 8)
    _over(source, "values", frames * channels, limits.values)
    if frames < MIN_SIGNAL:
        raise AnalysisError(f"{source} holds {frames} samples: a signal needs at least {MIN_SIGNAL}")
    return Structure("wav", frames * channels, {f"channel {i}": frames for i in range(channels)},
                     has_rate=rate > 0, has_speed=False, rate=float(rate) if rate > 0 else None)


# --- MAT --------------------------------------------------------------------------------------

# MAT v5: the data elements (level 5 MAT-file format).  A top-level element is a matrix
# (miMATRIX), possibly compressed (miCOMPRESSED: a zlib stream of one miMATRIX element).
MI_INT8, MI_INT32, MI_UINT32, MI_MATRIX, MI_COMPRESSED = 1, 5, 6, 14, 15
NUMERIC_CLASSES = {4: 2, 6: 8, 7: 4, 8: 1, 9: 1, 10: 2, 11: 2, 12: 4, 13: 4, 14: 8, 15: 8}  # class: bytes
OPAQUE_CLASSES = {1, 2, 3, 5, 16, 17}  # cell, struct, object, sparse, function, opaque: fields unknown here


@dataclass(frozen=True)
class MatVariable:
    """A MAT v5 variable as its header declares it: where its element starts and ends."""

    name: str
    cls: int
    values: int
    complex: bool
    compressed: bool
    start: int  # the element's tag
    nbytes: int  # after the tag
    dims: tuple[int, ...]


def _tag(data: bytes, at: int, order: str) -> tuple[int, int, int, int]:
    """(type, bytes, offset of the data, offset of the next element) of the element at ``at``:
    a full tag (8 bytes, the data padded to 8) or a small one (4 bytes, at most 4 of data)."""
    first, second = struct.unpack_from(order + "II", data, at)
    if first >> 16:
        return first & 0xFFFF, first >> 16, at + 4, at + 8
    return first, second, at + 8, at + 8 + (second + 7) // 8 * 8


def _matrix_header(data: bytes, order: str) -> tuple[str, int, tuple[int, ...], bool]:
    """(name, class, dims, complex) of a miMATRIX element from its first bytes."""
    mdtype, size, at, _ = _tag(data, 0, order)
    if mdtype != MI_MATRIX:
        raise AnalysisError(f"a variable of unknown type {mdtype}")
    if size == 0:
        return "", 0, (0,), False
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
    return name, flags & 0xFF, tuple(dims), bool(flags & 0x800)


def _compressed_header(handle, nbytes: int, order: str, source: str) -> tuple[str, int, tuple[int, ...], bool]:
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


def mat5_variables(path: Path, limits: ReadLimits) -> list[MatVariable]:
    """The top-level variables of a MAT v5 file from their headers, at most ``limits.entries`` of
    them and ``limits.values`` values declared in all."""
    source = path.name
    size = path.stat().st_size
    with open(path, "rb") as handle:
        head = handle.read(128)
        if len(head) < 128:
            raise AnalysisError(f"cannot read {source}: not a MAT file (shorter than its 128-byte header)")
        order = {b"IM": "<", b"MI": ">"}.get(head[126:128])
        if order is None or struct.unpack_from(order + "H", head, 124)[0] != 0x0100:
            raise AnalysisError(f"cannot read {source}: not a MAT file of version 5 or 7.3")
        variables: list[MatVariable] = []
        declared, position = 0, 128
        while position + 8 <= size:
            _over(source, "variables", len(variables) + 1, limits.entries)
            handle.seek(position)
            mdtype, nbytes = struct.unpack(order + "II", handle.read(8))
            if position + 8 + nbytes > size:
                raise AnalysisError(f"cannot read {source}: truncated (a variable runs past the end of the file)")
            if mdtype == MI_COMPRESSED:
                name, cls, dims, complex_ = _compressed_header(handle, nbytes, order, source)
            elif mdtype == MI_MATRIX:
                handle.seek(position)
                name, cls, dims, complex_ = _matrix_header(handle.read(min(8 + nbytes, 1024)), order)
            else:
                raise AnalysisError(f"cannot read {source}: an element of type {mdtype} where a variable belongs")
            values = math.prod(max(d, 0) for d in dims)
            declared += values if cls in NUMERIC_CLASSES else 1
            if limits.values is not None and declared > limits.values:
                raise AnalysisError(f"{source} holds at least {declared} values (as its variables declare "
                                    f"them); the limit is {limits.values}")
            variables.append(MatVariable(name, cls, values, complex_, mdtype == MI_COMPRESSED, position, nbytes, dims))
            position += 8 + nbytes
    if not variables:
        raise AnalysisError(f"{source} holds no variables")
    return variables


def _mat(path: Path, limits: ReadLimits) -> Structure:
    source = path.name
    with open(path, "rb") as handle:
        head = handle.read(2056)
    if not head:
        raise AnalysisError(f"{source} is empty")
    if hdf5_offset(head) is not None:
        return _mat73(path, limits)
    if head.startswith(b"MATLAB 7.3"):
        raise AnalysisError(f"cannot read {source}: a MAT 7.3 file without its HDF5 part (truncated?)")
    variables = mat5_variables(path, limits)
    _check_inflation(path, variables, limits)
    channels: dict[str, int] = {}
    scalars: list[str] = []
    complete = True
    for v in variables:
        if v.cls in OPAQUE_CLASSES:
            complete = False  # a struct's or cell's contents are known once parsed
        elif v.cls in NUMERIC_CLASSES and not v.complex:
            _file_array(v.name, v.dims, channels, scalars)
    return _mat_structure(source, sum(v.values for v in variables if v.cls in NUMERIC_CLASSES), channels, scalars,
                          complete)


def _file_array(name: str, dims: tuple[int, ...], channels: dict[str, int], scalars: list[str]) -> None:
    """File an array (by its dims) as a scalar, a signal, or the columns of a matrix, as the
    reader will (:func:`app.analysis.readers._classify`)."""
    size = math.prod(dims)
    if size == 1:
        scalars.append(name.rsplit(".", 1)[-1])
        return
    shape = [n for n in dims if n != 1]
    if len(shape) == 1 and shape[0] >= MIN_SIGNAL:
        channels[name] = shape[0]
    elif len(shape) == 2 and min(shape) <= MAX_CHANNELS and max(shape) >= MIN_SIGNAL:
        for i in range(min(shape)):
            channels[f"{name}[{i}]"] = max(shape)


def _mat_structure(source: str, values: int, channels: dict[str, int], scalars: list[str],
                   complete: bool) -> Structure:
    lowered = [s.lower() for s in scalars]
    has_rate = any(s in RATE_NAMES for s in lowered)
    has_speed = any(s in SPEED_HZ_NAMES or s in SPEED_RPM_NAMES or s.endswith("rpm") for s in lowered)
    if complete and not channels:
        raise AnalysisError(f"{source} holds no signal (a numeric vector of at least {MIN_SIGNAL} values)")
    return Structure("mat", values, channels if complete else None, has_rate=True if has_rate else (False if complete
                     else None), has_speed=True if has_speed else (False if complete else None))


MATRIX_SLACK = 1024  # bytes a matrix element takes beyond its values: tags, flags, dims, name, padding


def _check_inflation(path: Path, variables: list[MatVariable], limits: ReadLimits) -> None:
    """Refuse a compressed variable that inflates beyond what it declares (or, for a struct or
    cell, beyond the file's budget of values), by inflating it in pieces that are not kept."""
    decompressed = 0
    budget = None if limits.values is None else 8 * limits.values + (1 << 20)
    with open(path, "rb") as handle:
        for v in variables:
            if not v.compressed:
                continue
            limit = None
            if v.cls in NUMERIC_CLASSES:  # what it declares, at most 8 bytes a value (16 if complex)
                limit = v.values * 8 * (2 if v.complex else 1) + MATRIX_SLACK
            if budget is not None:
                limit = budget - decompressed if limit is None else min(limit, budget - decompressed)
            handle.seek(v.start + 8)
            decompressed += _inflated_size(handle, v.nbytes, limit, v.name, path.name)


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
MATLAB_SKIPPED = {"char", "cell", "logical", "function_handle", "struct"}
H5_FILTERS = {1: "deflate", 2: "shuffle", 3: "fletcher32"}


def _mat73(path: Path, limits: ReadLimits) -> Structure:
    """A MAT v7.3 (HDF5) file's datasets by their names and shapes, at most ``limits.entries``
    objects visited."""
    import h5py

    source = path.name
    channels: dict[str, int] = {}
    scalars: list[str] = []
    values = objects = 0
    datasets = []
    with h5py.File(path, "r") as f:
        def visit(name: str, item) -> bool | None:
            nonlocal values, objects
            objects += 1
            if objects > limits.entries:
                return True  # stops the visit
            if any(part.startswith("#") for part in name.split("/")) or not isinstance(item, h5py.Dataset):
                return None
            kind = item.attrs.get("MATLAB_class", b"")
            kind = kind.decode() if isinstance(kind, bytes) else str(kind)
            if kind in MATLAB_SKIPPED or "MATLAB_empty" in item.attrs or item.dtype.kind not in "iuf":
                return None
            values += int(item.size)
            datasets.append((name, item))
            prefix, _, short = name.rpartition("/")
            _file_array(f"{prefix.replace('/', '.')}.{short}" if prefix else short, tuple(item.shape), channels, scalars)
            return None

        f.visititems(visit)
        _over(source, "HDF5 objects", objects, limits.entries)
        _over(source, "values", values, limits.values)
        for name, item in datasets:
            _check_chunks(item, name, source)
    return _mat_structure(source, values, channels, scalars, complete=True)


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


CWRU_CHANNEL = re.compile(r"^(X\d+)_(DE|FE|BA)_time$", re.IGNORECASE)
