"""Measured signals through the service: an uploaded CSV, NPZ or WAV is analysed and reported like
a simulation; a malformed upload is refused at once."""

import io
import json
import lzma
from pathlib import Path

import httpx
import numpy as np
import pytest
import scipy.io
from scipy.io import wavfile

from app.engine import simulate
from tests.service import start_server, stop_server, wait_for

pytestmark = pytest.mark.service

MEASURED = {"defects": [{"location": "inner"}], "operation": {"mode": "prescribed"},
            "simulation": {"duration": 1.5, "sample_rate": 20000, "seed": 4}, "noise": {"snr_db": 10}}


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    proc, address = start_server(f"sqlite:///{tmp_path_factory.mktemp('analyses') / 'bench.db'}", "--workers", "1",
                                 "--no-auth")
    yield address
    stop_server(proc)


@pytest.fixture(scope="module")
def measurement():
    """A 'measurement': a noisy inner-race signal simulated here, as a lab would have recorded it."""
    result = simulate(MEASURED)
    return result["time"], result["acc_sensor"]


def test_an_uploaded_csv_is_analysed_and_reported_like_a_simulation(base, measurement):
    t, x = measurement
    buffer = io.StringIO()
    np.savetxt(buffer, np.column_stack([t, x]), delimiter=",", header="time,acc_sensor", comments="")
    with httpx.Client(base_url=base, timeout=60) as c:
        submitted = c.post("/v1/analyses", params={"format": "csv", "bearing": "paper", "speed_hz": 10,
                                                  "name": "rig A, inner race"},
                           content=buffer.getvalue().encode(), headers={"content-type": "text/csv"})
        assert submitted.status_code == 202, submitted.text
        job = submitted.json()
        assert job["kind"] == "analysis" and submitted.headers["Location"] == f"/v1/jobs/{job['id']}"
        done = wait_for(c, job["id"])
        assert done["status"] == "succeeded", done
        result = c.get(f"/v1/jobs/{job['id']}/result").json()
        assert result["analysis"]["diagnosis"]["label"] == "inner race"
        assert result["characteristic_frequencies"]["bpfi"] == pytest.approx(54.087, rel=1e-3)
        assert result["provenance"]["kind"] == "measured" and result["provenance"]["samples"] == x.size
        pdf = c.get(f"/v1/jobs/{job['id']}/report.pdf")
        assert pdf.status_code == 200 and pdf.content.startswith(b"%PDF")
        assert c.get(f"/v1/jobs/{job['id']}/figures/ses.png").content.startswith(b"\x89PNG")
        with np.load(io.BytesIO(c.get(f"/v1/jobs/{job['id']}/signals").content)) as stored:
            assert np.allclose(stored["acc_sensor"], x, rtol=1e-6, atol=1e-6 * np.abs(x).max())


def test_wav_and_npz_uploads_are_read(base, measurement):
    t, x = measurement
    wav, npz = io.BytesIO(), io.BytesIO()
    wavfile.write(wav, 20000, (x / np.abs(x).max()).astype(np.float32))
    np.savez(npz, time=t, acc_sensor=x)
    with httpx.Client(base_url=base, timeout=60) as c:
        for fmt, content in (("wav", wav.getvalue()), ("npz", npz.getvalue())):
            job = c.post("/v1/analyses", params={"format": fmt, "bearing": "paper", "speed_hz": 10, "report": False},
                         content=content).json()
            assert wait_for(c, job["id"])["status"] == "succeeded"
            label = c.get(f"/v1/jobs/{job['id']}/result").json()["analysis"]["diagnosis"]["label"]
            assert label == "inner race", fmt


def mat_bytes(variables: dict) -> bytes:
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, variables)
    return buffer.getvalue()


PAPER = {"n_balls": 9, "ball_diameter": 0.00794, "pitch_diameter": 0.03932}  # the paper's bearing by its geometry
MEASURED_FILES = Path(__file__).resolve().parent.parent.parent / "shared" / "measured"


