"""Hostile input and other teams, against a real server on loopback: every probe of the security
review refused before it costs anything, and nothing of one team visible to another."""

import io
import json
import subprocess
import sys
import time
import zipfile
from datetime import UTC, datetime, timedelta

import httpx
import numpy as np
import pytest
import sqlalchemy

from tests.service import create_key, free_port, log_tail, spawn, start_server, stop_server, wait_for

pytestmark = pytest.mark.service

SHORT = {"defects": [{"location": "outer"}], "operation": {"mode": "prescribed"},
         "simulation": {"duration": 0.3, "sample_rate": 20000}, "outputs": ["acc_sensor", "acc_x"]}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('security') / 'bench.db'}"
    keys = {"alice": create_key(url, "alice", team="lab-a"), "carol": create_key(url, "carol", team="lab-a"),
            "bob": create_key(url, "bob", team="lab-b"), "ops": create_key(url, "ops", admin=True)}
    proc, base = start_server(url, "--workers", "1", max_queued_per_key="40")
    yield {"base": base, "keys": keys, "url": url, "proc": proc}
    stop_server(proc)


def client(server, who: str) -> httpx.Client:
    return httpx.Client(base_url=server["base"], headers={"Authorization": f"Bearer {server['keys'][who]}"},
                        timeout=30)


def rss_mb(pid: int) -> float:
    """Resident memory of a process, MB."""
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


def npy_entry(archive: zipfile.ZipFile, name: str, header_shape: tuple, data: bytes) -> None:
    """An .npy entry whose header declares ``header_shape`` float64 values, whatever ``data`` holds."""
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": "<f8", "fortran_order": False, "shape": header_shape})
    archive.writestr(f"{name}.npy", buffer.getvalue() + data)


def test_a_zip_bomb_and_a_lying_header_are_refused_before_they_cost_memory(server):
    bomb = io.BytesIO()
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        npy_entry(archive, "acc", (40_000_000,), bytes(320_000_000))  # 320 MB of zeros in a few hundred kB
    liar = io.BytesIO()
    with zipfile.ZipFile(liar, "w") as archive:
        npy_entry(archive, "time", (2**40,), bytes(800))
    params = {"format": "npz", "bearing": "6205", "speed_hz": 30, "sample_rate": 20000}
    before = rss_mb(server["proc"].pid)
    with client(server, "alice") as c:
        for upload, reason in ((bomb.getvalue(), "the limit is 20000000"), (liar.getvalue(), "declares"),
                               (b"PK\x03\x04 not really a zip", "not an NPZ"), (b"RIFF\x10\x00\x00\x00WAVEfmt ", None)):
            fmt = "wav" if upload.startswith(b"RIFF") else "npz"
            refused = c.post("/v1/analyses", params={**params, "format": fmt}, content=upload)
            assert refused.status_code == 422, refused.text
            assert refused.json()["errors"][0]["field"] == "body"
            assert reason is None or reason in refused.json()["detail"], refused.json()
        assert c.get("/v1/jobs").json()["jobs"] == []
    assert rss_mb(server["proc"].pid) - before < 50


def test_mat_bombs_are_refused_before_they_cost_memory(server, tmp_path):
    import zlib

    from tests.test_readers import bomb, double, write_mat73

    v5 = bomb(declared=100, actual=20_000_000)  # a variable of 100 values that inflates to 160 MB
    write_mat73(tmp_path / "b.mat", lambda f: (
        double(f, "x", np.zeros(64), compression="gzip", chunks=(1, 64)).id.write_direct_chunk(
            (0, 0), zlib.compress(bytes(160_000_000))),  # a 512-byte chunk that inflates to 160 MB
        double(f, "fs", 20000.0)))
    v73 = (tmp_path / "b.mat").read_bytes()
    assert len(v5) < 1_000_000 and len(v73) < 1_000_000
    params = {"format": "mat", "bearing": "6205", "speed_hz": 30, "sample_rate": 20000}
    before = rss_mb(server["proc"].pid)
    with client(server, "alice") as c:
        for upload, reason in ((v5, "decompresses to more than its declared size"),
                               (v73, "has a chunk that decompresses beyond its size")):
            refused = c.post("/v1/analyses", params=params, content=upload)
            assert refused.status_code == 422 and refused.json()["errors"][0]["field"] == "body", refused.text
            assert reason in refused.json()["detail"], refused.json()
        assert c.get("/v1/jobs").json()["jobs"] == []
    assert rss_mb(server["proc"].pid) - before < 50


