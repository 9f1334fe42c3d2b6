"""Diagnosis evaluation: this analysis and a plain peer pipeline on one labelled set of signals.

    .venv/bin/python benchmarks/diagnosis_eval.py [--per-cell 6] [--seed 3] [--processes 2]
        [--json out/diagnosis.json] [--figure docs/diagnosis_reliability.png] [--markdown]

The set is simulated by the engine: every defect kind and healthy bearings, on catalog bearings
(paper, 6205, 6203, uer204, mfpt), shaft speeds 8-40 Hz, radial loads 0.5-30 kN, random slip,
sensor noise from none to -5 dB SNR on the housing accelerometer, and half of the signals masked
by a strong discrete component (a gear-mesh-like tone at 23.3 x the shaft speed with two
harmonics, 3x the signal's RMS), as a lab's measurement would be.

The peer pipeline is the plain benchmark method of Smith & Randall (2015) for the CWRU data:
cepstral pre-whitening (discrete/random separation), the fast kurtogram's band, the squared
envelope spectrum, and the family (BPFO, BPFI, 2xBSF) whose first harmonics stand highest above
the spectrum's median.  It has no "healthy" answer, so it is scored on the faulty signals only.

The table gives the accuracy per SNR (all signals; faulty ones for both pipelines), the confusion
matrix, and the reliability of the confidence (predicted against observed accuracy, per bin).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.analysis import AnalysisOptions, analyze, fast_kurtogram, prewhiten, squared_envelope_spectrum  # noqa: E402
from app.analysis.constants import SIMULATED_SENSOR_NOISE  # noqa: E402
from app.analysis.faults import DEFECT_FAMILIES  # noqa: E402
from app.engine import fault_frequencies, simulate  # noqa: E402
from app.scenario import lookup_bearing  # noqa: E402
from benchmarks.calibration import fit, peer_family, rediagnose  # noqa: E402

CLASSES = ("outer race", "inner race", "ball", "healthy")
LOCATION = {"outer race": "outer", "inner race": "inner", "ball": "ball"}
SNRS = (None, 20.0, 10.0, 0.0, -5.0)
BEARINGS = ("paper", "6205", "6203", "uer204", "mfpt")
FS = 20000.0
DURATION = 2.0


def draw(rng: np.random.Generator, label: str, snr: float | None, masked: bool, index: int) -> dict:
    designation = str(rng.choice(BEARINGS))
    speed = float(rng.uniform(8, 40))
    defects = []
    if label != "healthy":
        defects = [{"location": LOCATION[label]}]
        if label != "ball":
            defects[0]["angle_deg"] = float(rng.uniform(-30, 30)) + (270 if label == "outer race" else 0)
    scenario = {"name": f"eval {index}", "bearing": {"designation": designation, "slip": {"mode": "random"}},
                "defects": defects,
                "operation": {"mode": "prescribed", "speed_hz": speed, "load_n": -float(rng.uniform(500, 30000)),
                              "cage_angle_deg": "random"},
                "simulation": {"duration": DURATION, "sample_rate": FS, "seed": int(rng.integers(0, 2**31))},
                "outputs": ["acc_sensor"]}
    if snr is not None:
        scenario["noise"] = {"snr_db": snr, "channels": ["acc_sensor"]}
    return {"index": index, "label": label, "snr": snr, "masked": masked, "designation": designation,
            "speed": speed, "scenario": scenario, "mask_seed": int(rng.integers(0, 2**31))}


def signal_of(case: dict) -> np.ndarray:
    x = simulate(case["scenario"])["acc_sensor"].astype(float)
    if case["masked"]:
        rng = np.random.default_rng(case["mask_seed"])
        t = np.arange(x.size) / FS
        mesh = 23.3 * case["speed"]
        tone = sum(np.cos(2 * np.pi * k * mesh * t + rng.uniform(0, 2 * np.pi)) / k for k in (1, 2, 3))
        x = x + 3 * np.std(x) * tone / np.std(tone)
    return x


def peer(x: np.ndarray, case: dict) -> str:
    """Smith & Randall's plain benchmark method (see the module docstring)."""
    b = lookup_bearing(case["designation"])
    f = fault_frequencies(b.n_balls, b.ball_diameter, b.pitch_diameter, case["speed"], b.contact_angle_deg)
    white = prewhiten(x)
    band = fast_kurtogram(white, FS).band
    return peer_family(*squared_envelope_spectrum(white, FS, band), f)


def evaluate(case: dict) -> dict:
    x = signal_of(case)
    b = lookup_bearing(case["designation"])
    started = time.perf_counter()
    # The engine's signal is noise-free: the sensor's noise is added as for every simulation's analysis.
    a = analyze(x, FS, b.geometry, speed_hz=case["speed"], options=AnalysisOptions(sensor_noise=SIMULATED_SENSOR_NOISE))
    seconds = time.perf_counter() - started
    features = {f.name: f.score for f in a.families if f.name in DEFECT_FAMILIES}
    return {**{k: v for k, v in case.items() if k != "scenario"}, "ours": a.diagnosis.label,
            "confidence": a.diagnosis.confidence, "reason": a.diagnosis.reason, "peer": peer(x, case),
            "features": features, "impulsiveness": a.impulsiveness, "seconds": seconds}