def test_a_mat_upload_with_a_bearing_by_its_geometry_and_the_speed_of_the_file(base, measurement):
    t, x = measurement
    struct_layout = mat_bytes({"bearing": {"gs": x, "sr": 20000.0, "rate": 10.0, "load": 0.0}})
    text = "\n".join(f"{a:.6f}\t{b:.9g}" for a, b in zip(t, x)).encode()  # tab-separated, no header
    with httpx.Client(base_url=base, timeout=60) as c:
        text_parameters = {"speed_hz": 10, "channel": "1", "sample_rate": 20000}
        for fmt, content, extra in (("mat", struct_layout, {}), ("tsv", text, text_parameters)):
            submitted = c.post("/v1/analyses", params={"format": fmt, **PAPER, "unit": "g", "report": False, **extra},
                               content=content)
            assert submitted.status_code == 202, submitted.text
            job = submitted.json()
            assert wait_for(c, job["id"])["status"] == "succeeded"
            result = c.get(f"/v1/jobs/{job['id']}/result").json()
            assert result["analysis"]["unit"] == "g" and result["analysis"]["diagnosis"]["label"] == "inner race"
            assert result["characteristic_frequencies"]["bpfi"] == pytest.approx(54.087, rel=1e-3)
            assert result["provenance"]["bearing"]["designation"] == "custom"
            assert result["provenance"]["sample_rate"] == pytest.approx(20000)
            if fmt == "mat":
                assert result["provenance"]["channel"] == "bearing.gs"
                assert result["provenance"]["speed_source"] == "the file's rate" and result["analysis"]["speed_hz"] == 10
            else:
                assert result["provenance"]["channel"] == "column 1" and result["provenance"]["speed_source"] is None


def test_a_cwru_recording_is_analysed_with_its_drive_end_and_its_rpm(base):
    entry = MEASURED_FILES / "manifest.json"
    if not entry.is_file():
        pytest.skip(f"the real recordings are not here ({MEASURED_FILES} is absent)")
    record = next(e for e in json.loads(entry.read_text())["files"] if e["id"] == "cwru-130")
    content = lzma.open(MEASURED_FILES / record["file"]).read()
    with httpx.Client(base_url=base, timeout=60) as c:
        submitted = c.post("/v1/analyses", params={"format": "mat", "bearing": "6205", "sample_rate": record["fs"],
                                                  "unit": "g", "report": False},
                           content=content, headers={"content-type": "application/x-matlab-data"})
        assert submitted.status_code == 202, submitted.text
        assert wait_for(c, submitted.json()["id"])["status"] == "succeeded"
        result = c.get(f"/v1/jobs/{submitted.json()['id']}/result").json()
    assert result["provenance"]["channel"] == record["channel"] and result["provenance"]["samples"] == record["n_samples"]
    assert result["analysis"]["speed_hz"] == pytest.approx(record["speed_hz"], rel=1e-6)
    assert result["provenance"]["speed_source"] == f"the file's {record['rpm_source']}"


@pytest.mark.parametrize("params, content, field", [
    ({"format": "mat", **PAPER, "bearing": "paper", "speed_hz": 10}, b"", "bearing"),  # both ways
    ({"format": "mat", "speed_hz": 10}, b"", "bearing"),  # neither
    ({"format": "mat", "n_balls": 9, "pitch_diameter": 0.04, "speed_hz": 10}, b"", "ball_diameter"),
    ({"format": "mat", **PAPER, "ball_diameter": 0.05, "speed_hz": 10}, b"", "ball_diameter"),  # >= pitch
    ({"format": "mat", **PAPER, "n_balls": 40, "speed_hz": 10}, b"", "n_balls"),  # do not fit
    ({"format": "mat", "bearing": "paper", "unit": "furlong"}, b"", "unit"),
    ({"format": "mat", "bearing": "paper", "speed_hz": 10, "sample_rate": 1000},
     mat_bytes({"front": np.zeros(3000), "back": np.ones(3000)}), "channel"),  # which one?
    ({"format": "mat", "bearing": "paper", "sample_rate": 1000}, mat_bytes({"x": np.zeros(3000)}), "speed_hz"),
    ({"format": "mat", "bearing": "paper", "speed_hz": 10}, b"MATLAB 5.0 MAT-file, but nothing else", "body"),
    ({"format": "npz", "bearing": "paper", "speed_hz": 10}, b"not a zip file", "body"),
    ({"format": "csv", "bearing": "paper", "speed_hz": 10}, b"1\n2\n3\n", "body"),  # no time column, no rate
    ({"format": "csv", "bearing": "nope", "speed_hz": 10}, b"time,x\n0,1\n", "bearing"),
    ({"format": "xls", "bearing": "paper"}, b"", "format"),
    ({"format": "csv", "bearing": "paper", "speed_hz": -1}, b"", "speed_hz"),
])
def test_a_malformed_upload_is_refused_with_the_field_and_queues_nothing(base, params, content, field):
    with httpx.Client(base_url=base, timeout=60) as c:
        before = len(c.get("/v1/jobs", params={"limit": 500}).json()["jobs"])
        refused = c.post("/v1/analyses", params=params, content=content)
        assert refused.status_code == 422 and refused.headers["content-type"] == "application/problem+json"
        assert field in [e["field"] for e in refused.json()["errors"]], refused.json()
        assert len(c.get("/v1/jobs", params={"limit": 500}).json()["jobs"]) == before