def test_a_body_over_the_limit_is_refused_as_it_arrives(server):
    def chunks():
        for _ in range(300):  # 300 MB, chunked: no Content-Length to refuse it by
            yield b" " * 1_000_000

    before = rss_mb(server["proc"].pid)
    with client(server, "alice") as c:
        refused = c.post("/v1/jobs", content=chunks(), headers={"content-type": "application/json"})
        assert refused.status_code == 413
        upload = c.post("/v1/analyses", params={"format": "csv", "bearing": "6205", "speed_hz": 30},
                        content=chunks(), headers={"content-type": "text/csv"})
        assert upload.status_code == 413
    assert rss_mb(server["proc"].pid) - before < 50


def test_a_sweep_of_a_trillion_members_is_refused_from_its_axes(server):
    sweep = {"base": SHORT, "parameters": [{"path": p, "range": {"start": 1, "stop": 2, "num": 10_000}}
                                           for p in ("operation.speed_hz", "operation.load_n", "bearing.clearance")]}
    before = rss_mb(server["proc"].pid)
    with client(server, "alice") as c:
        refused = c.post("/v1/sweeps", json=sweep)
        assert refused.status_code == 422 and "1000000000000 members" in refused.json()["detail"]
        # Sweeps and analyses count against the key's queue cap (40 here) as jobs do.
        waiting = {"base": {**SHORT, "simulation": {"duration": 30, "sample_rate": 1000}}, "repetitions": 30,
                   "parameters": [{"path": "operation.speed_hz", "values": [10]}]}
        first = c.post("/v1/sweeps", json=waiting)
        assert first.status_code == 202
        assert c.post("/v1/sweeps", json=waiting).status_code == 429
        for _ in range(10):
            assert c.post("/v1/jobs", json={"scenario": SHORT, "cache": False}).status_code == 202
        assert c.post("/v1/jobs", json={"scenario": SHORT, "cache": False}).status_code == 429
        assert c.post("/v1/analyses", params={"format": "csv", "bearing": "6205", "speed_hz": 30,
                                              "sample_rate": 20000}, content=b"1\n2\n" * 2000).status_code == 429
        with client(server, "carol") as carol:  # the cap is per key, not per team
            assert carol.post("/v1/jobs", json={"scenario": SHORT, "cache": False}).status_code == 202
        assert c.post(f"/v1/sweeps/{first.json()['id']}/cancel").status_code == 200
        for job in c.get("/v1/jobs", params={"status": "queued", "limit": 500}).json()["jobs"]:
            c.post(f"/v1/jobs/{job['id']}/cancel")
    assert rss_mb(server["proc"].pid) - before < 50


@pytest.mark.parametrize("body, status, field", [
    (b"[" * 5000 + b"]" * 5000, 400, "body"),
    (b"", 422, "body"),
    (b"[1, 2]", 422, "body"),
    (b'{"scenario": {"name": "a\\u0000b"}}', 422, "body"),
    (b"{}", 422, "scenario"),
])
def test_malformed_json_bodies_are_problems_not_500s(server, body, status, field):
    with client(server, "alice") as c:
        refused = c.post("/v1/jobs", content=body, headers={"content-type": "application/json"})
        assert refused.status_code == status, refused.text
        assert refused.headers["content-type"] == "application/problem+json"
        assert field in [e["field"] for e in refused.json()["errors"]]
        swept = c.post("/v1/sweeps", content=body.replace(b"scenario", b"base"),
                       headers={"content-type": "application/json"})
        assert swept.status_code in (400, 422), swept.text