def cases(per_cell: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for snr in SNRS:
        for masked in (False, True):
            for label in CLASSES:
                for _ in range(per_cell):
                    out.append(draw(rng, label, snr, masked, len(out)))
    return out


def snr_name(snr) -> str:
    return "none" if snr is None else f"{snr:g} dB"


def table(records: list[dict]) -> str:
    lines = ["| SNR | signals | ours, all | ours, faulty | peer, faulty | ours, masked faulty | peer, masked faulty |"
             " mean confidence when right / wrong |", "|---|---|---|---|---|---|---|---|"]
    for snr in SNRS:
        rows = [r for r in records if r["snr"] == snr]
        faulty = [r for r in rows if r["label"] != "healthy"]
        masked = [r for r in faulty if r["masked"]]

        def share(subset, key):
            return f"{100 * np.mean([r[key] == r['label'] for r in subset]):.0f} %" if subset else "-"

        right = [r["confidence"] for r in rows if r["ours"] == r["label"]]
        wrong = [r["confidence"] for r in rows if r["ours"] != r["label"]]
        lines.append(f"| {snr_name(snr)} | {len(rows)} | {share(rows, 'ours')} | {share(faulty, 'ours')} | "
                     f"{share(faulty, 'peer')} | {share(masked, 'ours')} | {share(masked, 'peer')} | "
                     f"{np.mean(right) if right else float('nan'):.2f} / {np.mean(wrong) if wrong else float('nan'):.2f} |")
    lines += ["", "Confusion (rows: truth, columns: our answer):", "",
              "| truth | " + " | ".join(CLASSES) + " |", "|---|" + "---|" * len(CLASSES)]
    for truth in CLASSES:
        counts = [sum(r["label"] == truth and r["ours"] == guess for r in records) for guess in CLASSES]
        lines.append(f"| {truth} | " + " | ".join(str(c) for c in counts) + " |")
    lines += ["", "Reliability of the confidence:", "", "| confidence | signals | observed accuracy |", "|---|---|---|"]
    for low, high in reliability_bins():
        inside = [r for r in records if low <= r["confidence"] < high or (high == 1.0 and r["confidence"] == 1.0)]
        if inside:
            lines.append(f"| {low:.1f}-{high:.1f} | {len(inside)} | "
                         f"{100 * np.mean([r['ours'] == r['label'] for r in inside]):.0f} % |")
    return "\n".join(lines)


def reliability_bins():
    edges = np.linspace(0.2, 1.0, 9)
    return list(zip([0.0] + list(edges[1:-1]), list(edges[1:])))


def figure(records: list[dict], path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.27, 3.6))
    ax, bx = fig.subplots(1, 2)
    centres, observed, counts = [], [], []
    for low, high in reliability_bins():
        inside = [r for r in records if low <= r["confidence"] < high or (high == 1.0 and r["confidence"] == 1.0)]
        if inside:
            centres.append(np.mean([r["confidence"] for r in inside]))
            observed.append(np.mean([r["ours"] == r["label"] for r in inside]))
            counts.append(len(inside))
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="perfect calibration")
    ax.plot(centres, observed, "o-", color="C0", label="this analysis")
    for c, o, n in zip(centres, observed, counts):
        ax.annotate(str(n), (c, o), textcoords="offset points", xytext=(4, -10), fontsize=7)
    ax.set(xlim=(0, 1), ylim=(0, 1.02), xlabel="predicted confidence", ylabel="observed accuracy",
           title="Reliability (points: signals per bin)")
    ax.legend(fontsize=7, loc="upper left")
    names = [snr_name(s) for s in SNRS]
    x = np.arange(len(SNRS))
    for shift, key, label in ((-0.2, "ours", "this analysis"), (0.2, "peer", "peer pipeline")):
        values = [100 * np.mean([r[key] == r["label"] for r in records if r["snr"] == s and r["label"] != "healthy"])
                  for s in SNRS]
        bx.bar(x + shift, values, width=0.4, label=label)
    bx.set(xticks=x, xticklabels=names, ylim=(0, 105), xlabel="sensor SNR", ylabel="accuracy on faulty signals [%]",
           title="Accuracy against noise (half masked)")
    bx.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=150)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-cell", type=int, default=6, help="signals per class, SNR and masking")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--figure", type=Path)
    parser.add_argument("--fit", action="store_true", help="fit the calibration on this set alone, print it, "
                        "and score the set with it (the shipped one is fitted on real and simulated signals "
                        "together: benchmarks/real_recordings.py --calibrate)")
    args = parser.parse_args()
    todo = cases(args.per_cell, args.seed)
    started = time.perf_counter()
    with Pool(args.processes) as pool:
        records = []
        for record in pool.imap_unordered(evaluate, todo):
            records.append(record)
            print(f"[{len(records)}/{len(todo)}] {record['label']:10} snr {snr_name(record['snr']):7} "
                  f"{'masked' if record['masked'] else '      '} -> {record['ours']:10} ({record['confidence']:.2f}), "
                  f"peer {record['peer']}", file=sys.stderr, flush=True)
    records.sort(key=lambda r: r["index"])
    if args.fit:
        calibration = fit(records)
        print(f"fitted: {calibration}")
        rediagnose(records, calibration)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(records, indent=1))
    if args.figure:
        figure(records, args.figure)
    print(table(records))
    print(f"\n{len(records)} signals of {DURATION:g} s at {FS:g} Hz in {time.perf_counter() - started:.0f} s; "
          f"analysis median {np.median([r['seconds'] for r in records]):.2f} s")


if __name__ == "__main__":
    main()
