"""The signals file: what deflate would not shrink is stored as it is, and reads back the same."""

import io
import zipfile

import numpy as np

from app import signals


def test_noise_is_stored_as_it_is_and_smooth_channels_are_deflated():
    rng = np.random.default_rng(5)
    channels = {"time": np.arange(40_000) / 20_000, "acc_x": rng.normal(size=40_000),
                "omega": np.full(40_000, 62.8), "tiny": rng.normal(size=10)}
    packed = signals.pack(channels, {"name": "s"}, {"engine_version": "x"})
    kinds = {info.filename: info.compress_type for info in zipfile.ZipFile(io.BytesIO(packed)).infolist()}
    assert kinds["acc_x.npy"] == zipfile.ZIP_STORED  # float32 noise: deflate saves a few per cent
    assert kinds["omega.npy"] == kinds["time.npy"] == kinds["tiny.npy"] == zipfile.ZIP_DEFLATED
    back = signals.read(packed)
    for name, values in channels.items():
        expected = values if name == "time" else values.astype(np.float32)
        assert np.array_equal(back.channels[name], expected), name
    assert len(packed) < 40_000 * 4 + 40_000 * 8 * 0.6  # the constant and the time base did shrink