def test_what_a_worker_would_refuse_is_refused_at_submission(server):
    csv = b"time,acc\n" + b"".join(f"{i / 20000},{np.sin(i)}\n".encode() for i in range(5000))
    with client(server, "alice") as c:
        for params, field in (({"speed_hz": "inf"}, "speed_hz"), ({}, "speed_hz")):
            refused = c.post("/v1/analyses", params={"format": "csv", "bearing": "6205", **params}, content=csv,
                             headers={"content-type": "text/csv"})
            assert refused.status_code == 422 and refused.json()["errors"][0]["field"] == field, refused.text
        form = c.post("/v1/analyses", params={"format": "csv", "bearing": "6205", "speed_hz": 30}, content=csv,
                      headers={"content-type": "application/x-www-form-urlencoded"})
        assert form.status_code == 415  # what a cross-site form could send
        assert c.post("/v1/jobs", json={"scenario": SHORT, "priority": 50}).json()["errors"][0]["field"] == "priority"
        assert c.get("/v1/jobs", params={"tag": "a\x00b"}).status_code in (200, 400)  # never a 500
        assert c.post("/v1/sweeps", json={"name": "x\x00y", "base": SHORT, "parameters": [
            {"path": "operation.speed_hz", "values": [10]}]}).status_code == 422
    with client(server, "ops") as ops:
        job = ops.post("/v1/jobs", json={"scenario": SHORT, "priority": 50, "report": False})
        assert job.status_code == 202  # an admin may
        ops.post(f"/v1/jobs/{job.json()['id']}/cancel")


def test_a_team_sees_only_its_own_work(server):
    with client(server, "alice") as alice, client(server, "carol") as carol, client(server, "bob") as bob, \
            client(server, "ops") as ops:
        reported = {**SHORT, "simulation": {"duration": 1.0, "sample_rate": 20000}}  # long enough for a report
        mine = alice.post("/v1/jobs", json={"scenario": reported, "tags": ["iso"]}).json()
        assert wait_for(alice, mine["id"])["status"] == "succeeded"
        sweep = alice.post("/v1/sweeps", json={"base": SHORT, "tags": ["iso"], "parameters": [
            {"path": "operation.speed_hz", "values": [10, 12]}]}).json()
        for route in ("", "/result", "/signals", "/report.pdf", "/figures/ses.png"):
            assert bob.get(f"/v1/jobs/{mine['id']}{route}").status_code == 404, route
            assert carol.get(f"/v1/jobs/{mine['id']}{route}").status_code == 200, route
        for route in ("", "/jobs", "/report.pdf", "/dataset"):
            assert bob.get(f"/v1/sweeps/{sweep['id']}{route}").status_code == 404, route
        assert bob.post(f"/v1/sweeps/{sweep['id']}/cancel").status_code == 404
        assert bob.get("/v1/jobs", params={"tag": "iso"}).json()["jobs"] == []
        assert bob.get("/v1/datasets", params={"tag": "iso"}).status_code == 409  # nothing of his matches
        assert {j["id"] for j in carol.get("/v1/jobs", params={"tag": "iso"}).json()["jobs"]} >= {mine["id"]}
        assert ops.get(f"/v1/jobs/{mine['id']}").status_code == 200  # admins see every team
        # The same scenario from another team is simulated again, not answered from lab-a's result.
        again = bob.post("/v1/jobs", json={"scenario": reported}).json()
        assert again["cached_from"] is None
        assert carol.post("/v1/jobs", json={"scenario": reported}).json()["cached_from"] == mine["id"]
        compare = bob.post("/v1/analyses", params={"format": "csv", "bearing": "6205", "speed_hz": 30,
                                                   "sample_rate": 20000, "compare_with": mine["id"]},
                           content=b"1\n2\n" * 2000, headers={"content-type": "text/csv"})
        assert compare.status_code == 422 and compare.json()["errors"][0]["field"] == "compare_with"
        assert carol.post(f"/v1/sweeps/{sweep['id']}/cancel").status_code == 200  # a teammate may


def bench_keys(url: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app.cli", "keys", *args, "--database-url", url], capture_output=True,
                          text=True)


