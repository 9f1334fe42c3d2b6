"""Train on the bench, classify the real machine: a classifier that never saw a real record.

    .venv/bin/pip install -e '.[benchmarks]'    # scikit-learn
    .venv/bin/python benchmarks/sim_to_real.py --manifest PATH [--twin FILE] [--seeds N] [--json]

1. A training set from a sweep of the twin alone (``examples/twins/cwru_drive_end.json`` by
   default): fault location none / outer / inner / ball, the EDM widths 0.178, 0.356 and 0.533
   mm, the manifest's lowest and highest speed, ``--seeds`` seeds (the twin's random slip and
   noise differ with each), ``--backgrounds`` levels of the twin's background noise (its power
   times 1, 4 and 16: a machine is not always as quiet as the records it was fitted to), at the
   manifest's sample rate; 2 s each, cut in 1 s windows.
2. Features of each window from the project's own analysis (``app.analysis.analyze``): each
   defect family's line score, where the demodulation band lies, and (``--features all``) the
   impulsiveness, the raw and in-band kurtosis and the crest factor.  The calibrated diagnosis
   itself is not used.
3. A random forest (scikit-learn) trained on them classifies every 1 s window of every record of
   the manifest; a record's answer is its windows' majority.  No real record enters the training.
4. The same pipeline trained on the uncalibrated rig (the twin without its measurement chain,
   with the paper's shaft and 20 dB of white sensor noise), the baseline: what the twin brings.

It prints accuracy per record, per location and per Smith & Randall grade, and the confusion
matrix; ``--json`` prints one object with a ``records`` list (``id``, ``truth``, the
``predicted`` location by majority, ``window_accuracy``) and the ``accuracy`` figures, and the
same for the uncalibrated rig under ``baseline``.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.analysis import analyze  # noqa: E402
from app.analysis.metrics import signal_metrics  # noqa: E402
from app.engine import simulate  # noqa: E402
from app.engine.frequencies import BearingGeometry  # noqa: E402
from app.scenario import load_scenario  # noqa: E402
from app.twin.manifest import edm_defects, read_manifest  # noqa: E402

TWIN = ROOT / "examples" / "twins" / "cwru_drive_end.json"
LABELS = ("healthy", "outer race", "inner race", "ball")
WIDTHS_IN = (0.007, 0.014, 0.021)
SECONDS = 2.0
WINDOW_S = 1.0
FAMILIES = ("BPFO", "BPFI", "2xBSF")


def baseline_rig(twin: dict) -> dict:
    """The uncalibrated rig: the twin's scenario without its chain, the paper's shaft, 20 dB of
    white sensor noise (as the old CWRU-like example)."""
    rig = copy.deepcopy(twin)
    rig.pop("transmission", None)
    rig["bearing"].pop("shaft", None)
    rig["noise"] = {"snr_db": 20, "channels": ["acc_sensor"]}
    return rig


def with_background(rig: dict, factor: float) -> dict:
    """The rig with ``factor`` times its background noise power: the twin's noise PSD, or the
    baseline's white noise (its SNR lowered by 10 log10 factor)."""
    rig = copy.deepcopy(rig)
    chain = rig.get("transmission")
    if chain and chain.get("noise"):
        chain["noise"]["psd"] = [p * factor for p in chain["noise"]["psd"]]
    elif rig.get("noise", {}).get("snr_db") is not None:
        rig["noise"]["snr_db"] -= 10 * np.log10(factor)
    return rig


