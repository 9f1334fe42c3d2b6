"""Sweep designs, their expansion into validated member scenarios, and the dataset writer."""

import json
import subprocess
import sys
import tracemalloc

import h5py
import numpy as np
import pytest

from app.sweeps import design
from app.sweeps.dataset import DatasetError, labels, write_dataset
from app.sweeps.models import SweepInvalid, SweepRequest, design_values, expand
from tests.helpers import EXAMPLES

BASE = {"defects": [{"location": "outer"}], "operation": {"mode": "prescribed"},
        "simulation": {"duration": 0.2, "sample_rate": 20000}, "outputs": ["acc_x"]}


def sweep(parameters, **fields) -> SweepRequest:
    return SweepRequest.model_validate({"base": BASE, "parameters": parameters, **fields})


def test_a_three_by_three_factorial_has_nine_members_with_every_combination():
    request = sweep([{"path": "defects[0].width", "values": [0.0005, 0.001, 0.002]},
                     {"path": "operation.speed_hz", "range": {"start": 10, "stop": 30, "num": 3}}])
    members = expand(request, 1000)
    assert len(members) == 9
    combos = {(m.scenario.defects[0].width, m.scenario.operation.speed_hz) for m in members}
    assert combos == {(w, s) for w in (0.0005, 0.001, 0.002) for s in (10.0, 20.0, 30.0)}
    assert len({m.scenario.simulation.seed for m in members}) == 9  # each member its own noise seed


def test_a_latin_hypercube_uses_every_stratum_of_every_range_once_and_the_seed_fixes_it():
    parameters = [{"path": "operation.speed_hz", "range": {"start": 5, "stop": 25}},
                  {"path": "defects[0].width", "range": {"start": 1e-4, "stop": 1e-2, "scale": "log"}},
                  {"path": "bearing.designation", "values": ["paper", "6205"]}]
    request = sweep(parameters, design={"type": "latin_hypercube", "samples": 20, "seed": 3})
    points = design_values(request)
    speeds = np.array([p["operation.speed_hz"] for p in points])
    widths = np.log(np.array([p["defects[0].width"] for p in points]))
    for values, lo, hi in ((speeds, 5, 25), (widths, np.log(1e-4), np.log(1e-2))):
        strata = np.floor((values - lo) / (hi - lo) * 20).astype(int)
        assert sorted(strata) == list(range(20))
    assert sorted(p["bearing.designation"] for p in points).count("paper") == 10
    assert design_values(request) == points
    other = sweep(parameters, design={"type": "latin_hypercube", "samples": 20, "seed": 4})
    assert design_values(other) != points


def test_random_designs_and_repetitions_are_reproducible_and_distinct():
    request = sweep([{"path": "operation.load_n", "range": {"start": -40000, "stop": -10000}}],
                    design={"type": "random", "samples": 5, "seed": 9}, repetitions=3)
    members = expand(request, 1000)
    assert len(members) == 15 and len({m.scenario.simulation.seed for m in members}) == 15
    assert [m.scenario.simulation.seed for m in expand(request, 1000)] == [m.scenario.simulation.seed for m in members]
    assert all(-40000 <= m.scenario.operation.load_n <= -10000 for m in members)


def test_one_invalid_combination_rejects_the_sweep_and_names_it():
    request = sweep([{"path": "defects[0].width", "values": [0.001, 0.2]},  # 0.2 m: wider than the race
                     {"path": "operation.speed_hz", "values": [10, 20]}])
    with pytest.raises(SweepInvalid) as caught:
        expand(request, 1000)
    fields = {e["field"] for e in caught.value.errors}
    assert fields == {"members[2]", "members[3]"}
    assert "defects[0].width=0.2" in str(caught.value) and "defects[0].width" in caught.value.errors[0]["message"]
    with pytest.raises(SweepInvalid, match="the limit is 3"):
        expand(sweep([{"path": "operation.speed_hz", "values": [1, 2]}], repetitions=2), 3)


@pytest.mark.parametrize("bad, message", [
    ({"parameters": [{"path": "defects[0]..width", "values": [1]}]}, "not a field path"),
    ({"parameters": [{"path": "operation.speed_hz"}]}, "either values or range"),
    ({"parameters": [{"path": "operation.speed_hz", "range": {"start": 5, "stop": 1, "num": 2}}]}, "greater"),
    ({"parameters": [{"path": "operation.speed_hz", "range": {"start": 1, "stop": 5}}]}, "range.num"),
    ({"parameters": [{"path": "operation.speed_hz", "values": [1]}], "design": {"type": "random"}}, "samples"),
])
def test_malformed_sweeps_are_refused_with_the_reason(bad, message):
    with pytest.raises(ValueError, match=message):
        SweepRequest.model_validate({"base": BASE, **bad})