def test_a_channel_list_is_bounded_and_its_repeats_read_once(server):
    with client(server, "bob") as c:
        job = c.post("/v1/jobs", json={"scenario": {**SHORT, "simulation": {**SHORT["simulation"], "seed": 71}},
                                       "report": False}).json()
        assert wait_for(c, job["id"])["status"] == "succeeded"
        signals = f"/v1/jobs/{job['id']}/signals"
        repeated = c.get(signals, params={"channels": ",".join(["acc_x"] * 2000)})  # 2000 reads of one entry
        assert repeated.status_code == 422 and repeated.headers["content-type"] == "application/problem+json"
        assert repeated.json()["errors"][0]["field"] == "channels" and "at most 200" in repeated.json()["detail"]
        assert c.get(signals, params={"channels": ",".join(["x"] * 201)}).status_code == 422
        # Under the bound, repeats are dropped: each channel once, in the order first asked for.
        once = c.get(signals, params={"channels": "acc_sensor,acc_x,acc_sensor,time,acc_x", "format": "csv"})
        assert once.status_code == 200
        assert once.text.splitlines()[0].split(",") == ["time", "acc_sensor", "acc_x"]
        with np.load(io.BytesIO(c.get(signals, params={"channels": "acc_x,acc_x"}).content)) as npz:
            assert sorted(k for k in npz.files if k not in ("scenario", "metadata")) == ["acc_x", "time"]


def test_a_revoked_or_expired_key_is_refused(server):
    url = server["url"]
    revoked = create_key(url, "temp", team="lab-a")
    assert bench_keys(url, "revoke", "temp", "--team", "lab-a").returncode == 0
    expiring = bench_keys(url, "create", "old", "--expires", "30d")
    assert expiring.returncode == 0
    secret, key_id = expiring.stdout.strip(), expiring.stderr.split()[1]
    assert httpx.get(f"{server['base']}/v1/jobs", headers={"Authorization": f"Bearer {secret}"}).status_code == 200
    # Its expiry passes: a key may not be made expired (below), so the stored one is moved back.
    engine = sqlalchemy.create_engine(url)
    with engine.begin() as connection:
        connection.execute(sqlalchemy.text("UPDATE api_keys SET expires_at = :t WHERE id = :id"),
                           {"t": datetime.now(UTC).replace(tzinfo=None) - timedelta(minutes=1), "id": key_id})
    engine.dispose()
    for secret in (revoked, secret):
        refused = httpx.get(f"{server['base']}/v1/jobs", headers={"Authorization": f"Bearer {secret}"})
        assert refused.status_code == 401 and "revoked or expired" in refused.json()["detail"]
    listed = bench_keys(url, "list")
    assert listed.returncode == 0
    assert "revoked" in listed.stdout and "expired" in listed.stdout and "lab-b" in listed.stdout
    bad = bench_keys(url, "create", "x", "--team", "a b")
    assert bad.returncode == 2 and "team name" in bad.stderr


def test_keys_are_revoked_by_id_or_by_name_within_one_team(server):
    url, base = server["url"], server["base"]

    def answers(secret: str) -> int:
        return httpx.get(f"{base}/v1/jobs", headers={"Authorization": f"Bearer {secret}"}).status_code

    a, b, c = create_key(url, "dup", team="lab-a"), create_key(url, "dup", team="lab-b"), create_key(url, "dup")
    again = bench_keys(url, "create", "dup", "--team", "lab-a")
    assert again.returncode == 2 and "already has a key named 'dup'" in again.stderr and again.stdout == ""
    revoked = bench_keys(url, "revoke", "dup", "--team", "lab-a")
    assert revoked.returncode == 0, revoked.stderr
    assert (answers(a), answers(b), answers(c)) == (401, 200, 200)  # lab-a's only, not every "dup"
    assert bench_keys(url, "revoke", "dup").returncode == 0  # without --team: the default team's, as create
    assert (answers(b), answers(c)) == (200, 401)
    b_id = next(line.split()[0] for line in bench_keys(url, "list").stdout.splitlines()
                if line.split()[1:4] == ["dup", "lab-b", "no"] and line.endswith("valid"))
    assert bench_keys(url, "revoke", b_id, "--team", "lab-a").returncode == 2  # not lab-a's
    assert bench_keys(url, "revoke", b_id).returncode == 0 and answers(b) == 401  # by id, in any team
    missing = bench_keys(url, "revoke", "dup", "--team", "lab-b")
    assert missing.returncode == 2 and "no unrevoked key" in missing.stderr