def training_scenarios(rig: dict, speeds: tuple[float, float], fs: float, seeds: int,
                       backgrounds: tuple[float, ...], widths_in: tuple[float, ...] = WIDTHS_IN) -> list[tuple[str, dict]]:
    """(label, scenario) of the sweep: every location and width at both speeds, each background
    level and each seed; healthy with three times the seeds, so that each label has about as
    many windows."""
    out = []
    for factor in backgrounds:
        noisy = with_background(rig, factor)
        for label in LABELS:
            widths = (None,) if label == "healthy" else widths_in
            for width in widths:
                for speed in speeds:
                    for seed in range(seeds * (3 if label == "healthy" else 1)):
                        scenario = copy.deepcopy(noisy)
                        scenario["defects"] = edm_defects(label, width)
                        scenario["operation"]["speed_hz"] = speed
                        scenario["simulation"] = {"duration": SECONDS, "sample_rate": fs, "seed": 1000 + seed}
                        out.append((label, scenario))
    return out


FEATURE_SETS = ("all", "lines")


def features(x: np.ndarray, fs: float, speed_hz: float, geometry: BearingGeometry, kind: str = "all") -> list[float]:
    """``all``: the families' line scores, impulsiveness, kurtoses, crest factor and band;
    ``lines``: the line scores and the band only (nothing that grows with the impacts' level)."""
    a = analyze(x, fs, geometry, speed_hz=speed_hz)
    scores = {f.name: f.score for f in a.families}
    lines = [*(scores.get(name, 0.0) for name in FAMILIES), 2 * a.band[0] / fs, 2 * a.band[1] / fs]
    if kind == "lines":
        return lines
    raw = signal_metrics(x)
    return lines + [float(np.log1p(max(a.impulsiveness, 0.0))), float(np.log(raw.kurtosis)),
                    float(np.log(max(a.band_kurtosis, 1e-3) + 3.0)), raw.crest_factor]


def windows(x: np.ndarray, fs: float) -> list[np.ndarray]:
    n = int(WINDOW_S * fs)
    return [x[i:i + n] for i in range(0, x.size - n + 1, n)]


def _simulated_features(job) -> tuple[str, list[list[float]]]:
    label, scenario, kind = job
    result = simulate(scenario)
    fs = scenario["simulation"]["sample_rate"]
    geometry = _geometry(scenario)
    x = result.channels["acc_sensor"]
    return label, [features(w, fs, scenario["operation"]["speed_hz"], geometry, kind) for w in windows(x, fs)]


def _geometry(scenario: dict) -> BearingGeometry:
    b = load_scenario(scenario).bearing
    return BearingGeometry(b.n_balls, b.ball_diameter, b.pitch_diameter, b.contact_angle_deg)


def train(rig: dict, speeds, fs: float, seeds: int, backgrounds, widths, kind: str, workers: int):
    from sklearn.ensemble import RandomForestClassifier

    X, y = [], []
    with ProcessPoolExecutor(workers) as pool:
        jobs = [(label, scenario, kind) for label, scenario in training_scenarios(rig, speeds, fs, seeds, backgrounds, widths)]
        for label, rows in pool.map(_simulated_features, jobs):
            X += rows
            y += [label] * len(rows)
    model = RandomForestClassifier(n_estimators=300, min_samples_leaf=2, random_state=0)
    model.fit(np.array(X), np.array(y))
    return model, len(X)


def classify(model, records, entries, geometry, kind: str) -> list[dict]:
    out = []
    for recording, entry in zip(records, entries):
        rows = [features(w, recording.fs, recording.speed_hz, geometry, kind)
                for w in windows(recording.x, recording.fs)]
        predicted = list(model.predict(np.array(rows)))
        votes = {label: predicted.count(label) for label in LABELS}
        majority = max(LABELS, key=lambda label: (votes[label], -LABELS.index(label)))
        out.append({"id": recording.name, "truth": entry["truth"], "grade": entry.get("sr2015_grade"),
                    "predicted": majority, "window_accuracy": predicted.count(entry["truth"]) / len(predicted),
                    "windows": len(predicted)})
    return out


