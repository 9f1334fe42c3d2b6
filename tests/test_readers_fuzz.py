"""Property-based tests of the readers: whatever bytes a file of each format holds (a valid file
cut, overwritten or with random fields), reading it either gives a signal or raises the
readers' own error, never another exception, and the structure inspection agrees."""

import io
import struct

import numpy as np
import pytest
import scipy.io
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.analysis.analyze import AnalysisError
from app.analysis.readers import read_signal
from app.analysis.structure import ReadLimits, inspect
from tests.hostile import metadata, npz, wav

LIMITS = ReadLimits(values=200_000, entries=64, columns=16, line_bytes=4096)
SIGNAL = np.random.default_rng(3).normal(size=300)
FUZZ = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def valid_files() -> dict[str, bytes]:
    mat = io.BytesIO()
    scipy.io.savemat(mat, {"acc": SIGNAL, "fs": 1000.0, "rpm": 1800.0, "s": {"x": SIGNAL, "sr": 1.0}},
                     do_compression=True)
    plain = io.BytesIO()
    scipy.io.savemat(plain, {"acc": SIGNAL, "fs": 1000.0})
    text = "time,acc,omega\n" + "".join(f"{i / 1000},{x:.5f},180\n" for i, x in enumerate(SIGNAL))
    return {"mat": mat.getvalue(), "plain.mat": plain.getvalue(), "csv": text.encode(),
            "npz": npz({"acc": SIGNAL, "time": np.arange(300) / 1000, "metadata": metadata({"sample_rate": 1000})}),
            "wav": wav(2, 8000, 300)}


VALID = valid_files()


def mutated(data: bytes, draw) -> bytes:
    """``data`` cut, with runs of its bytes overwritten, or with bytes inserted."""
    data = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        how = draw(st.sampled_from(["cut", "overwrite", "insert", "number"]))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if how == "cut":
            data = data[:at]
        elif how == "overwrite":
            run = draw(st.binary(min_size=1, max_size=16))
            data[at:at + len(run)] = run
        elif how == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=64))
        else:  # a size or count field set to an extreme
            value = draw(st.sampled_from([0, 1, 2**31 - 1, 2**32 - 1, 2**16 - 1, 7]))
            data[at:at + 4] = struct.pack("<I", value)
    return bytes(data)


@pytest.mark.parametrize("kind", sorted(VALID))
@FUZZ
@given(data=st.data())
def test_a_damaged_file_raises_the_readers_error_only(kind, data, tmp_path):
    content = mutated(VALID[kind], data.draw)
    path = tmp_path / f"f.{kind.split('.')[-1]}"
    path.write_bytes(content)
    for channel in (None, "acc", "0"):
        try:
            structure = inspect(path, LIMITS)
        except AnalysisError:
            structure = None
        try:
            signal = read_signal(path, channel, limits=LIMITS)
        except AnalysisError:
            continue
        assert structure is not None, "the reader read what the inspection refused"
        assert signal.x.ndim == 1 and signal.x.size >= 16 and signal.fs > 0


@FUZZ
@given(text=st.text(alphabet=st.sampled_from(list("0123456789.,;\t -e+\r\n#abc\"'")), max_size=3000))
def test_any_text_raises_the_readers_error_only(text, tmp_path):
    path = tmp_path / "f.csv"
    path.write_text(text)
    try:
        signal = read_signal(path, sample_rate=1000, limits=LIMITS)
    except AnalysisError:
        return
    assert signal.x.size >= 16


@FUZZ
@given(entries=st.dictionaries(st.sampled_from(["acc", "time", "omega", "metadata", "scenario", "x"]),
                               st.one_of(st.lists(st.floats(allow_nan=True), min_size=0, max_size=40),
                                         st.lists(st.text(max_size=3), max_size=20),
                                         st.text(max_size=30), st.integers(-2**63, 2**63 - 1), st.booleans(),
                                         st.sampled_from(['{"sample_rate": Infinity}', '{"sample_rate": -1}', "[]",
                                                          '{"sample_rate": "abc"}', "{"]))))
def test_any_npz_raises_the_readers_error_only(entries, tmp_path):
    path = tmp_path / "f.npz"
    path.write_bytes(npz({name: np.asarray(value) for name, value in entries.items()}))
    try:
        signal = read_signal(path, limits=LIMITS)
    except AnalysisError:
        return
    assert signal.x.size >= 16 and signal.fs > 0
