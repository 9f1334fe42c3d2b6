import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def bench(*args, stdin=None):
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True, text=True,
                          input=stdin, timeout=300)


def test_simulate_writes_every_channel_and_the_scenario(tmp_path):
    scenario = {"name": "cli", "operation": {"mode": "prescribed"}, "defects": [{"location": "outer"}],
                "simulation": {"duration": 0.2, "sample_rate": 20000}}
    path = tmp_path / "s.json"
    path.write_text(json.dumps(scenario))
    out = tmp_path / "deep" / "out.npz"
    done = bench("simulate", str(path), "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert "100%" in done.stderr  # the progress bar ran to the end
    with np.load(out) as data:
        assert {"time", "omega", "load", "acc_x", "acc_y", "acc_pedestal_x", "acc_pedestal_y",
                "acc_sensor", "xs", "ys", "xp", "yp", "yb", "fx", "fy"} <= set(data.files)
        assert data["acc_x"].shape == (4000,)
        stored = json.loads(str(data["scenario"]))
        meta = json.loads(str(data["metadata"]))
    assert stored["name"] == "cli" and stored["defects"][0]["width"] == 0.001
    assert meta["sample_rate"] == 20000 and meta["units"]["acc_x"] == "m/s^2"


def test_simulate_reads_standard_input(tmp_path):
    out = tmp_path / "o.npz"
    done = bench("simulate", "-", "-o", str(out), "-q",
                 stdin='{"operation": {"mode": "prescribed"}, "simulation": {"duration": 0.05}}')
    assert done.returncode == 0 and out.exists() and done.stderr == ""


@pytest.mark.parametrize(
    "text, expected",
    [
        ('{"defects": [{"location": "ball", "ball": 12}]}', "defects[0].ball: ball 12 does not exist"),
        ('{"bearing": {"shaft": {"mass": -1, "damping": 1, "stiffness": 1}}}', "bearing.shaft.mass"),
        ('{"operation": {"mode": "prescribed"}, "simulation": {"duration": 30, "sample_rate": 100000}}',
         "simulation.duration"),
        ("{not json", "is not valid JSON"),
        ('{"drive": {"resistance": 0}}', "drive.resistance"),
    ],
)
def test_bad_input_gives_one_line_a_non_zero_exit_and_no_file(tmp_path, text, expected):
    path = tmp_path / "bad.json"
    path.write_text(text)
    out = tmp_path / "never.npz"
    done = bench("simulate", str(path), "-o", str(out), "-q")
    assert done.returncode != 0
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], done.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == [path]


def test_missing_scenario_file_is_a_clear_error(tmp_path):
    done = bench("simulate", str(tmp_path / "nope.json"), "-o", str(tmp_path / "o.npz"))
    assert done.returncode == 2 and "cannot read scenario" in done.stderr


def test_a_diverging_simulation_exits_1_without_a_file(tmp_path):
    scenario = {"operation": {"mode": "prescribed"},
                "simulation": {"duration": 0.2, "internal_step": 1e-5, "integrator": "rk4"},
                "bearing": {"resonator": {"mass": 1, "damping": 9424.8, "stiffness": 3.9e11}}}
    path = tmp_path / "d.json"
    path.write_text(json.dumps(scenario))
    done = bench("simulate", str(path), "-o", str(tmp_path / "o.npz"), "-q")
    assert done.returncode == 1 and "diverged at t =" in done.stderr
    assert not (tmp_path / "o.npz").exists()


def test_an_unwritable_output_is_refused_before_the_simulation_and_files_follow_the_umask(tmp_path):
    import os
    import stat

    done = bench("simulate", str(EXAMPLES / "case_a_outer.json"), "-o", "/proc/x.npz")
    assert done.returncode == 2 and "cannot write /proc/x.npz" in done.stderr and "Traceback" not in done.stderr
    assert "%|" not in done.stderr  # no progress bar: it never simulated
    out, pdf = tmp_path / "run.npz", tmp_path / "run.pdf"
    scenario = tmp_path / "short.json"
    scenario.write_text(json.dumps({"defects": [{"location": "outer"}], "operation": {"mode": "prescribed"},
                                    "simulation": {"duration": 1.0, "sample_rate": 10000}}))
    old = os.umask(0o022)
    try:
        assert bench("simulate", str(scenario), "-o", str(out), "--report", str(pdf), "-q").returncode == 0
    finally:
        os.umask(old)
    for path in (out, pdf):
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path.name  # readable by colleagues


@pytest.mark.parametrize("args", [("frequencies", "--speed-hz", "10", "--n-balls", "0"),
                                  ("frequencies", "--speed-hz", "-1"),
                                  ("sweep", str(EXAMPLES / "sweeps" / "outer_width_speed.json"), "-o", "x.h5",
                                   "--processes", "0")])
def test_zero_where_a_positive_number_is_needed_is_refused(args):
    done = bench(*args)
    assert done.returncode == 2 and "must be positive" in done.stderr


def test_serve_says_where_it_is_once_ready_and_ctrl_c_is_a_clean_exit(tmp_path):
    import signal
    import time

    from tests.service import free_port, log_tail, spawn

    port = free_port()
    proc = spawn("serve", "--no-auth", "--port", str(port), "--workers", "1",
                 "--database-url", f"sqlite:///{tmp_path / 'run.db'}")
    try:
        deadline = time.monotonic() + 180
        while "bench: serving" not in log_tail(proc) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        line = next(t for t in log_tail(proc).splitlines() if t.startswith("bench: serving"))
        assert f"http://127.0.0.1:{port}" in line and f"http://127.0.0.1:{port}/docs" in line and "1 workers" in line
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=90) == 0, log_tail(proc)