def test_a_path_the_base_scenario_cannot_take_names_the_member():
    with pytest.raises(SweepInvalid, match=r"no element \[1\]"):
        expand(sweep([{"path": "defects[1].width", "values": [0.001]}]), 10)
    document = {}
    design.set_path(document, "operation.speed_hz", 7.0)
    assert document == {"operation": {"speed_hz": 7.0}}


def synthetic_rows(n: int, samples: int):
    scenario = json.loads(expand(sweep([{"path": "operation.speed_hz", "values": [10]}]), 1)[0].scenario.canonical_json())
    rng = np.random.default_rng(0)
    for i in range(n):
        data = {"time": np.arange(samples) / 20000.0, "acc_x": rng.standard_normal(samples).astype(np.float32)}
        yield labels(scenario, f"job{i}", i, 0, {"operation.speed_hz": 10.0}), data


@pytest.mark.parametrize("fmt", ["h5", "npz"])
def test_a_fifty_member_dataset_is_written_with_memory_for_a_few_members(tmp_path, fmt):
    samples = 250_000  # 1 MB of float32 per member: 50 MB in all
    tracemalloc.start()
    write_dataset(tmp_path / f"d.{fmt}", fmt, synthetic_rows(50, samples), 50, ["acc_x"], {"sample_rate": 20000.0})
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 12e6, f"peak {peak / 1e6:.1f} MB for a 50 MB dataset"
    expected = np.stack([d["acc_x"] for _, d in synthetic_rows(50, samples)])
    if fmt == "h5":
        with h5py.File(tmp_path / "d.h5") as f:
            stored, names = f["signals/acc_x"][:], f["labels/job_id"][:].astype(str)
    else:
        with np.load(tmp_path / "d.npz") as f:
            stored, names = f["signals__acc_x"], f["labels__job_id"].astype(str)
    assert np.array_equal(stored, expected) and list(names) == [f"job{i}" for i in range(50)]


def test_members_of_different_lengths_cannot_be_stacked(tmp_path):
    rows = [next(synthetic_rows(1, 100)), next(synthetic_rows(1, 200))]
    with pytest.raises(DatasetError, match="differ in length"):
        write_dataset(tmp_path / "d.h5", "h5", iter(rows), 2, ["acc_x"], {})
    assert not (tmp_path / "d.h5").exists()


@pytest.mark.slow  # about a minute: two worker processes compile and run nine members
def test_bench_sweep_runs_locally_on_two_processes_into_a_labelled_dataset(tmp_path):
    out = tmp_path / "sweep.h5"
    done = subprocess.run([sys.executable, "-m", "app.cli", "sweep", str(EXAMPLES / "sweeps" / "outer_width_speed.json"),
                           "-o", str(out), "--processes", "2"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "wrote" in done.stderr and "100%" in done.stderr
    request = SweepRequest.model_validate_json((EXAMPLES / "sweeps" / "outer_width_speed.json").read_text())
    members = expand(request, 100)
    from app.engine import simulate

    with h5py.File(out) as f:
        assert f["signals/acc_sensor"].shape == (9, 20000) and f.attrs["sample_rate"] == 20000
        widths, speeds = f["labels/width"][:], f["labels/speed_hz"][:]
        assert [(m.scenario.defects[0].width, m.scenario.operation.speed_hz) for m in members] == list(zip(widths, speeds))
        assert list(f["labels/seed"][:]) == [m.scenario.simulation.seed for m in members]
        direct = simulate(members[4].scenario)["acc_sensor"].astype(np.float32)
        assert np.array_equal(f["signals/acc_sensor"][4], direct)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"base": BASE, "parameters": [{"path": "defects[0].width", "values": [0.5]}]}))
    refused = subprocess.run([sys.executable, "-m", "app.cli", "sweep", str(bad), "-o", str(tmp_path / "x.h5")],
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "members[0]" in refused.stderr and not (tmp_path / "x.h5").exists()


def test_a_round_spall_is_labelled_with_its_width_as_length_and_the_labels_are_numbers(tmp_path):
    from app.scenario import load_scenario

    scenario = load_scenario({"defects": [{"location": "outer", "width": 0.0005}]}).model_dump(mode="json")
    row = labels(scenario, "job0", 0, 0, {})
    assert scenario["defects"][0]["length"] is None and row["length"] == 0.0005
    data = {"time": np.arange(10) / 1e3, "acc_x": np.zeros(10, dtype=np.float32)}
    write_dataset(tmp_path / "d.h5", "h5", iter([(row, data)]), 1, ["acc_x"], {})
    with h5py.File(tmp_path / "d.h5") as f:
        assert f["labels/length"][0] == 0.0005
