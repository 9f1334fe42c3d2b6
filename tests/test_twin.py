"""The twin: the measurement chain in the engine, and ``bench calibrate`` recovering a rig it
was given, refusing bad input, and reproducing the shipped CWRU twin."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from app.cli import main
from app.engine import simulate
from app.engine.transmission import apply_path, coloured_noise, path_response
from app.scenario import load_scenario
from app.twin.calibrate import harmonic_amplitudes
from app.twin.compare import band_profile, compare

ROOT = Path(__file__).resolve().parents[1]
MEASURED = ROOT.parent / "shared" / "measured"
SHIPPED = ROOT / "examples" / "twins" / "cwru_drive_end.json"
OUTER = {"location": "outer", "angle_deg": 270, "width": 0.0003556, "depth": 0.000279}

# A rig the calibration is asked to find: one path mode, harmonics, a sloping noise floor.
KNOWN = {"direct": 0.05, "modes": [{"frequency_hz": 3200.0, "damping_ratio": 0.06, "gain": 40.0}],
         "harmonics": [{"order": 1, "amplitude": 0.4, "phase_deg": 10.0}, {"order": 2, "amplitude": 0.15}],
         "noise": {"frequency_hz": [20.0, 6000.0], "psd": [2e-4, 2e-5]}}


def test_the_path_is_flat_at_dc_and_direct_plus_gain_at_each_mode():
    h = path_response(np.array([0.0, 3200.0]), 48000.0, 0.05, [(3200.0, 0.06, 40.0)])
    assert abs(h[0]) == pytest.approx(0.05, abs=0.01) and abs(h[1]) == pytest.approx(40.05, rel=0.01)


def test_the_path_is_causal():
    fs, x = 12000.0, np.zeros(4096)
    x[-10] = 1.0  # an impulse near the end: a circular filter would ring at the start
    y = apply_path(x, fs, 0.0, [(1000.0, 0.02, 10.0)])
    assert np.max(np.abs(y[:-10])) == 0.0 and np.max(np.abs(y[-10:])) > 0.1  # causal: nothing before the impulse


def test_coloured_noise_follows_its_table():
    fs = 12000.0
    frequency, psd = [100.0, 1000.0, 5000.0], [1e-3, 1e-4, 1e-5]
    x = coloured_noise(600_000, fs, frequency, psd, np.random.default_rng(1))
    measured = band_profile(x, fs, 5000.0)
    grid = np.linspace(0.5, 5000, 100_000)
    level = np.exp(np.interp(np.log(np.maximum(grid, 100.0)), np.log(frequency), np.log(psd)))
    expected = [10 * np.log10(np.trapezoid(level[(grid >= lo) & (grid < lo + 500)], grid[(grid >= lo) & (grid < lo + 500)]))
                for lo in range(0, 5000, 500)]
    assert np.max(np.abs(measured - expected)) < 0.5


def scenario(transmission=None, seed=0, duration=1.0, defects=(OUTER,)):
    document = {"bearing": {"designation": "6205", "slip": {"mode": "random"}}, "defects": list(defects),
                "operation": {"mode": "prescribed", "speed_hz": 29.95, "load_n": -2000},
                "simulation": {"duration": duration, "sample_rate": 12000, "seed": seed},
                "outputs": ["acc_sensor", "acc_x"]}
    if transmission is not None:
        document["transmission"] = transmission
    return document


def test_the_chain_changes_acc_sensor_only_and_repeats_with_its_seed():
    bare, twin = simulate(scenario()), simulate(scenario(KNOWN))
    again = simulate(scenario(KNOWN))
    assert np.array_equal(bare.channels["acc_x"], twin.channels["acc_x"])
    assert not np.allclose(bare.channels["acc_sensor"], twin.channels["acc_sensor"])
    assert np.array_equal(twin.channels["acc_sensor"], again.channels["acc_sensor"])
    lines = harmonic_amplitudes(twin.channels["acc_sensor"], 12000.0, 29.95, 2)
    assert lines[0] == pytest.approx(0.4, rel=0.15) and lines[1] == pytest.approx(0.15, rel=0.3)


def test_a_scenario_without_a_chain_keeps_its_hash():
    assert "transmission" not in load_scenario({}).canonical_json()
    assert load_scenario(scenario(KNOWN)).content_hash() != load_scenario(scenario()).content_hash()


@pytest.mark.parametrize("noise, field", [({"frequency_hz": [1.0, 2.0], "psd": [1e-4]}, "transmission.noise.psd"),
                                          ({"frequency_hz": [2.0, 1.0], "psd": [1e-4, 1e-4]},
                                           "transmission.noise.frequency_hz"),
                                          ({"frequency_hz": [1.0, 2.0], "psd": [0.0, 1e-4]}, "transmission.noise.psd")])
def test_a_bad_noise_table_names_its_field(noise, field):
    from app.scenario.errors import one_line

    with pytest.raises(ValidationError) as caught:
        load_scenario(scenario({"noise": noise}))
    assert one_line(caught.value).startswith(field)


@pytest.mark.slow
def test_calibrate_recovers_the_rig_of_a_simulated_recording(tmp_path):
    """A recording made by a known twin (shaft damping ratio 0.2, one path mode): the fit finds
    its mode, its harmonics and its noise, and its own twin matches the recording."""
    truth = scenario(KNOWN, seed=7, duration=3.0)
    truth["bearing"]["shaft"] = {"mass": 3.2638, "stiffness": 7.42e7,
                                 "damping": 0.2 * 2 * math.sqrt(7.42e7 * 3.2638)}
    recording = simulate(truth)
    path = tmp_path / "recording.npz"
    recording.save_npz(path)
    out = tmp_path / "twin.json"
    code = main(["calibrate", str(path), "--bearing", "6205", "--speed-hz", "29.95", "--channel", "acc_sensor",
                 "--defect", json.dumps(OUTER), "-o", str(out), "--json", "-q"])
    assert code == 0
    twin = json.loads(out.read_text())
    chain = twin["transmission"]
    strongest = max(chain["modes"], key=lambda m: abs(m["gain"]))
    assert strongest["frequency_hz"] == pytest.approx(3200, rel=0.05)
    amplitudes = {h["order"]: h["amplitude"] for h in chain["harmonics"]}
    assert amplitudes[1] == pytest.approx(0.4, rel=0.1) and amplitudes[2] == pytest.approx(0.15, rel=0.25)
    fitted = simulate({**twin, "defects": [OUTER], "simulation": {**twin["simulation"], "seed": 3}})
    c = compare(recording.channels["acc_sensor"], fitted.channels["acc_sensor"], 12000.0)
    assert c.profile_rms_db < 2.0 and 0.85 < c.rms_ratio < 1.15 and 0.75 < c.kurtosis_ratio < 1.25


def short_recording(tmp_path, seconds: float) -> Path:
    path = tmp_path / "short.csv"
    t = np.arange(int(seconds * 12000)) / 12000
    np.savetxt(path, np.column_stack([t, np.sin(2 * np.pi * 100 * t)]), delimiter=",", header="time,acc",
               comments="")
    return path


def refused(tmp_path, capsys, recording: Path, *options: str) -> str:
    """``bench calibrate`` of ``recording`` exits 2 and writes no twin; its error line."""
    out = tmp_path / "t.json"
    assert main(["calibrate", str(recording), "--bearing", "6205", "-o", str(out), "-q", *options]) == 2
    assert not out.exists()
    return capsys.readouterr().err


@pytest.mark.parametrize("extra, message", [
    (["--defect", "{not json"], "--defect '{not json' is neither a JSON defect nor none"),
    (["--defect", "[1]"], "a defect is a JSON object"),
    (["--defect", '{"location": "outer", "width": 0.5}'], "defects[0].width: defect width 0.5 m must be smaller"),
    (["--defect", '{"location": "outer"}', "--defect", "none", "--defect", "none"], "--defect given 3 times"),
    ([], "--defect is needed"),
])
def test_calibrate_refuses_bad_conditions_naming_them(tmp_path, capsys, extra, message):
    assert message in refused(tmp_path, capsys, short_recording(tmp_path, 2.0), "--speed-hz", "30", *extra)


def test_calibrate_refuses_a_recording_too_short_and_a_contradicted_speed(tmp_path, capsys):
    error = refused(tmp_path, capsys, short_recording(tmp_path, 0.2), "--speed-hz", "30", "--defect", "none")
    assert "holds 0.2 s: at least 0.5 s" in error
    result = simulate(scenario(duration=0.6) | {"outputs": ["acc_sensor", "omega"]})
    result.save_npz(tmp_path / "r.npz")
    error = refused(tmp_path, capsys, tmp_path / "r.npz", "--speed-hz", "40", "--defect", "none",
                    "--channel", "acc_sensor")
    assert "speed 40 Hz contradicts the file's 29.95 Hz (the omega column)" in error


def test_calibrate_needs_a_faulty_recording(tmp_path, capsys):
    error = refused(tmp_path, capsys, short_recording(tmp_path, 2.0), "--speed-hz", "30", "--defect", "none")
    assert "no recording of a faulty bearing" in error


@pytest.mark.slow
def test_the_shipped_twin_is_what_the_manifest_gives(tmp_path):
    if not (MEASURED / "manifest.json").exists():
        pytest.skip(f"the CWRU recordings are not here ({MEASURED}): the twin cannot be refitted")
    out = tmp_path / "twin.json"
    assert main(["calibrate", "--manifest", str(MEASURED / "manifest.json"), "-o", str(out), "-q", "--no-check"]) == 0
    fitted, shipped = json.loads(out.read_text()), json.loads(SHIPPED.read_text())

    def numbers(value, path=""):
        if isinstance(value, dict):
            for k in value:
                yield from numbers(value[k], f"{path}.{k}")
        elif isinstance(value, list):
            for i, v in enumerate(value):
                yield from numbers(v, f"{path}[{i}]")
        else:
            yield path, value

    a, b = dict(numbers(fitted)), dict(numbers(shipped))
    assert a.keys() == b.keys()
    for key, value in a.items():  # a least-squares fit on another machine's floating point: 0.1 %
        if isinstance(value, float):
            assert value == pytest.approx(b[key], rel=1e-3, abs=1e-9), key
        else:
            assert value == b[key], key


def test_the_shipped_twin_puts_an_outer_race_fault_in_cwrus_resonance_band():
    """Run as the rule says (a defect and a speed added), the twin's impacts ring where CWRU's
    drive-end records do, 2.5-4 kHz; the bare model's ring at its 1.2 kHz contact mode."""
    twin = json.loads(SHIPPED.read_text())
    assert load_scenario(twin).transmission is not None and twin["defects"] == []
    faulty = {**twin, "defects": [OUTER], "operation": {**twin["operation"], "speed_hz": 29.95},
              "simulation": {**twin["simulation"], "duration": 1.0}}
    profile = band_profile(simulate(faulty)["acc_sensor"], 12000.0, 5500.0)  # 500 Hz bands
    assert 2500 <= 500 * int(np.argmax(profile)) < 4000
    bare = simulate(scenario(duration=1.0))
    assert 1000 <= 500 * int(np.argmax(band_profile(bare["acc_sensor"], 12000.0, 5500.0))) < 1500