def test_a_measurement_is_reported_beside_a_simulation_in_shaft_orders(base, measurement, tmp_path):
    import subprocess

    t, x = measurement
    npz = io.BytesIO()
    np.savez(npz, time=t, acc_sensor=x)
    simulated = {"name": "inner race at 12 Hz", "defects": [{"location": "inner"}],
                 "operation": {"mode": "prescribed", "speed_hz": 12}, "simulation": {"duration": 1.5, "sample_rate": 20000}}
    with httpx.Client(base_url=base, timeout=60) as c:
        reference = c.post("/v1/jobs", json={"scenario": simulated, "report": False}).json()
        assert wait_for(c, reference["id"])["status"] == "succeeded"
        unknown = c.post("/v1/analyses", params={"format": "npz", "bearing": "paper", "speed_hz": 10,
                                                 "compare_with": "0" * 32}, content=npz.getvalue())
        assert unknown.status_code == 422 and unknown.json()["errors"][0]["field"] == "compare_with"
        job = c.post("/v1/analyses", params={"format": "npz", "bearing": "paper", "speed_hz": 10,
                                             "compare_with": reference["id"]}, content=npz.getvalue()).json()
        assert wait_for(c, job["id"])["status"] == "succeeded"
        compare = c.get(f"/v1/jobs/{job['id']}/figures/compare.png")
        assert compare.status_code == 200 and compare.content.startswith(b"\x89PNG")
        (tmp_path / "r.pdf").write_bytes(c.get(f"/v1/jobs/{job['id']}/report.pdf").content)
    text = subprocess.run(["pdftotext", str(tmp_path / "r.pdf"), "-"], capture_output=True, text=True).stdout
    assert "inner race at 12 Hz" in text and "order of shaft speed" in text


def long_measurement_wav() -> bytes:
    """Four million samples of noise with a periodic impact: minutes of analysis and report."""
    rng = np.random.default_rng(2)
    x = rng.normal(0, 1, 4_000_000).astype(np.float32)
    x[::3000] += 20
    buffer = io.BytesIO()
    wavfile.write(buffer, 50000, x / np.abs(x).max())
    return buffer.getvalue()


def test_a_running_analysis_stops_on_cancel_and_on_its_time_limit(tmp_path):
    params = {"format": "wav", "bearing": "6205", "speed_hz": 29.95}
    content = long_measurement_wav()
    for limit, stop in (("2", "limit"), ("3600", "cancel")):
        proc, base = start_server(f"sqlite:///{tmp_path / f'{stop}.db'}", "--workers", "1", "--no-auth",
                                  job_time_limit=limit)
        try:
            with httpx.Client(base_url=base, timeout=60) as c:
                job = c.post("/v1/analyses", params=params, content=content,
                             headers={"content-type": "application/octet-stream"}).json()
                if stop == "cancel":
                    wait_for(c, job["id"], statuses=("running",))
                    assert c.post(f"/v1/jobs/{job['id']}/cancel").status_code == 200
                    assert wait_for(c, job["id"])["status"] == "cancelled"
                else:
                    done = wait_for(c, job["id"])
                    assert done["status"] == "failed" and "wall-time limit of 2 s" in done["error"], done
                assert c.get("/v1/jobs", params={"status": "running"}).json()["jobs"] == []
        finally:
            stop_server(proc)
