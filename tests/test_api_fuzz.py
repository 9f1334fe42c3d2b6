"""Schemathesis against the running service's own OpenAPI schema: generated requests, valid and
invalid, on every route (with finished jobs in the database, so the result routes are reached).
No answer may be a server error, and every answer must match the schema: status codes, content
types, headers and bodies."""

import re
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from tests.service import create_key, start_server, stop_server, wait_for

pytestmark = pytest.mark.service

# Refusing a schema-valid value is right where the value is unknown: a bearing designation not in
# the catalog, a channel name the result does not have (422 with the field).  All else is checked.
CHECKS_EXCLUDED = "positive_data_acceptance"


def test_schemathesis_finds_no_server_error_and_no_answer_outside_the_schema(tmp_path):
    url = f"sqlite:///{tmp_path / 'fuzz.db'}"
    key = create_key(url, "fuzzer")
    # Sweeps of at most 500 members and datasets of at most 50 MB of signals: the caps themselves are
    # tested in test_security, and a generated 9000-member sweep or an export of every job (tag=) is
    # seconds of work that tells nothing more about the schema.
    proc, base = start_server(url, "--workers", "1", max_sweep_members="500", max_dataset_bytes="50000000")
    try:
        with httpx.Client(base_url=base, headers={"Authorization": f"Bearer {key}"}, timeout=30) as c:
            scenario = {"defects": [{"location": "inner"}], "operation": {"mode": "prescribed"},
                        "simulation": {"duration": 0.5, "sample_rate": 20000}}
            job = c.post("/v1/jobs", json={"scenario": scenario}).json()
            assert wait_for(c, job["id"])["status"] == "succeeded"
        run = subprocess.run(
            [str(Path(sys.executable).parent / "schemathesis"), "run", f"{base}/openapi.json",
             "--header", f"Authorization: Bearer {key}", "--checks", "all", "--exclude-checks", CHECKS_EXCLUDED,
             # Correctness, not speed: an answer has two minutes however loaded the machine (a dataset
             # took 14 s under load, over the 10 s some schemathesis versions allow by default).
             "--max-examples", "25", "--generation-deterministic", "--request-timeout", "120",
             "--max-response-time", "120", "--no-color"],
            capture_output=True, text=True, timeout=900, cwd=tmp_path)
        assert run.returncode == 0, run.stdout[-6000:] + run.stderr[-2000:]
        selected = re.search(r"Selected: (\d+)/(\d+)\s+Tested: (\d+)", run.stdout)
        assert selected and len(set(selected.groups())) == 1, run.stdout[-3000:]  # every operation was tested
    finally:
        stop_server(proc)