def test_a_key_name_that_cannot_be_printed_or_an_expiry_in_the_past_is_refused(server):
    url = server["url"]
    before = bench_keys(url, "list").stdout
    for args, field in ((["", "--team", "lab-a"], "name"), (["   "], "name"), (["a\x1b[2Jb"], "name"),
                        (["tab\tname"], "name"), (["n" * 101], "name"), (["late", "--expires", "2020-01-01"], "expires"),
                        (["late", "--expires=-2d"], "expires")):
        refused = bench_keys(url, "create", *args)
        assert refused.returncode == 2 and f"error: {'--' if field == 'expires' else ''}{field}:" in refused.stderr, args
        assert refused.stdout == "", args  # no secret: no key
    assert bench_keys(url, "list").stdout == before
    # A name stored before these rules is listed escaped, not sent raw to the terminal.
    engine = sqlalchemy.create_engine(url)
    with engine.begin() as connection:
        connection.execute(sqlalchemy.text("INSERT INTO api_keys (id, name, key_hash, admin, created_at, team) "
                                           "VALUES (:id, :name, :hash, false, CURRENT_TIMESTAMP, 'old')"),
                           {"id": "e" * 32, "name": "evil\x1b[2J", "hash": "e" * 64})
    engine.dispose()
    listed = bench_keys(url, "list").stdout
    assert "\x1b" not in listed and "evil\\x1b[2J" in listed


def test_a_dataset_of_jobs_is_bounded_by_the_signals_it_would_read(tmp_path):
    # Two jobs of the same length, each some 400 kB of stored signals (time and acc_x, 50 000 float32
    # samples each): one fits under the limit, both do not.
    proc, base = start_server(f"sqlite:///{tmp_path / 'datasets.db'}", "--workers", "1", "--no-auth",
                              max_dataset_bytes="600000")
    scenario = {"operation": {"mode": "prescribed"}, "simulation": {"duration": 1.0, "sample_rate": 50000},
                "outputs": ["acc_x"]}
    try:
        with httpx.Client(base_url=base, timeout=60) as c:
            for seed, tag in ((1, "one"), (2, "other")):
                job = c.post("/v1/jobs", json={"scenario": {**scenario, "simulation": {**scenario["simulation"],
                                                                                       "seed": seed}},
                                               "tags": [tag]}).json()
                assert wait_for(c, job["id"], timeout=600)["status"] == "succeeded"
            assert c.get("/v1/datasets", params={"tag": "one", "format": "npz"}).status_code == 200
            for params in ({"tag": ""}, {}):  # every job: an empty tag is no filter
                refused = c.get("/v1/datasets", params=params)
                assert refused.status_code == 422 and refused.json()["errors"][0]["field"] == "tag", refused.text
                assert "the 2 matching jobs" in refused.json()["detail"]
                assert "BENCH_MAX_DATASET_BYTES" in refused.json()["detail"]
    finally:
        stop_server(proc)


def test_a_loopback_server_answers_its_own_names_only(tmp_path):
    proc, base = start_server(f"sqlite:///{tmp_path / 'hosts.db'}", "--no-workers", "--no-auth")
    try:
        assert httpx.get(f"{base}/v1/jobs").status_code == 200
        rebound = httpx.get(f"{base}/v1/jobs", headers={"Host": "attacker.example"})
        assert rebound.status_code == 400
        assert httpx.post(f"{base}/v1/jobs", content=json.dumps({"scenario": {}}),
                          headers={"content-type": "text/plain"}).status_code == 415
    finally:
        stop_server(proc)
    # On the IPv6 loopback: its own address (Host "[::1]:port", as every client writes it) is answered.
    port = free_port()
    proc = spawn("serve", "--host", "::1", "--port", str(port), "--no-workers", "--no-auth",
                 "--database-url", f"sqlite:///{tmp_path / 'hosts6.db'}")
    base = f"http://[::1]:{port}"
    try:
        deadline = time.monotonic() + 180
        own = None
        while own is None and time.monotonic() < deadline and proc.poll() is None:
            try:
                own = httpx.get(f"{base}/v1/jobs", timeout=10)  # any answer: the server is up
            except httpx.TransportError:
                time.sleep(0.2)
        assert own is not None, log_tail(proc)
        assert own.request.headers["host"] == f"[::1]:{port}" and own.status_code == 200, own.text
        assert httpx.get(f"{base}/v1/jobs", headers={"Host": "localhost"}).status_code == 200
        assert httpx.get(f"{base}/v1/jobs", headers={"Host": "attacker.example"}).status_code == 400
        while "bench: serving" not in log_tail(proc) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        assert f"bench: serving {base} " in log_tail(proc), log_tail(proc)  # a URL one can open
    finally:
        stop_server(proc)
