"""The readers of measured files: MAT v5 (the CWRU recordings as distributed, a struct layout),
MAT v7.3 (HDF5), delimited text with any usual separator; their bounds, and their errors."""

import json
import lzma
import struct
import zlib
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io

from app.analysis.analyze import AnalysisError
from app.analysis.readers import ChannelError, read_signal

MEASURED = Path(__file__).resolve().parent.parent.parent / "shared" / "measured"


def manifest_entries():
    path = MEASURED / "manifest.json"
    if not path.is_file():
        return [pytest.param(None, marks=pytest.mark.skip(reason=f"the real recordings are not here ({MEASURED} "
                                                                  "is absent: a clone without the shared data)"))]
    return [pytest.param(entry, id=entry["id"]) for entry in json.loads(path.read_text())["files"]
            if entry["file"].endswith(".mat.xz")]


def decompressed(entry, folder: Path) -> Path:
    path = folder / Path(entry["file"]).name.removesuffix(".xz")
    if not path.exists():
        path.write_bytes(lzma.open(MEASURED / entry["file"]).read())
    return path


@pytest.fixture(scope="module")
def cwru_folder(tmp_path_factory):
    return tmp_path_factory.mktemp("cwru")


@pytest.fixture
def cwru_130(cwru_folder):
    entry = next((e for e in (p.values[0] for p in manifest_entries()) if e and e["id"] == "cwru-130"), None)
    if entry is None:
        pytest.skip(f"the real recording CWRU 130 is not here ({MEASURED} is absent)")
    return decompressed(entry, cwru_folder), entry


@pytest.mark.parametrize("entry", manifest_entries())
def test_a_cwru_recording_is_read_with_its_drive_end_channel_and_its_speed(entry, cwru_folder):
    path = decompressed(entry, cwru_folder)
    signal = read_signal(path, sample_rate=entry["fs"])
    assert signal.channel == entry["channel"] and signal.x.size == entry["n_samples"]
    assert signal.fs == entry["fs"] and signal.x.dtype == float and np.all(np.isfinite(signal.x))
    assert signal.speed_source == entry["rpm_source"]
    assert signal.speed_hz == pytest.approx(entry["rpm"] / 60, abs=1 / 60)  # the manifest rounds to 1 rpm
    assert signal.speed_hz == pytest.approx(entry["speed_hz"], rel=1e-6)
    stored = scipy.io.loadmat(path)[entry["channel"]].ravel()
    assert np.array_equal(signal.x, stored)


def test_a_cwru_channel_is_chosen_by_its_full_or_short_name(cwru_130):
    path, entry = cwru_130
    for channel, expected in (("FE", "X130_FE_time"), ("ba", "X130_BA_time"), ("DE_time", "X130_DE_time"),
                              ("X130_FE_time", "X130_FE_time"), ("x130_ba_time", "X130_BA_time")):
        assert read_signal(path, channel, 12000).channel == expected, channel
    with pytest.raises(ChannelError, match=r"no channel 'XY'; it holds: X130_DE_time \(121991\), "
                                           r"X130_FE_time \(121991\), X130_BA_time \(121991\)"):
        read_signal(path, "XY", 12000)


def test_a_cwru_recording_stores_no_sample_rate(cwru_130):
    with pytest.raises(AnalysisError, match="130.mat stores no sample rate .* it must be given"):
        read_signal(cwru_130[0])


