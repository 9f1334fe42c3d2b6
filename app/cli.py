"""``bench``: the command line of the virtual bearing test bench.

Exit codes: 0 success, 1 the simulation failed (diverged, unsupported), 2 bad input.
Every failure prints one line on stderr and writes no file.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from pydantic import ValidationError

from app.scenario.errors import one_line

EXIT_FAILED, EXIT_BAD_INPUT = 1, 2


class CliError(Exception):
    def __init__(self, message: str, code: int = EXIT_BAD_INPUT):
        super().__init__(message)
        self.code = code


def _read_scenario(path: str):
    from app.scenario import load_scenario

    try:
        text = sys.stdin.read() if path == "-" else Path(path).read_text()
    except OSError as exc:
        raise CliError(f"cannot read scenario {path}: {exc.strerror}") from None
    try:
        return load_scenario(json.loads(text))
    except json.JSONDecodeError as exc:
        raise CliError(f"{path} is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except ValidationError as exc:
        raise CliError(f"invalid scenario: {one_line(exc)}") from None


def _write_atomically(path: Path, write) -> None:
    """Write via a temporary file in the same folder, so a failure leaves no partial file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def cmd_simulate(args: argparse.Namespace) -> None:
    from tqdm import tqdm

    from app.engine import SimulationError, simulate

    scenario = _read_scenario(args.scenario)
    out = Path(args.output)
    if out.suffix != ".npz":
        raise CliError(f"output {out} must end in .npz")
    bar = tqdm(total=100, unit="%", desc="simulate", disable=args.quiet, file=sys.stderr,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}]")

    def progress(fraction: float) -> None:
        bar.update(round(100 * fraction) - bar.n)

    try:
        result = simulate(scenario, progress=progress)
    except SimulationError as exc:
        raise CliError(str(exc), EXIT_FAILED) from None
    finally:
        bar.close()
    _write_atomically(out, result.save_npz)
    if not args.quiet:
        n = result.channels["time"].size
        print(f"wrote {out}: {len(result.channels) - 1} channels x {n} samples at "
              f"{result.sample_rate:g} Hz in {result.wall_time:.2f} s", file=sys.stderr)


def cmd_frequencies(args: argparse.Namespace) -> None:
    from app.engine import fault_frequencies
    from app.scenario import lookup_bearing

    try:
        entry = lookup_bearing(args.bearing)
    except KeyError as exc:
        raise CliError(exc.args[0]) from None
    geometry = {
        "n_balls": args.n_balls or entry.n_balls,
        "ball_diameter": args.ball_diameter or entry.ball_diameter,
        "pitch_diameter": args.pitch_diameter or entry.pitch_diameter,
        "contact_angle_deg": entry.contact_angle_deg if args.contact_angle_deg is None else args.contact_angle_deg,
    }
    if args.speed_hz <= 0:
        raise CliError("--speed-hz must be positive")
    try:
        freqs = fault_frequencies(shaft_hz=args.speed_hz, **geometry)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.json:
        print(json.dumps({"bearing": entry.designation, **geometry, "hz": freqs.as_dict(),
                          "orders": freqs.orders().as_dict()}, indent=2))
        return
    print(f"{entry.designation} ({entry.description}) at {args.speed_hz:g} Hz")
    print(f"{'':6}{'Hz':>12}{'order':>10}")
    for name, hz in freqs.as_dict().items():
        print(f"{name.upper():6}{hz:12.4f}{hz / args.speed_hz:10.4f}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bench", description="Virtual bearing test bench.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("simulate", help="simulate one scenario and write its signals")
    p.add_argument("scenario", help="scenario JSON file, or - for standard input")
    p.add_argument("-o", "--output", required=True, help="output .npz file")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("frequencies", help="characteristic defect frequencies of a bearing")
    p.add_argument("--bearing", default="paper", help="catalog designation (default: paper)")
    p.add_argument("--speed-hz", type=float, required=True, help="shaft speed, Hz")
    p.add_argument("--n-balls", type=int, help="override the number of balls")
    p.add_argument("--ball-diameter", type=float, help="override the ball diameter, m")
    p.add_argument("--pitch-diameter", type=float, help="override the pitch diameter, m")
    p.add_argument("--contact-angle-deg", type=float, help="override the contact angle, degrees")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_frequencies)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except CliError as exc:
        print(f"bench {args.command}: error: {exc}", file=sys.stderr)
        return exc.code
    return 0


if __name__ == "__main__":
    sys.exit(main())
