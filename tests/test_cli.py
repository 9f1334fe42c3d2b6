import json
import subprocess
import sys

import numpy as np
import pytest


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