def accuracies(records: list[dict]) -> dict:
    def share(rows):
        return None if not rows else sum(r["predicted"] == r["truth"] for r in rows) / len(rows)

    clear = [r for r in records if (r["grade"] or "").startswith("Y") or r["truth"] == "healthy"]
    return {"records": share(records), "clearly_diagnosable": share(clear),
            "windows": float(np.mean([r["window_accuracy"] for r in records])),
            "per_location": {label: share([r for r in records if r["truth"] == label]) for label in LABELS},
            "per_grade": {g: share([r for r in records if (r["grade"] or "-")[:1] == g]) for g in ("Y", "P", "N")},
            "confusion": {t: {p: sum(r["truth"] == t and r["predicted"] == p for r in records) for p in LABELS}
                          for t in LABELS}}


def run(rig: dict, records, entries, geometry, speeds, fs, seeds, backgrounds, widths, kind, workers) -> dict:
    started = time.perf_counter()
    model, n = train(rig, speeds, fs, seeds, backgrounds, widths, kind, workers)
    classified = classify(model, records, entries, geometry, kind)
    return {"training_windows": n, "seconds": round(time.perf_counter() - started, 1), "records": classified,
            "accuracy": accuracies(classified)}


def table(name: str, result: dict) -> str:
    lines = [f"{name}: trained on {result['training_windows']} simulated windows in {result['seconds']} s",
             "  record     truth        grade  predicted    windows right"]
    for r in result["records"]:
        lines.append(f"  {r['id']:10s} {r['truth']:12s} {r['grade'] or '-':6s} {r['predicted']:12s} "
                     f"{r['window_accuracy']:.2f}")

    def pct(v):
        return "-" if v is None else f"{100 * v:.0f} %"

    a = result["accuracy"]
    lines.append(f"  records right {pct(a['records'])}, clearly diagnosable (grade Y and healthy) "
                 f"{pct(a['clearly_diagnosable'])}, windows {pct(a['windows'])}")
    lines.append("  per location: " + ", ".join(f"{k} {pct(v)}" for k, v in a["per_location"].items()))
    lines.append("  per grade: " + ", ".join(f"{k} {pct(v)}" for k, v in a["per_grade"].items()))
    lines.append("  confusion (rows truth, columns predicted: " + ", ".join(LABELS) + ")")
    for t in LABELS:
        lines.append(f"    {t:12s} " + " ".join(f"{a['confusion'][t][p]:3d}" for p in LABELS))
    return "\n".join(lines)


def main() -> None:
    import os

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--manifest", required=True)
    parser.add_argument("--twin", default=str(TWIN))
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--backgrounds", default="1,4,16",
                        help="background noise power factors of the training sweep (default 1,4,16)")
    parser.add_argument("--widths", default=",".join(str(w) for w in WIDTHS_IN),
                        help="notch widths of the training sweep, inches (default CWRU's 0.007,0.014,0.021)")
    parser.add_argument("--features", choices=FEATURE_SETS, default="all",
                        help="all (default), or lines: the families' line scores and the band only")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    try:
        import sklearn  # noqa: F401
    except ImportError:
        raise SystemExit("scikit-learn is needed: .venv/bin/pip install -e '.[benchmarks]'") from None
    twin = json.loads(Path(args.twin).read_text())
    records, _ = read_manifest(args.manifest)
    entries = json.loads(Path(args.manifest).read_text())["files"]
    fs = float(np.median([r.fs for r in records if r.defects]))
    speeds = (min(r.speed_hz for r in records), max(r.speed_hz for r in records))
    geometry = _geometry(twin)
    backgrounds = tuple(float(f) for f in args.backgrounds.split(","))
    widths = tuple(float(w) for w in args.widths.split(","))
    options = (args.seeds, backgrounds, widths, args.features, args.workers)
    calibrated = run(twin, records, entries, geometry, speeds, fs, *options)
    baseline = run(baseline_rig(twin), records, entries, geometry, speeds, fs, *options)
    if args.json:
        print(json.dumps({**calibrated, "baseline": baseline}, indent=2))
    else:
        print(table(f"twin {Path(args.twin).name}", calibrated))
        print()
        print(table("uncalibrated rig (baseline)", baseline))


if __name__ == "__main__":
    main()