def test_a_cwru_recording_over_the_bound_is_refused_before_it_is_read(cwru_130, monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("the data was read")

    monkeypatch.setattr(scipy.io, "loadmat", never)
    with pytest.raises(AnalysisError, match="the limit is 300000"):
        read_signal(cwru_130[0], sample_rate=12000, max_values=300_000)  # 3 x 121991 + 1 declared


# --- MAT v5, written here ---------------------------------------------------------------------

NOISE = np.random.default_rng(0).normal(size=5000)


@pytest.mark.parametrize("compressed", [False, True])
def test_a_struct_layout_gives_the_signal_its_sample_rate_and_speed(tmp_path, compressed):
    path = tmp_path / "mfpt.mat"
    scipy.io.savemat(path, {"bearing": {"gs": NOISE, "sr": 48828.0, "rate": 25.0, "load": 270.0}},
                     do_compression=compressed)
    for channel in (None, "gs", "bearing.gs"):
        signal = read_signal(path, channel)
        assert signal.channel == "bearing.gs" and np.array_equal(signal.x, NOISE)
        assert signal.fs == 48828.0 and signal.speed_hz == 25.0 and signal.speed_source == "rate"
    assert read_signal(path, sample_rate=1000).fs == 1000  # the given rate wins


def test_top_level_scalars_and_matrix_columns(tmp_path):
    path = tmp_path / "rig.mat"
    scipy.io.savemat(path, {"data": np.column_stack([NOISE, 2 * NOISE, 3 * NOISE]), "fs": 20000.0, "rpm": 1500.0})
    with pytest.raises(ChannelError, match=r"holds several signals: data\[0\] \(5000\), data\[1\] \(5000\), "
                                           r"data\[2\] \(5000\); name one as the channel"):
        read_signal(path)
    signal = read_signal(path, "data[2]")
    assert np.array_equal(signal.x, 3 * NOISE) and signal.fs == 20000 and signal.speed_hz == 25.0
    assert read_signal(path, "1").channel == "data[1]"  # a 0-based index among the signals


def test_an_ambiguous_choice_lists_the_arrays_of_the_file(tmp_path):
    path = tmp_path / "two.mat"
    scipy.io.savemat(path, {"X100_DE_time": NOISE[:, None], "X101_DE_time": NOISE[:3000, None], "X100RPM": 1797.0})
    with pytest.raises(ChannelError) as caught:
        read_signal(path, sample_rate=12000)
    assert str(caught.value) == ("two.mat holds several signals: X100_DE_time (5000), X101_DE_time (3000); "
                                 "name one as the channel")
    with pytest.raises(ChannelError, match="channel 'DE' is ambiguous: X100_DE_time, X101_DE_time"):
        read_signal(path, "DE", sample_rate=12000)
    signal = read_signal(path, "X101_DE_time", 12000)
    assert signal.x.size == 3000 and signal.speed_hz == pytest.approx(1797 / 60)  # the file's only RPM


def test_no_signal_in_the_file(tmp_path):
    path = tmp_path / "scalars.mat"
    scipy.io.savemat(path, {"fs": 1000.0, "name": "rig A"})
    with pytest.raises(AnalysisError, match="holds no signal"):
        read_signal(path)


def test_a_mat_file_over_the_bound_is_refused_before_any_data_is_read(tmp_path, monkeypatch):
    path = tmp_path / "big.mat"
    scipy.io.savemat(path, {"x": np.zeros(100_000), "fs": 1000.0}, do_compression=True)
    monkeypatch.setattr(scipy.io, "loadmat", lambda *a, **k: pytest.fail("the data was read"))
    with pytest.raises(AnalysisError, match="big.mat holds at least 100000 values .* the limit is 50000"):
        read_signal(path, max_values=50_000)


def bomb(declared: int, actual: int) -> bytes:
    """A MAT v5 file whose one compressed variable declares ``declared`` doubles and holds
    ``actual``: its dimensions are edited after the writing, then the element is compressed."""
    import io

    buffer = io.BytesIO()
    scipy.io.savemat(buffer, {"x": np.zeros(actual)}, do_compression=False, oned_as="row")
    raw = buffer.getvalue()
    header, element = raw[:128], bytearray(raw[128:])
    # miMATRIX tag (8), array flags (16), then the dimensions' tag (8) and its two int32
    assert struct.unpack_from("<II", element, 24) == (5, 8)
    assert struct.unpack_from("<ii", element, 32) == (1, actual)
    struct.pack_into("<ii", element, 32, 1, declared)
    packed = zlib.compress(bytes(element), 9)
    return header + struct.pack("<II", 15, len(packed)) + packed


def test_a_compressed_variable_cannot_decompress_beyond_its_declared_size(tmp_path, monkeypatch):
    path = tmp_path / "bomb.mat"
    path.write_bytes(bomb(declared=100, actual=2_000_000))  # 16 MB of zeros in some 16 kB
    assert path.stat().st_size < 100_000
    monkeypatch.setattr(scipy.io, "loadmat", lambda *a, **k: pytest.fail("scipy was given the variable"))
    for limit in (None, 10**9):  # its own size bounds it, with or without a values bound
        with pytest.raises(AnalysisError, match="variable 'x' decompresses to more than its declared size"):
            read_signal(path, sample_rate=1000, max_values=limit)


def test_an_honest_compressed_variable_is_read(tmp_path):
    path = tmp_path / "honest.mat"
    path.write_bytes(bomb(declared=5000, actual=5000))
    signal = read_signal(path, sample_rate=1000, max_values=5000)
    assert signal.channel == "x" and signal.x.size == 5000


# --- MAT v7.3 (HDF5) --------------------------------------------------------------------------

def write_mat73(path: Path, fill) -> None:
    """A MAT 7.3 file as MATLAB lays it out: a 512-byte text header, then HDF5."""
    with h5py.File(path, "w", userblock_size=512) as f:
        fill(f)
    with open(path, "r+b") as handle:
        text = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
        handle.write(text.ljust(116) + b"\0" * 8 + struct.pack("<H", 0x0200) + b"IM")


def double(group, name, value, **options):
    data = group.create_dataset(name, data=np.atleast_2d(value), **options)  # MATLAB's n x 1 is HDF5's 1 x n
    data.attrs["MATLAB_class"] = np.bytes_("double")
    return data


def test_a_v73_file_is_read_by_its_hdf5_signature(tmp_path):
    def fill(f):
        double(f, "X200_DE_time", NOISE, compression="gzip", chunks=(1, 1024))
        double(f, "X200_FE_time", -NOISE)
        double(f, "X200RPM", 1750.0)
        f.create_dataset("note", data=np.frombuffer(b"rig", dtype=np.uint8)[None].astype(np.uint16)).attrs[
            "MATLAB_class"] = np.bytes_("char")

    path = tmp_path / "cwru73.mat"
    write_mat73(path, fill)
    assert path.read_bytes()[512:520] == b"\x89HDF\r\n\x1a\n"
    signal = read_signal(path, sample_rate=12000)
    assert signal.channel == "X200_DE_time" and np.array_equal(signal.x, NOISE)
    assert signal.speed_hz == pytest.approx(1750 / 60) and signal.speed_source == "X200RPM"
    assert np.array_equal(read_signal(path, "FE", 12000).x, -NOISE)
    renamed = tmp_path / "recording.bin"  # no .mat suffix: the signature tells
    renamed.write_bytes(path.read_bytes())
    assert read_signal(renamed, sample_rate=12000).channel == "X200_DE_time"
    with pytest.raises(AnalysisError, match="holds 10001 values; the limit is 10000"):
        read_signal(path, sample_rate=12000, max_values=10_000)


def test_a_v73_struct_gives_its_sample_rate_and_speed(tmp_path):
    def fill(f):
        bearing = f.create_group("bearing")
        bearing.attrs["MATLAB_class"] = np.bytes_("struct")
        double(bearing, "gs", NOISE)
        double(bearing, "sr", 97656.0)
        double(bearing, "rate", 25.0)
        double(bearing, "load", 0.0)

    path = tmp_path / "mfpt73.mat"
    write_mat73(path, fill)
    signal = read_signal(path, "gs")
    assert signal.channel == "bearing.gs" and signal.fs == 97656 and signal.speed_hz == 25
    assert np.array_equal(signal.x, NOISE)


def test_a_v73_chunk_cannot_inflate_beyond_its_size(tmp_path):
    def fill(f):
        data = double(f, "x", np.zeros(64), compression="gzip", chunks=(1, 16))
        data.id.write_direct_chunk((0, 0), zlib.compress(b"\0" * 20_000_000))  # 20 MB where 128 bytes belong
        double(f, "fs", 1000.0)

    path = tmp_path / "bomb73.mat"
    write_mat73(path, fill)
    with pytest.raises(AnalysisError, match="x has a chunk that decompresses beyond its size"):
        read_signal(path)


def test_a_v73_filter_other_than_deflate_is_refused(tmp_path):
    write_mat73(tmp_path / "lzf.mat", lambda f: (double(f, "x", NOISE, compression="lzf"), double(f, "fs", 1e3)))
    with pytest.raises(AnalysisError, match="uses HDF5 filter 32000"):
        read_signal(tmp_path / "lzf.mat")


# --- damaged files ------------------------------------------------------------------------------

def cwru_like(tmp_path) -> bytes:
    path = tmp_path / "whole.mat"
    scipy.io.savemat(path, {"X1_DE_time": NOISE[:, None], "X1RPM": 1797.0})
    return path.read_bytes()


def compressed_noise(tmp_path) -> bytes:
    path = tmp_path / "compressed_whole.mat"
    scipy.io.savemat(path, {"x": NOISE, "fs": 1000.0}, do_compression=True)
    return path.read_bytes()


def v73_bytes(tmp_path) -> bytes:
    path = tmp_path / "whole73.mat"
    write_mat73(path, lambda f: (double(f, "x", NOISE), double(f, "fs", 1e3)))
    return path.read_bytes()


@pytest.mark.parametrize("name, content, message", [
    ("empty.mat", lambda tmp: b"", "is empty"),
    ("garbage.mat", lambda tmp: bytes(np.random.default_rng(1).integers(0, 256, 4000, dtype=np.uint8)),
     "cannot read garbage.mat"),
    ("text.mat", lambda tmp: b"time,acc\n0,1\n", "cannot read text.mat"),
    ("header.mat", lambda tmp: cwru_like(tmp)[:128], "holds no variables"),
    ("short.mat", lambda tmp: cwru_like(tmp)[:100], "cannot read short.mat"),
    ("truncated.mat", lambda tmp: cwru_like(tmp)[:20_000], "truncated"),
    ("compressed.mat", lambda tmp: compressed_noise(tmp)[:20_000], "truncated"),
    ("inflated.mat", lambda tmp: compressed_noise(tmp)[:200] + b"\0" * 50_000, "cannot read inflated.mat"),
    ("truncated73.mat", lambda tmp: v73_bytes(tmp)[:3000], "cannot read truncated73.mat"),
    ("head73.mat", lambda tmp: v73_bytes(tmp)[:512], "cannot read head73.mat"),
    ("garbage.npz", lambda tmp: b"PK\x03\x04 not really", "cannot read garbage.npz"),
    ("garbage.wav", lambda tmp: b"RIFF\x00\x00", "cannot read garbage.wav"),
    ("empty.csv", lambda tmp: b"", "is empty"),
    ("blank.tsv", lambda tmp: b"\n\n  \n", "is empty"),
    ("binary.dat", lambda tmp: b"\x00\x01\x02" * 100, "cannot read binary.dat"),
])
def test_a_damaged_file_is_one_clear_analysis_error(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content(tmp_path))
    with pytest.raises(AnalysisError) as caught:
        read_signal(path, sample_rate=1000, max_values=10**6)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_an_unknown_binary_format_is_named(tmp_path):
    path = tmp_path / "scope.xyz"
    path.write_bytes(b"\x00\x01" * 600)
    with pytest.raises(AnalysisError, match=r"scope.xyz: unknown format '.xyz'"):
        read_signal(path)


# --- delimited text -------------------------------------------------------------------------------

T = np.arange(2000) / 10000.0
A = np.sin(2 * np.pi * 50 * T)


def table(separator: str, header: bool, newline: str = "\n", decimal: str = ".") -> str:
    rows = [separator.join(f"{v:.9g}".replace(".", decimal) for v in row) for row in zip(T, A, -A)]
    first = "acc x" if separator.strip(" ") else "acc_x"  # a space in a name where spaces do not separate
    names = [separator.join(["time", first, "acc_y"])] if header else []
    return newline.join(names + rows) + newline


@pytest.mark.parametrize("separator", [",", ";", "\t", " ", "   "])
@pytest.mark.parametrize("header", [True, False])
def test_every_separator_with_or_without_a_header(tmp_path, separator, header):
    path = tmp_path / "m.txt"
    path.write_text(table(separator, header))
    name = "acc_y" if header else "column 2"
    signal = read_signal(path, name, sample_rate=None if header else 10000)
    assert signal.channel == name and np.allclose(signal.x, -A) and signal.fs == pytest.approx(10000)
    assert read_signal(path, "2", sample_rate=10000).channel == name  # 0-based, in the file's columns
    if header:
        first = "acc x" if separator.strip(" ") else "acc_x"
        assert read_signal(path, first).channel == first  # the header's own words
        assert read_signal(path).channel == first  # the first that is neither time nor omega


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"])
def test_line_endings_and_the_values_bound(tmp_path, newline):
    path = tmp_path / "m.csv"
    path.write_bytes(table(",", False, newline).encode())
    assert read_signal(path, "1", 10000, max_values=6000).x.size == 2000
    with pytest.raises(AnalysisError, match="holds 6000 values; the limit is 5999"):  # CR-only lines count too
        read_signal(path, "1", 10000, max_values=5999)


def test_a_decimal_comma_beside_semicolons(tmp_path):
    path = tmp_path / "eu.csv"
    path.write_text(table(";", True, decimal=","))
    signal = read_signal(path, "acc_y")
    assert np.allclose(signal.x, -A) and signal.fs == pytest.approx(10000)


def test_a_file_named_by_its_date_is_read_as_text(tmp_path):
    path = tmp_path / "2003.10.22.12.06.24"  # the IMS set's names: four tab-separated channels
    path.write_text("\n".join("\t".join(f"{v:.4f}" for v in (a, -a, 2 * a, 0.0)) for a in A) + "\n")
    signal = read_signal(path, "2", sample_rate=20000)
    assert signal.channel == "column 2" and np.allclose(signal.x, 2 * A, atol=1e-4)


def test_an_unknown_text_column_lists_the_columns(tmp_path):
    path = tmp_path / "m.tsv"
    path.write_text(table("\t", True))
    with pytest.raises(ChannelError, match="no channel 'acc_z'; it has: time, acc x, acc_y"):
        read_signal(path, "acc_z")


def test_comment_lines_before_the_header(tmp_path):
    path = tmp_path / "logged.csv"
    path.write_text("# rig A, 2024-05-01\n# accelerometer in g\n" + table(",", True))
    signal = read_signal(path, "acc_y")
    assert np.allclose(signal.x, -A) and signal.fs == pytest.approx(10000) and signal.x.size == 2000


def test_a_ragged_line_is_named(tmp_path):
    path = tmp_path / "cut.csv"
    path.write_text("time;acc\n0;1\n0.1;2\n0.2\n" + "".join(f"0.{i};4\n" for i in range(3, 30)))
    with pytest.raises(AnalysisError, match="line 4: got 1 columns instead of 2"):
        read_signal(path)


def test_a_latin1_header_and_a_byte_order_mark(tmp_path):
    rows = "".join(f"{t:.5f};{a:.6f}\n" for t, a in zip(T, A))
    latin = tmp_path / "l1.csv"
    latin.write_bytes("time;Beschleunigung m/s²\n".encode("latin-1") + rows.encode())
    assert read_signal(latin, "Beschleunigung m/s²").fs == pytest.approx(10000)
    marked = tmp_path / "bom.csv"
    marked.write_bytes("\ufefftime;acc\n".encode("utf-8") + rows.encode())
    signal = read_signal(marked, "acc")
    assert signal.fs == pytest.approx(10000) and np.allclose(signal.x, A, atol=1e-6)


def test_a_parser_that_crashes_fails_the_read_not_the_process(tmp_path, monkeypatch):
    """scipy's MAT v5 reader can die of a segmentation fault on a damaged file (the property tests
    found one): the parse runs in a child process, and its death is the reader's error."""
    import os
    import signal

    import app.analysis.readers as readers

    path = tmp_path / "rig.mat"
    scipy.io.savemat(path, {"acc": NOISE, "fs": 1000.0})
    monkeypatch.setattr(readers, "_mat5_groups", lambda *args: os.kill(os.getpid(), signal.SIGSEGV))
    with pytest.raises(AnalysisError, match=r"rig.mat: the MAT parser stopped \(exit code -11\)"):
        read_signal(path)
    monkeypatch.undo()
    assert read_signal(path).x.size == NOISE.size  # this process lives on and reads it


def test_a_time_column_of_seven_digits_gives_the_exact_rate(tmp_path):
    path = tmp_path / "rig.csv"
    t = np.arange(24000) / 12000
    path.write_text("time,acc\n" + "".join(f"{a:.7g},{b:.6f}\n" for a, b in zip(t, np.sin(t))))
    assert read_signal(path).fs == pytest.approx(12000, rel=1e-6)  # the median step gave 12004.8
