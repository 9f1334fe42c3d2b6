"""Twin calibrations through the real service: an uploaded recording of a known condition is fitted
by a worker, its twin and report downloaded, the twin simulated as a job; a calibration is
cancellable; bad input is refused at once, naming the field."""

import io
import json

import httpx
import numpy as np
import pytest

from app.engine import simulate
from tests.service import start_server, stop_server, wait_for

pytestmark = pytest.mark.service

OUTER = {"location": "outer", "angle_deg": 270, "width": 0.0003556, "depth": 0.000279}
RECORDED = {"bearing": {"designation": "6205", "slip": {"mode": "random"}}, "defects": [OUTER],
            "operation": {"mode": "prescribed", "speed_hz": 29.95, "load_n": -2000},
            "simulation": {"duration": 2.0, "sample_rate": 12000, "seed": 11}, "outputs": ["acc_sensor"],
            "transmission": {"direct": 0.05, "modes": [{"frequency_hz": 3000.0, "damping_ratio": 0.08, "gain": 30.0}],
                             "noise": {"frequency_hz": [20.0, 6000.0], "psd": [1e-4, 1e-5]}}}


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    proc, address = start_server(f"sqlite:///{tmp_path_factory.mktemp('calibrations') / 'bench.db'}",
                                 "--workers", "1", "--no-auth")
    yield address
    stop_server(proc)


@pytest.fixture(scope="module")
def recording() -> bytes:
    """A rig's recording as CSV: a twin with a known chain, simulated here."""
    result = simulate(RECORDED)
    buffer = io.StringIO()
    np.savetxt(buffer, np.column_stack([result["time"], result["acc_sensor"]]), delimiter=",",
               header="time,acc", comments="")
    return buffer.getvalue().encode()


def submit(c: httpx.Client, content: bytes, **params):
    query = {"format": "csv", "bearing": "6205", "speed_hz": 29.95, "defect": json.dumps(OUTER)} | params
    return c.post("/v1/calibrations", params=query, content=content, headers={"content-type": "text/csv"})


def test_a_calibration_fits_a_twin_that_runs_as_a_job(base, recording):
    with httpx.Client(base_url=base, timeout=60) as c:
        submitted = submit(c, recording, name="rig B")
        assert submitted.status_code == 202, submitted.text
        job = submitted.json()
        assert job["kind"] == "calibration"
        done = wait_for(c, job["id"], timeout=600)
        assert done["status"] == "succeeded", done
        result = c.get(f"/v1/jobs/{job['id']}/result").json()
        assert result["provenance"]["kind"] == "calibration"
        fit = result["records"][0]
        assert fit["profile_rms_db"] < 3 and 0.8 < fit["rms_ratio"] < 1.25
        twin = c.get(f"/v1/calibrations/{job['id']}/twin.json")
        assert twin.status_code == 200 and twin.headers["content-type"] == "application/json"
        assert twin.json() == result["scenario"]
        pdf = c.get(f"/v1/jobs/{job['id']}/report.pdf")
        assert pdf.status_code == 200 and pdf.content.startswith(b"%PDF")
        with np.load(io.BytesIO(c.get(f"/v1/jobs/{job['id']}/signals").content)) as stored:
            assert {"time", "recording", "twin"} <= set(stored.files)
        # The twin is an ordinary scenario: with a defect it is a simulation job like any other.
        faulty = twin.json() | {"defects": [OUTER]}
        simulated = c.post("/v1/jobs", json={"scenario": faulty, "report": False})
        assert simulated.status_code == 202, simulated.text
        assert wait_for(c, simulated.json()["id"])["status"] == "succeeded"


def test_the_python_client_calibrates(base, recording, tmp_path):
    from app.client import BenchClient

    path = tmp_path / "rig.csv"
    path.write_bytes(recording)
    with BenchClient(base) as bench:
        job = bench.calibrate(path, bearing="6205", defect=OUTER, speed_hz=29.95, report=False).wait(timeout=600)
        twin = bench.twin(job.id)
    assert twin["transmission"]["modes"] and twin["defects"] == []


def test_a_running_calibration_is_cancelled(base, recording):
    with httpx.Client(base_url=base, timeout=60) as c:
        job = submit(c, recording, report="false").json()
        wait_for(c, job["id"], statuses=("running", "succeeded", "failed"))
        cancelled = c.post(f"/v1/jobs/{job['id']}/cancel").json()
        assert cancelled["status"] in ("running", "cancelled")
        assert wait_for(c, job["id"])["status"] == "cancelled"


@pytest.mark.parametrize("params, field, words", [
    ({"defect": "{not json"}, "defect", "neither a JSON defect nor none"),
    ({"defect": json.dumps({"location": "outer", "width": 0.5})}, "defect", "must be smaller"),
    ({"defect": "none"}, "defect", "no recording of a faulty bearing"),
    ({"unit": "mm/s"}, "unit", ""),
    ({"modes": 9}, "modes", ""),
])
def test_bad_input_is_refused_naming_the_field(base, recording, params, field, words):
    with httpx.Client(base_url=base, timeout=60) as c:
        before = [j["id"] for j in c.get("/v1/jobs").json()["jobs"]]
        answer = submit(c, recording, **params)
        assert answer.status_code == 422, answer.text
        problem = answer.json()
        assert answer.headers["content-type"] == "application/problem+json"
        assert problem["errors"][0]["field"] == field and words in problem["errors"][0]["message"]
        assert [j["id"] for j in c.get("/v1/jobs").json()["jobs"]] == before  # nothing queued


def test_a_speed_the_file_contradicts_fails_the_job_naming_it(base):
    """The API does not parse an upload (its omega column's mean is the parse's): the worker
    refuses the contradiction, and the job fails saying so."""
    result = simulate({**RECORDED, "simulation": {**RECORDED["simulation"], "duration": 1.0},
                       "outputs": ["acc_sensor", "omega"]})
    buffer = io.StringIO()
    np.savetxt(buffer, np.column_stack([result["time"], result["acc_sensor"], result["omega"]]),
               delimiter=",", header="time,acc,omega", comments="")
    with httpx.Client(base_url=base, timeout=60) as c:
        answer = submit(c, buffer.getvalue().encode(), speed_hz=40, channel="acc")
        assert answer.status_code == 202, answer.text
        done = wait_for(c, answer.json()["id"], timeout=300)
        assert done["status"] == "failed" and "contradicts the file's" in done["error"], done


def test_a_recording_too_short_is_refused(base):
    t = np.arange(2400) / 12000
    content = "time,acc\n" + "\n".join(f"{a:.6f},{np.sin(600 * a):.6f}" for a in t)
    with httpx.Client(base_url=base, timeout=60) as c:
        answer = submit(c, content.encode())
        assert answer.status_code == 422 and answer.json()["errors"][0]["field"] == "body"
        assert "at least 0.5 s" in answer.json()["errors"][0]["message"]
