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
import zlib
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
    An entry that deflate would shrink by less than a tenth is stored as it is
    (:func:`_compresses`).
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
            values = np.asanyarray(values)
            entry_info = zipfile.ZipInfo(f"{name}.npy")
            entry_info.compress_type = zipfile.ZIP_DEFLATED if _compresses(values, level) else zipfile.ZIP_STORED
            # An entry opened by its ZipInfo takes the level from it, not from the archive (the
            # attribute is public from Python 3.13, private before).
            setattr(entry_info, "compress_level" if hasattr(entry_info, "compress_level") else "_compresslevel",
                    level)
            with archive.open(entry_info, "w", force_zip64=True) as entry:
                np.lib.format.write_array(entry, values, allow_pickle=False)


# What _compresses tries.  16 kB judge as 64 kB did on every channel of the bench (the ratios
# differ by about 1 %, far from the 10 % that decides) and cost a quarter: at 64 kB the trial was
# half of a job's packing time.
SAMPLE_BYTES = 16384
MIN_SAVING = 0.1  # of an entry's bytes: below this, deflate costs more time than it saves space


def _compresses(values: np.ndarray, level: int) -> bool:
    """Whether deflate saves at least MIN_SAVING of ``values``, judged on its first SAMPLE_BYTES.

    A vibration channel in float32 deflates by 6-7 % (its mantissas are noise) and took three
    quarters of a job's packing time; a constant or smooth channel deflates to a few per cent.
    """
    if values.dtype.kind not in "fiu" or not values.flags.c_contiguous:
        return True
    sample = values.reshape(-1).view(np.uint8)[:SAMPLE_BYTES].tobytes()
    return len(sample) < 1024 or len(zlib.compress(sample, level)) <= (1 - MIN_SAVING) * len(sample)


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


class SignalsFileError(ValueError):
    """A file that is not a signals file, or one larger than the reader allows; the message says why."""


def _members(archive: zipfile.ZipFile, max_bytes: int | None) -> dict[str, zipfile.ZipInfo]:
    """The ``.npy`` entries by name, their declared sizes checked against ``max_bytes`` in total
    before anything is decompressed (a zip's entries cannot decompress beyond their declared size:
    zipfile stops there)."""
    members = {}
    for info in archive.infolist():
        if not info.filename.endswith(".npy") or info.is_dir():
            raise SignalsFileError(f"unexpected entry {info.filename[:100]!r}: a signals file holds .npy arrays only")
        members[info.filename[:-4]] = info
    declared = sum(info.file_size for info in members.values())
    if max_bytes is not None and declared > max_bytes:
        raise SignalsFileError(f"the arrays would take {declared} bytes uncompressed; the limit is {max_bytes}")
    return members


