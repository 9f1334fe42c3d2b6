"""How well a twin matches the recordings it was fitted to: one rig for all, and each alone.

    .venv/bin/python benchmarks/twin_fit.py --manifest PATH [--twin-out FILE] [--json]

Fits one twin to every recording of the manifest (as ``bench calibrate --manifest``), then a
twin to each faulty recording alone (its background from itself), and prints, per recording,
the band-energy profile's RMS difference, the RMS ratio, the kurtosis ratio and the fault line's
height in the squared envelope spectrum, for both, with the medians and how many records meet
the goals (profile within 3 dB RMS, RMS within 20 %, kurtosis within 25 %).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.twin.calibrate import calibrate  # noqa: E402
from app.twin.manifest import read_manifest  # noqa: E402


def row(fit) -> dict:
    c = fit.comparison
    return {"profile_rms_db": round(c.profile_rms_db, 2), "rms_ratio": round(c.rms_ratio, 3),
            "kurtosis_ratio": round(c.kurtosis_ratio, 3), "line_db_recording": fit.line_db_recording,
            "line_db_twin": fit.line_db_twin}


def meets(r: dict) -> bool:
    return r["profile_rms_db"] <= 3 and 0.8 <= r["rms_ratio"] <= 1.2 and 0.75 <= r["kurtosis_ratio"] <= 1.25


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--manifest", required=True)
    parser.add_argument("--twin-out", help="also write the one-rig twin here")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    recordings, designation = read_manifest(args.manifest)
    bearing = {"designation": designation}
    started = time.perf_counter()
    shared = calibrate(recordings, bearing)
    shared_seconds = time.perf_counter() - started
    if args.twin_out:
        Path(args.twin_out).write_text(json.dumps(shared.scenario, indent=2) + "\n")
    rows = {fit.name: {"id": fit.name, "one_rig": row(fit)} for fit in shared.records}
    for recording in recordings:
        if recording.defects:
            rows[recording.name]["alone"] = row(calibrate([recording], bearing).records[0])
    records = list(rows.values())
    summary = {}
    for key in ("one_rig", "alone"):
        fitted = [r[key] for r in records if key in r]
        summary[key] = {"profile_rms_db": float(np.median([f["profile_rms_db"] for f in fitted])),
                        "rms_ratio": float(np.median([f["rms_ratio"] for f in fitted])),
                        "kurtosis_ratio": float(np.median([f["kurtosis_ratio"] for f in fitted])),
                        "meeting_the_goals": f"{sum(meets(f) for f in fitted)}/{len(fitted)}"}
    if args.json:
        print(json.dumps({"records": records, "median": summary, "one_rig_seconds": round(shared_seconds, 1)},
                         indent=2))
        return
    print(f"one rig fitted to {len(recordings)} recordings in {shared_seconds:.0f} s; each faulty one alone after")
    print("             one rig for all                        each recording alone")
    print("recording    profile  RMS    kurt.  line rec/twin    profile  RMS    kurt.  line twin")
    for r in records:
        a = r["one_rig"]
        line = "" if a["line_db_recording"] is None else f"{a['line_db_recording']:5.1f}/{a['line_db_twin']:5.1f}"
        text = f"{r['id']:12s} {a['profile_rms_db']:5.1f}  {a['rms_ratio']:5.2f}  {a['kurtosis_ratio']:5.2f}  {line:12s}"
        if "alone" in r:
            b = r["alone"]
            text += f"    {b['profile_rms_db']:5.1f}  {b['rms_ratio']:5.2f}  {b['kurtosis_ratio']:5.2f}  " \
                    f"{b['line_db_twin']:5.1f}"
        print(text)
    for key, s in summary.items():
        print(f"median ({key.replace('_', ' ')}): profile {s['profile_rms_db']:.1f} dB, RMS ratio {s['rms_ratio']:.2f}, "
              f"kurtosis ratio {s['kurtosis_ratio']:.2f}; meeting the goals: {s['meeting_the_goals']}")


if __name__ == "__main__":
    main()
