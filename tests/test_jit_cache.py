"""The compiled kernels are cached on disk: a second process loads them and compiles nothing."""

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow  # compiles every kernel into an empty cache (about a minute)


def test_a_second_process_loads_the_kernels_instead_of_compiling_them(tmp_path):
    scenario = tmp_path / "bench.json"
    scenario.write_text(json.dumps({"defects": [{"location": "ball"}], "operation": {"mode": "bench"},
                                    "simulation": {"duration": 0.01}}))
    # A cache of its own, empty: the first process compiles whatever the checkout's cache holds.
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "NUMBA_DEBUG_CACHE": "1"}
    logs = []
    for run in range(2):
        done = subprocess.run([sys.executable, "-m", "app.cli", "simulate", str(scenario), "-o",
                               str(tmp_path / f"out{run}.npz"), "-q"], env=env, capture_output=True, text=True,
                              timeout=600, check=True)
        logs.append([line for line in (done.stdout + done.stderr).splitlines() if line.startswith("[cache]")])
    first, second = logs
    kernel = "integrate_chunk_exponential"
    assert any("data saved" in line and kernel in line for line in first)
    assert any("data loaded" in line and kernel in line for line in second)
    assert not any("saved" in line for line in second), [line for line in second if "saved" in line]