def test_a_manifest_reads_compressed_recordings_and_maps_edm_faults(tmp_path):
    import lzma

    from app.twin.conditions import CalibrationError
    from app.twin.manifest import read_manifest

    t = np.arange(12000) / 12000
    text = "time,acc\n" + "\n".join(f"{a:.9f},{np.sin(2 * np.pi * 700 * a):.6f}" for a in t)
    (tmp_path / "a.csv.xz").write_bytes(lzma.compress(text.encode()))
    (tmp_path / "b.csv").write_text(text)
    entries = [{"id": "a", "file": "a.csv.xz", "compression": "xz", "unit": "g", "rpm": 1797, "bearing": "6205",
                "truth": "outer race", "fault_size_in": 0.007},
               {"id": "b", "file": "b.csv", "speed_hz": 29.95, "bearing": "6205", "defects": []}]
    (tmp_path / "m.json").write_text(json.dumps({"files": entries}))
    recordings, bearing = read_manifest(tmp_path / "m.json")
    assert bearing == "6205" and [r.name for r in recordings] == ["a", "b"]
    assert recordings[0].defects == [{"location": "outer", "angle_deg": 270, "width": 0.0001778, "depth": 0.000279}]
    assert recordings[0].speed_hz == pytest.approx(29.95) and recordings[0].fs == pytest.approx(12000, rel=1e-4)
    assert np.max(recordings[0].x) == pytest.approx(9.80665, rel=1e-3) and np.max(recordings[1].x) == pytest.approx(1.0)
    (tmp_path / "many.json").write_text(json.dumps({"files": entries * 101}))
    with pytest.raises(CalibrationError, match="1 to 200 entries"):
        read_manifest(tmp_path / "many.json")
    entries[0]["truth"] = "cage"
    (tmp_path / "bad.json").write_text(json.dumps({"files": entries}))
    with pytest.raises(CalibrationError, match="truth 'cage'"):
        read_manifest(tmp_path / "bad.json")