def _array(archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> np.ndarray:
    """One entry, its header checked against the entry's declared size before the data is read."""
    with archive.open(info) as entry:
        version = np.lib.format.read_magic(entry)
        if version not in ((1, 0), (2, 0)):
            raise SignalsFileError(f"{info.filename}: NPY format version {version} is not read here")
        header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, fortran, dtype = header(entry)
        if dtype.hasobject:
            raise SignalsFileError(f"{info.filename}: object arrays are not signals")
        size = int(np.prod(shape, dtype=object)) * dtype.itemsize
        if size > info.file_size:  # the header claims more data than the entry holds
            raise SignalsFileError(f"{info.filename}: its header declares {size} bytes, the entry holds "
                                   f"{info.file_size}")
        data = bytearray(size)  # writable, as np.load's arrays are
        got = entry.readinto(data)  # type: ignore[attr-defined]  # ZipFile.open's ZipExtFile has it
        if got != size:
            raise SignalsFileError(f"{info.filename}: truncated ({got} of {size} bytes)")
    return np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C")


def read(source: bytes | str | Path, channels: list[str] | None = None, max_bytes: int | None = None) -> SignalsFile:
    """Read a signals file (its bytes or a path); ``channels`` selects some (default: all).

    ``max_bytes`` bounds what the arrays may take uncompressed, checked from the archive's
    directory and each array's header before any data is decompressed: an upload is refused
    before it costs memory.

    Raises KeyError naming a requested channel the file does not hold, SignalsFileError for a file
    that is not a signals file (not a zip, an entry that is not an array, a lying header) or
    larger than ``max_bytes``.
    """
    try:
        archive = zipfile.ZipFile(io.BytesIO(source) if isinstance(source, bytes) else source)
    except (zipfile.BadZipFile, OSError) as exc:
        raise SignalsFileError(f"not an NPZ (zip) file: {exc}") from None
    with archive:
        members = _members(archive, max_bytes)
        available = [k for k in members if k not in RESERVED]
        wanted = available if channels is None else list(channels)
        missing = [c for c in wanted if c not in available]
        if missing:
            raise KeyError(", ".join(missing))
        try:
            texts = {k: str(_array(archive, members[k])) if k in members else "{}" for k in RESERVED}
            data = {c: _array(archive, members[c]) for c in wanted}
            documents = {k: json.loads(texts[k]) for k in RESERVED}
        except SignalsFileError:
            raise
        except (ValueError, zipfile.BadZipFile, EOFError, OSError) as exc:  # a corrupt entry or header
            raise SignalsFileError(f"not a readable signals file: {exc}") from None
    return SignalsFile(data, documents["scenario"], documents["metadata"], texts["scenario"], texts["metadata"])


def channel_names(source: bytes | str | Path) -> list[str]:
    """The channels of a signals file, in its order, without reading them."""
    with zipfile.ZipFile(io.BytesIO(source) if isinstance(source, bytes) else source) as archive:
        return [k for k in _members(archive, None) if k not in RESERVED]


# The formats a signals file is downloaded in, and their media types.
EXPORT_MEDIA_TYPES = {"npz": "application/octet-stream", "csv": "text/csv", "h5": "application/x-hdf5",
                      "mat": "application/octet-stream"}


def export(stored: SignalsFile, fmt: str) -> bytes:
    """``stored`` as a file of format ``fmt`` (a key of EXPORT_MEDIA_TYPES).

    npz: the signals file itself (float64 where stored so); csv: a header row of channel names,
    a row per sample; h5: a gzip dataset per channel with its unit and description, the scenario
    and metadata JSON as file attributes; mat: a variable per channel (MATLAB names), the
    scenario and metadata as JSON strings.
    """
    data = stored.channels
    extras = {"scenario": stored.scenario_text, "metadata": stored.metadata_text}
    buffer = io.BytesIO()
    if fmt == "npz":
        write_npz(buffer, data, stored.scenario_text, stored.metadata_text)
    elif fmt == "csv":
        np.savetxt(buffer, np.column_stack(list(data.values())), delimiter=",", header=",".join(data), comments="",
                   fmt="%.9g")
    elif fmt == "h5":
        import h5py

        with h5py.File(buffer, "w") as h5:
            units = stored.metadata.get("units", {})
            for name, values in data.items():
                dataset = h5.create_dataset(name, data=values, compression="gzip")
                known = _described(name)
                dataset.attrs["unit"] = units.get(name) or (known.unit if known else "")
                if known:
                    dataset.attrs["description"] = known.description
            for name, text in extras.items():
                h5.attrs[name] = str(text)
    elif fmt == "mat":
        from scipy.io import savemat

        savemat(buffer, {**{k: v.astype(float) for k, v in data.items()}, **extras})
    else:
        raise ValueError(f"unknown export format {fmt!r}: one of {', '.join(EXPORT_MEDIA_TYPES)}")
    return buffer.getvalue()


def _described(name: str):
    """The channel's unit and description, None for a name the engine does not record (a measured
    signal's own column)."""
    from app.scenario.channels import describe_channel

    try:
        return describe_channel(name)
    except (KeyError, ValueError):
        return None
