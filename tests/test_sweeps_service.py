"""Sweeps, datasets and the result cache through the real service (SQLite and PostgreSQL)."""

import io
import json
import subprocess
import time

import h5py
import httpx
import numpy as np
import pytest

from app.sweeps.models import SweepRequest, expand
from tests.databases import DATABASES, throwaway_database
from tests.helpers import EXAMPLES
from tests.service import start_server, stop_server, wait_for

pytestmark = pytest.mark.service

SWEEP = json.loads((EXAMPLES / "sweeps" / "outer_width_speed.json").read_text())


@pytest.fixture(scope="module", params=DATABASES)
def base(request, tmp_path_factory):
    with throwaway_database(request.param, tmp_path_factory.mktemp("sweeps")) as url:
        proc, address = start_server(url, "--workers", "2", "--no-auth")
        yield address
        stop_server(proc)


def wait_sweep(c: httpx.Client, sweep_id: str, timeout: float = 300) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        view = c.get(f"/v1/sweeps/{sweep_id}").json()
        if view["status"] not in ("queued", "running"):
            return view
        time.sleep(0.3)
    pytest.fail(f"sweep {sweep_id} unfinished after {timeout} s: {view}")


def wait_report(c: httpx.Client, sweep_id: str, timeout: float = 300) -> httpx.Response:
    """The sweep's report: 202 with its rendering job until it is ready."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        answer = c.get(f"/v1/sweeps/{sweep_id}/report.pdf")
        if answer.status_code != 202:
            return answer
        assert answer.json()["kind"] == "sweep_report" and answer.headers["location"] == f"/v1/jobs/{answer.json()['id']}"
        time.sleep(0.3)
    pytest.fail(f"the report of sweep {sweep_id} was not ready after {timeout} s")


def test_a_factorial_sweep_runs_its_nine_members_into_a_labelled_dataset(base, tmp_path):
    with httpx.Client(base_url=base, timeout=60) as c:
        created = c.post("/v1/sweeps", json=SWEEP)
        assert created.status_code == 202, created.text
        view = created.json()
        assert view["members"] == 9 and sum(view["counts"].values()) == 9
        early = c.get(f"/v1/sweeps/{view['id']}/dataset")
        if wait_sweep(c, view["id"])["status"] != "succeeded":
            pytest.fail(c.get(f"/v1/sweeps/{view['id']}/jobs").text)
        # Asked right after creation, with nine 0.5 s members queued: not finished yet.
        assert early.status_code == 409 and "have not finished" in early.json()["detail"]
        done = c.get(f"/v1/sweeps/{view['id']}").json()
        assert done["progress"] == 1.0 and done["counts"]["succeeded"] == 9
        members = c.get(f"/v1/sweeps/{view['id']}/jobs").json()
        assert [m["member"] for m in members] == list(range(9))
        assert all(m["job"]["sweep_id"] == view["id"] and not m["job"]["report"] for m in members)
        h5 = c.get(f"/v1/sweeps/{view['id']}/dataset", params={"format": "h5", "channels": "acc_sensor"})
        assert h5.status_code == 200 and h5.headers["content-type"] == "application/x-hdf5"
        npz = c.get(f"/v1/sweeps/{view['id']}/dataset", params={"format": "npz"})
        assert c.get(f"/v1/sweeps/{view['id']}/dataset", params={"channels": "nope"}).status_code == 422
        one = c.get(f"/v1/jobs/{members[4]['job']['id']}/signals", params={"channels": "acc_sensor"})
        report = wait_report(c, view["id"])
        summaries = [c.get(f"/v1/jobs/{m['job']['id']}/result").json() for m in members]
        diagnosed = [s["analysis"]["diagnosis"]["label"] for s in summaries if "analysis" in s]
        assert report.status_code == 200 and report.content.startswith(b"%PDF")
        assert c.get(f"/v1/jobs/{members[4]['job']['id']}/report.pdf").status_code == 404  # report: false
    with h5py.File(io.BytesIO(h5.content)) as f:
        assert set(f["signals"]) == {"acc_sensor"} and f["signals/acc_sensor"].shape == (9, 20000)
        rows = {k: f[f"labels/{k}"][:] for k in ("job_id", "width", "speed_hz", "seed", "location")}
        assert f.attrs["sample_rate"] == 20000 and json.loads(f.attrs["sweep"])["name"] == SWEEP["name"]
        with np.load(io.BytesIO(one.content)) as stored:
            assert np.array_equal(f["signals/acc_sensor"][4], stored["acc_sensor"])
    for i, member in enumerate(members):
        values = member["values"]
        assert rows["job_id"][i].decode() == member["job"]["id"]
        assert rows["width"][i] == values["defects[0].width"] and rows["speed_hz"][i] == values["operation.speed_hz"]
    expected = expand(SweepRequest.model_validate(SWEEP), 100)
    assert list(rows["seed"]) == [m.scenario.simulation.seed for m in expected]
    with np.load(io.BytesIO(npz.content)) as f:
        assert f["signals__acc_x"].shape == (9, 20000) and list(f["labels__location"].astype(str)) == ["outer"] * 9


    pdf = tmp_path / "sweep.pdf"
    pdf.write_bytes(report.content)
    text = subprocess.run(["pdftotext", "-layout", str(pdf), "-"], capture_output=True, text=True, check=True).stdout
    info = subprocess.run(["pdfinfo", str(pdf)], capture_output=True, text=True, check=True).stdout
    assert "Pages:           2" in info  # the member table and the parameter figure
    right = sum(1 for line in text.splitlines() if line.rstrip().endswith(" yes"))
    # The report agrees with each member's own diagnosis (0.5 s at 10 Hz is under three cage
    # periods: those members are not analysed, and not right).
    assert right == diagnosed.count("outer race")
    assert f"{right} of 9 members diagnosed as the defect simulated" in text
    assert "defects[0].width" in text and "0.0005, 0.001, 0.002" in text


def test_a_sweep_with_one_invalid_combination_queues_nothing(base):
    bad = json.loads(json.dumps(SWEEP))
    bad["parameters"][0]["values"] = [0.001, 0.3]
    with httpx.Client(base_url=base, timeout=60) as c:
        before = len(c.get("/v1/jobs", params={"limit": 500}).json()["jobs"])
        refused = c.post("/v1/sweeps", json=bad)
        assert refused.status_code == 422 and refused.headers["content-type"] == "application/problem+json"
        assert {e["field"] for e in refused.json()["errors"]} == {"members[3]", "members[4]", "members[5]"}
        assert "defects[0].width=0.3" in refused.json()["detail"]
        assert len(c.get("/v1/jobs", params={"limit": 500}).json()["jobs"]) == before
        assert c.post("/v1/sweeps", json={**SWEEP, "design": {"type": "random"}}).status_code == 422
        assert c.get("/v1/sweeps/nope").status_code == 404
        # This server has no webhook secret: a callback is refused, not silently dropped.
        for route, body in (("/v1/sweeps", {**SWEEP, "callback_url": "http://127.0.0.1:9/x"}),
                            ("/v1/jobs", {"scenario": {}, "callback_url": "http://127.0.0.1:9/x"})):
            refused = c.post(route, json=body)
            assert refused.status_code == 422 and refused.json()["errors"][0]["field"] == "callback_url"


def test_a_sweep_is_cancelled_as_a_whole(base):
    long = json.loads(json.dumps(SWEEP))
    # Some 15 s of work per member (a tenth of the default step, one channel): none can finish
    # before the cancel reaches its worker, as a 30 s member at the default step did once the
    # engine simulated it in under a second.
    long["base"]["simulation"] = {"duration": 60, "sample_rate": 10000, "internal_step": 2e-6}
    long["base"]["outputs"] = ["acc_x"]
    long["name"] = "long"
    with httpx.Client(base_url=base, timeout=60) as c:
        view = c.post("/v1/sweeps", json=long).json()
        cancelled = c.post(f"/v1/sweeps/{view['id']}/cancel").json()
        assert cancelled["counts"]["queued"] == 0
        final = wait_sweep(c, view["id"], timeout=120)
        assert final["status"] == "cancelled" and final["counts"]["cancelled"] == 9


def test_a_repeated_scenario_reuses_the_stored_result(base):
    scenario = {"defects": [{"location": "inner"}], "operation": {"mode": "prescribed"},
                "simulation": {"duration": 1.0, "sample_rate": 20000, "seed": 12345}}
    with httpx.Client(base_url=base, timeout=60) as c:
        first = c.post("/v1/jobs", json={"scenario": scenario}).json()
        assert wait_for(c, first["id"])["status"] == "succeeded"
        again = c.post("/v1/jobs", json={"scenario": scenario})
        assert again.status_code == 202
        hit = again.json()
        assert hit["status"] == "succeeded" and hit["cached_from"] == first["id"] and hit["attempts"] == 0
        a = c.get(f"/v1/jobs/{first['id']}/signals").content
        b = c.get(f"/v1/jobs/{hit['id']}/signals").content
        assert a == b
        reports = [c.get(f"/v1/jobs/{job['id']}/report.pdf") for job in (first, hit)]
        assert [r.status_code for r in reports] == [200, 200] and reports[0].content == reports[1].content
        fresh = c.post("/v1/jobs", json={"scenario": scenario, "cache": False}).json()
        assert fresh["status"] == "queued" and fresh["cached_from"] is None
        other_seed = c.post("/v1/jobs", json={"scenario": {**scenario, "simulation": {**scenario["simulation"],
                                                                                        "seed": 1}}}).json()
        assert other_seed["cached_from"] is None
        assert wait_for(c, fresh["id"])["status"] == "succeeded"


def test_any_filtered_set_of_jobs_downloads_as_one_dataset(base):
    scenario = {"defects": [{"location": "ball"}], "operation": {"mode": "prescribed"},
                "simulation": {"duration": 0.2, "sample_rate": 20000}, "outputs": ["acc_x"]}
    with httpx.Client(base_url=base, timeout=60) as c:
        ids = [c.post("/v1/jobs", json={"scenario": {**scenario, "simulation": {**scenario["simulation"], "seed": s}},
                                        "tags": ["ds-filter"], "report": False}).json()["id"] for s in (1, 2)]
        for job_id in ids:
            assert wait_for(c, job_id)["status"] == "succeeded"
        got = c.get("/v1/datasets", params={"tag": "ds-filter", "defect": "ball", "format": "h5"})
        assert got.status_code == 200, got.text
        assert c.get("/v1/datasets", params={"tag": "no-such-tag"}).status_code == 409
        assert c.get("/v1/datasets", params={"tag": "ds-filter", "channels": "acc_y"}).status_code == 422
        for duration in (0.2, 0.3):  # two record lengths cannot be stacked
            longer = {**scenario, "simulation": {**scenario["simulation"], "duration": duration, "seed": 3}}
            mixed_id = c.post("/v1/jobs", json={"scenario": longer, "tags": ["ds-mixed"], "report": False}).json()["id"]
            assert wait_for(c, mixed_id)["status"] == "succeeded"
        mixed = c.get("/v1/datasets", params={"tag": "ds-mixed"})
        assert mixed.status_code == 409 and "differ in length" in mixed.json()["detail"]
    with h5py.File(io.BytesIO(got.content)) as f:
        assert [j.decode() for j in f["labels/job_id"][:]] == ids and f["signals/acc_x"].shape == (2, 4000)
        assert list(f["labels/location"][:].astype(str)) == ["ball", "ball"] and list(f["labels/seed"][:]) == [1, 2]


def test_a_dataset_sweep_without_analysis_stores_signals_only_and_is_no_cache_hit_for_an_analysis(base):
    body = {"name": "signals only", "analysis": False,
            "base": {"defects": [{"location": "outer"}], "operation": {"mode": "prescribed", "speed_hz": 25},
                     "simulation": {"duration": 0.3, "sample_rate": 20000, "seed": 4242}},
            "parameters": [{"path": "defects[0].width", "values": [0.0008, 0.0012]}]}
    with httpx.Client(base_url=base, timeout=60) as c:
        refused = c.post("/v1/sweeps", json={**body, "report": True})
        assert refused.status_code == 422 and "needs analysis" in refused.text
        view = c.post("/v1/sweeps", json=body).json()
        assert wait_sweep(c, view["id"])["status"] == "succeeded"
        members = c.get(f"/v1/sweeps/{view['id']}/jobs").json()
        assert all(m["job"]["analysis"] is False for m in members)
        summaries = [c.get(f"/v1/jobs/{m['job']['id']}/result").json() for m in members]
        assert all("analysis" not in s and "provenance" in s for s in summaries)
        dataset = c.get(f"/v1/sweeps/{view['id']}/dataset", params={"format": "npz", "channels": "acc_sensor"})
        with np.load(io.BytesIO(dataset.content)) as f:
            assert f["signals__acc_sensor"].shape == (2, 6000)
        # The same scenario as a job that wants its analysis: simulated again, not answered from
        # the member's result; a dataset sweep of the same members reuses them.
        scenario = {**body["base"], "defects": [{"location": "outer", "width": 0.0008}]}
        job = c.post("/v1/jobs", json={"scenario": scenario, "report": False}).json()
        assert job["cached_from"] is None and job["analysis"] is True
        again = c.post("/v1/sweeps", json=body).json()
        assert wait_sweep(c, again["id"])["status"] == "succeeded"
        reused = c.get(f"/v1/sweeps/{again['id']}/jobs").json()
        assert [m["job"]["cached_from"] for m in reused] == [m["job"]["id"] for m in members]
        assert wait_for(c, job["id"])["status"] == "succeeded"
        assert c.get(f"/v1/jobs/{job['id']}/result").json()["analysis"]["diagnosis"]["label"]
