"""Uploads that cost the API nothing: every hostile upload of the second hardening review sent to
a real server, answered from the file's structure alone (nothing parsed in the API), with the
field at fault, nothing queued, and the API's peak memory kept."""

import httpx
import pytest

from tests.hostile import uploads
from tests.service import start_server, stop_server, wait_for

pytestmark = pytest.mark.service

MAX_VALUES = 1_000_000


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    proc, base = start_server(f"sqlite:///{tmp_path_factory.mktemp('hostile') / 'bench.db'}", "--workers", "1",
                              "--no-auth", max_upload_values=str(MAX_VALUES))
    yield proc, base
    stop_server(proc)


def peak_rss_mb(pid: int) -> float:
    """The most memory a process has held since it started (VmHWM), MB."""
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmHWM")


def test_each_hostile_upload_is_answered_from_its_structure(server):
    proc, base = server
    with httpx.Client(base_url=base, timeout=60) as c:
        c.get("/v1/jobs")  # the API's first request costs what it costs
        before = peak_rss_mb(proc.pid)
        accepted = []
        for upload in uploads(MAX_VALUES):
            answer = c.post("/v1/analyses", params=upload.query(), content=upload.content,
                            headers={"content-type": "application/octet-stream"})
            assert answer.status_code == upload.status, (upload.name, answer.text)
            if upload.status == 422:
                problem = answer.json()
                assert problem["errors"][0]["field"] == upload.at_fault, (upload.name, problem)
                assert upload.words in problem["detail"], (upload.name, problem)
            else:
                accepted.append(answer.json()["id"])
        grown = peak_rss_mb(proc.pid) - before
        assert grown < 100, f"the API's peak memory grew by {grown:.0f} MB"
        assert [j["id"] for j in c.get("/v1/jobs").json()["jobs"]] == accepted  # the refused queued nothing
        for job_id in accepted:  # the worker parses what the API accepted
            assert wait_for(c, job_id, timeout=600)["status"] == "succeeded"
