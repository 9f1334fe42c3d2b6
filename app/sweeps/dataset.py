"""ML-ready datasets: many members' signals stacked per channel, with a label table, in one HDF5
or NPZ file, written member by member so that memory holds one member at a time.

HDF5 layout (NPZ: the same names with ``/`` as ``__``)::

    signals/<channel>   float32 (members, samples), one row per member
    time                float64 (samples,), s
    labels/<column>     one value per member: job_id, member, repetition, location, width, depth,
                        length, shape, angle_deg, ball, n_defects, speed_hz, load_n, mode, seed,
                        bearing, and param:<path> for every swept parameter
    attrs               sample_rate (Hz), channels, engine_version, and the sweep request as JSON

Loading it::

    import h5py, numpy as np
    with h5py.File("dataset.h5") as f:
        x = f["signals/acc_sensor"][:]                       # (members, samples)
        y = f["labels/location"][:].astype(str)              # "outer", "inner", "ball", "none"
"""

from __future__ import annotations

import json
import math
import tempfile
import zipfile
from collections.abc import Iterable
from contextlib import nullcontext
from pathlib import Path

import numpy as np

FORMATS = ("h5", "npz")


class DatasetError(ValueError):
    """The members cannot be stacked (different lengths, a channel missing)."""


def labels(scenario: dict, job_id: str, member: int, repetition: int, values: dict) -> dict:
    """The label row of one member, from its canonical scenario and the swept values."""
    defects = scenario["defects"]
    first = defects[0] if defects else {}
    row = {
        "job_id": job_id, "member": member, "repetition": repetition,
        "location": first.get("location", "none"), "width": first.get("width", math.nan),
        "depth": first.get("depth", math.nan),
        # A race defect without a length is round: its length is its width.
        "length": (first.get("length") or first.get("width", math.nan)) if first.get("location") != "ball" else math.nan,
        "shape": first.get("shape", "ball" if first.get("location") == "ball" else "none"),
        "angle_deg": first.get("angle_deg", math.nan), "ball": first.get("ball", -1), "n_defects": len(defects),
        "speed_hz": scenario["operation"]["speed_hz"], "load_n": scenario["operation"]["load_n"],
        "mode": scenario["operation"]["mode"], "seed": scenario["simulation"]["seed"],
        "bearing": scenario["bearing"]["designation"],
    }
    for path, value in values.items():
        row[f"param:{path}"] = value
    return row


def _column(values: list) -> np.ndarray:
    if all(isinstance(v, (bool, np.bool_)) for v in values):
        return np.array(values, dtype=bool)
    if all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.int64)
    if all(isinstance(v, (int, float, np.number)) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.float64)
    return np.array([str(v).encode() for v in values], dtype=np.bytes_)  # fixed-width UTF-8 bytes


def write_dataset(path: str | Path, fmt: str, rows: Iterable[tuple[dict, dict[str, np.ndarray]]], n_members: int,
                  channels: list[str], attrs: dict, progress=None) -> int:
    """Write ``n_members`` (labels, {channel: array, "time": array}) rows to ``path``; returns the
    number written.  Raises :class:`DatasetError` when a member does not fit the first one."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}")
    path = Path(path)
    table: dict[str, list] = {}
    samples = None
    # HDF5 rows go straight into the file; NPZ rows into .npy files of a scratch folder first.
    scratch_folder = tempfile.TemporaryDirectory(prefix=".dataset-", dir=path.parent) if fmt == "npz" else nullcontext()
    with scratch_folder as scratch:
        store: _H5Rows | _NpyRows = (_H5Rows(path, channels, n_members) if fmt == "h5" or scratch is None
                                     else _NpyRows(Path(scratch), channels, n_members))
        written = 0
        try:
            for i, (row, data) in enumerate(rows):
                missing = [c for c in channels if c not in data]
                if missing:
                    raise DatasetError(f"job {row['job_id']} has no channel {', '.join(missing)}")
                samples = samples or data["time"].size
                if data["time"].size != samples:
                    raise DatasetError(f"members differ in length ({samples} and {data['time'].size} samples): "
                                       f"a dataset stacks one record length")
                store.add(i, data)
                for key in table.keys() | row.keys():
                    table.setdefault(key, [None] * i).append(row.get(key))
                written += 1
                if progress:
                    progress(written / n_members)
            if written != n_members:
                raise DatasetError(f"expected {n_members} members, got {written}")
            columns = {k: _column([math.nan if v is None else v for v in vs]) for k, vs in table.items()}
            store.finish(columns, attrs)
        except BaseException:
            store.abort()
            raise
        if isinstance(store, _NpyRows):
            store.zip_to(path)
    return written


class _H5Rows:
    def __init__(self, path: Path, channels: list[str], n: int):
        import h5py

        self.file = h5py.File(path, "w")
        self.path, self.channels, self.n = path, channels, n

    def add(self, i: int, data: dict) -> None:
        if i == 0:
            samples = data["time"].size
            self.file.create_dataset("time", data=data["time"])
            for c in self.channels:
                self.file.create_dataset(f"signals/{c}", shape=(self.n, samples), dtype=np.float32,
                                         chunks=(1, samples), compression="gzip", compression_opts=1, shuffle=True)
        for c in self.channels:
            self.file[f"signals/{c}"][i] = data[c].astype(np.float32)

    def finish(self, columns: dict, attrs: dict) -> None:
        for name, column in columns.items():
            self.file.create_dataset(f"labels/{name}", data=column)
        for key, value in attrs.items():
            self.file.attrs[key] = value if isinstance(value, (int, float, str)) else json.dumps(value)
        self.file.close()

    def abort(self) -> None:
        self.file.close()
        self.path.unlink(missing_ok=True)


class _NpyRows:
    """One disk-backed .npy per channel (memory-mapped), zipped into the NPZ at the end."""

    def __init__(self, scratch: Path, channels: list[str], n: int):
        self.scratch, self.channels, self.n = scratch, channels, n
        self.maps: dict[str, np.memmap] = {}
        self.extras: dict[str, np.ndarray] = {}

    def add(self, i: int, data: dict) -> None:
        if i == 0:
            self.extras["time"] = data["time"]
            for c in self.channels:
                self.maps[c] = np.lib.format.open_memmap(self.scratch / f"signals__{c}.npy", mode="w+",
                                                         dtype=np.float32, shape=(self.n, data["time"].size))
        for c in self.channels:
            self.maps[c][i] = data[c]

    def finish(self, columns: dict, attrs: dict) -> None:
        for c, mm in self.maps.items():
            mm.flush()
        self.maps.clear()
        for name, column in columns.items():
            self.extras[f"labels__{name.replace('/', '_')}"] = column
        self.extras["attrs"] = np.array(json.dumps(attrs))

    def zip_to(self, path: Path) -> None:
        with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
            for c in self.channels:
                archive.write(self.scratch / f"signals__{c}.npy", f"signals__{c}.npy")
            for name, array in self.extras.items():
                with archive.open(f"{name}.npy", "w") as entry:
                    np.lib.format.write_array(entry, array, allow_pickle=False)

    def abort(self) -> None:
        self.maps.clear()
