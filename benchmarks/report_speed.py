"""Time to analyse and render the full report of a 10 s, 50 kHz result.

    .venv/bin/python benchmarks/report_speed.py [--duration 10]
"""

import argparse
import tempfile
import time
from pathlib import Path

from app.analysis import analyze_result
from app.engine import simulate
from app.reports import report_figures, report_for_simulation, write_pdf, write_pngs


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args()
    result = simulate({"defects": [{"location": "inner"}], "operation": {"mode": "prescribed"},
                       "simulation": {"duration": args.duration, "sample_rate": 50000},
                       "outputs": ["acc_sensor", "omega", "load"]})
    analyze_result(result)  # warm-up: imports, FFT plans
    started = time.perf_counter()
    analysis = analyze_result(result)
    analysed = time.perf_counter()
    report = report_for_simulation(result, analysis=analysis)
    figures = report_figures(report)
    built = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        pages = write_pdf(report, Path(folder) / "report.pdf", figures)
        rendered = time.perf_counter()
        write_pngs(report, folder, figures)
        pngs = time.perf_counter()
    n = result["acc_sensor"].size
    print(f"{args.duration:g} s at 50 kHz ({n} samples), inner-race defect, channel acc_sensor:")
    print("| step | wall s |\n|---|---|")
    print(f"| analysis (kurtogram, SES, fault families, metrics) | {analysed - started:.2f} |")
    print(f"| figures built (once, shared by the PDF and the PNGs) | {built - analysed:.2f} |")
    print(f"| PDF report, {pages} pages | {rendered - built:.2f} |")
    print(f"| PNG figures | {pngs - rendered:.2f} |")
    print(f"| total | {pngs - started:.2f} |")
    print(f"(simulation itself: {result.wall_time:.2f} s)")


if __name__ == "__main__":
    main()
