"""Fault-frequency families in a squared envelope spectrum, and the diagnosis they support.

A family is a base frequency with its harmonics and, where the physics puts them, sidebands:
inner race BPFI +- shaft frequency (the defect turns through the load zone once per revolution),
ball 2 x BSF +- FTF (the defective ball turns with the cage).  Each harmonic is searched within a
relative tolerance that covers slip (1-2 % in real bearings) and judged by its height over the
local median of the spectrum and over the sensor's noise; each spectral line is evidence for one
family at most.  The diagnosis is a calibrated probability over outer race, inner race, ball and
healthy.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from app.engine.frequencies import FaultFrequencies

# Families that name a defect, with what they mean.
DEFECT_FAMILIES = {"BPFO": "outer race", "BPFI": "inner race", "2xBSF": "ball"}


@dataclass(frozen=True)
class FamilySpec:
    name: str
    base: float  # Hz (or orders)
    harmonics: int
    sideband: float = 0.0  # spacing of the sidebands around each harmonic, 0 = none
    sideband_label: str = ""


@dataclass
class Line:
    """One searched line: harmonic ``order`` of a family, or its sideband ``offset`` (-1, +1).

    ``ratio_db`` is its height over the local floor of the spectrum, ``snr_db`` its amplitude over
    the sensor noise's power in the band (how a real sensor would see it), both in dB.
    ``detected`` is the verdict after attribution: a spectral line explained better by another
    family's line (``shared_with``) is that family's evidence, not this one's.
    """

    order: int
    offset: int
    expected: float
    found: float
    amplitude: float
    ratio_db: float
    detected: bool
    snr_db: float = 0.0
    shared_with: str | None = None


def _line_weight(line: Line) -> float:
    """Harmonic k weighs 1/sqrt(k); a sideband half its harmonic."""
    return 1.0 / np.sqrt(line.order) * (0.5 if line.offset else 1.0)


# A line's height counts up to this (dB over the local floor): beyond it a line is simply clear,
# and a noise-free spectrum's 80 dB lines must not outweigh a real one's 20 dB by a factor of four.
HEIGHT_CAP_DB = 30.0
# A line this far below the strongest defect line (dB, as the heights: 20 log10 of the SES) is
# the spectrum's residue, not evidence: a noise-free outer-race spectrum has "BPFI" at -90 dB, an
# inner-race one the load zone's ball passes at BPFO 34 dB below BPFI.
RELATIVE_FLOOR_DB = 30.0
COMB_ORDERS = 3  # sidebands of a modulation comb that claim their lines (searched: the first only)
STRENGTH_CAP_DB = 60.0  # the sensor SNR of a family's strongest line counts up to this


@dataclass
class FamilyResult:
    name: str
    base: float
    lines: list[Line] = field(default_factory=list)
    sideband_label: str = ""
    sideband: float = 0.0  # spacing of the modulation comb around each harmonic (0: none)
    resolvable: bool = True  # False: the record holds fewer than three periods; nothing was searched

    def comb_misfit(self, frequency: float) -> float:
        """How well this family's modulation comb (k base + m sideband, |m| <= COMB_ORDERS, k up
        to the harmonics searched) explains a line at ``frequency``: the relative distance.  An
        inner race's SES holds BPFI +- several shaft orders, and those lines are its own,
        whatever other family's harmonic they fall near."""
        orders = COMB_ORDERS if self.sideband else 0
        return min(abs(frequency - (k * self.base + m * self.sideband)) / frequency
                   for k in range(1, len(self.harmonics) + 1) for m in range(-orders, orders + 1))

    @property
    def strongest(self) -> float:
        return max((line.amplitude for line in self.lines if line.detected), default=0.0)

    @property
    def harmonics(self) -> list[Line]:
        return [line for line in self.lines if line.offset == 0]

    @property
    def n_detected(self) -> int:
        return sum(line.detected for line in self.harmonics)

    @property
    def n_sidebands_detected(self) -> int:
        return sum(line.detected for line in self.lines if line.offset != 0)

    @property
    def score(self) -> float:
        """Evidence from the lines, 0 to 1: each detected line's height (capped at HEIGHT_CAP_DB)
        weighted by :func:`_line_weight`, against what every searched line at the cap would give."""
        full = sum(_line_weight(line) for line in self.lines)
        got = sum(_line_weight(line) * min(line.ratio_db, HEIGHT_CAP_DB) / HEIGHT_CAP_DB
                  for line in self.lines if line.detected)
        return got / full if full else 0.0

    @property
    def strength(self) -> float:
        """The sensor SNR of the strongest detected harmonic over STRENGTH_CAP_DB, 0 to 1: how far
        above a real sensor's noise the family stands (a healthy bearing's varying compliance
        is periodic at BPFO too, but tens of dB weaker than a defect's impacts)."""
        detected = [line.snr_db for line in self.harmonics if line.detected]
        return min(max(max(detected, default=0.0), 0.0), STRENGTH_CAP_DB) / STRENGTH_CAP_DB

    def as_dict(self) -> dict:
        return {"name": self.name, "base": self.base, "sideband": self.sideband_label,
                "resolvable": self.resolvable, "detected_harmonics": self.n_detected,
                "detected_sidebands": self.n_sidebands_detected, "score": self.score, "strength": self.strength,
                "lines": [asdict(line) for line in self.lines]}


@dataclass(frozen=True)
class Diagnosis:
    """The verdict: ``label`` (outer race, inner race, ball or healthy), the family behind it, its
    probability ``confidence`` and the probability of every answer (``probabilities``)."""

    label: str
    family: str | None
    confidence: float
    reason: str
    probabilities: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)


def fault_families(freqs: FaultFrequencies, harmonics: int = 5) -> list[FamilySpec]:
    """The families of docs/model.md, section 9, for one set of characteristic frequencies."""
    return [
        FamilySpec("BPFO", freqs.bpfo, harmonics),
        FamilySpec("BPFI", freqs.bpfi, harmonics, sideband=freqs.shaft, sideband_label="±f_r"),
        FamilySpec("2xBSF", 2 * freqs.bsf, harmonics, sideband=freqs.ftf, sideband_label="±FTF"),
        FamilySpec("BSF", freqs.bsf, harmonics),
        FamilySpec("FTF", freqs.ftf, harmonics),
        FamilySpec("shaft", freqs.shaft, harmonics),
    ]


def resolvable(spec: FamilySpec, length: float) -> bool:
    """Whether a record of ``length`` (s, or revolutions for orders) holds three periods of the
    family's base frequency and of its sidebands' spacing."""
    slowest = min(spec.base, spec.sideband) if spec.sideband else spec.base
    return slowest > 0 and length * slowest >= 3.0


def _search(freqs, spectrum, target, tolerance, resolution, threshold_db, floor_level,
            noise_power) -> tuple[float, float, float, float, bool]:
    half_width = max(tolerance * target, 1.5 * resolution)
    inside = (freqs >= target - half_width) & (freqs <= target + half_width)
    if not inside.any():
        return target, 0.0, 0.0, 0.0, False
    i = np.flatnonzero(inside)[np.argmax(spectrum[inside])]
    # Local median: a window 10 search widths wide (at least 20 bins) around the line.
    window = max(10 * half_width, 20 * resolution)
    around = (freqs >= target - window) & (freqs <= target + window) & ~inside
    floor = max(np.median(spectrum[around]) if around.any() else 0.0, floor_level)
    ratio = 20 * np.log10(spectrum[i] / floor) if floor > 0 and spectrum[i] > 0 else 0.0
    snr = 10 * np.log10(spectrum[i] / noise_power) if noise_power > 0 and spectrum[i] > 0 else STRENGTH_CAP_DB
    detected = ratio >= threshold_db and snr >= 0.0
    return float(freqs[i]), float(spectrum[i]), float(ratio), float(snr), bool(detected)


def evaluate_families(freqs: np.ndarray, spectrum: np.ndarray, families: list[FamilySpec],
                      tolerance: float = 0.02, threshold_db: float = 6.0, floor: float = 0.0,
                      noise_power: float = 0.0, relative_floor_db: float = RELATIVE_FLOOR_DB) -> list[FamilyResult]:
    """Search every harmonic (and sideband) of every family in a spectrum, and attribute each
    spectral line to one family at most.

    Parameters
    ----------
    freqs, spectrum : the SES (Hz or orders, and amplitude)
    families : what to search, see :func:`fault_families` (earlier families win ties)
    tolerance : relative half-width of the search band (slip), at least 1.5 bins
    threshold_db : height over the local median above which a line counts as detected
    floor : lowest floor the height is taken against (the SES level of the sensor's noise)
    noise_power : the sensor noise's power in the band (SES units): a line below it is no line a
        sensor would show, and a line's ``snr_db`` is taken against it
    relative_floor_db : a line this far below the strongest defect line does not count

    A line found by two families (4 x BPFO and 3 x 2BSF of the paper bearing; a BPFI sideband on a
    BPFO harmonic) counts for the one whose expected frequency it matches most closely, a
    harmonic before a sideband, a defect family before the descriptive ones (BSF, FTF, shaft);
    a sideband counts only beside its detected carrier.
    """
    resolution = freqs[1] - freqs[0]
    nyquist = freqs[-1]
    results = []
    for spec in families:
        result = FamilyResult(spec.name, spec.base, sideband_label=spec.sideband_label, sideband=spec.sideband)
        for k in range(1, spec.harmonics + 1):
            offsets = (0, -1, 1) if spec.sideband else (0,)
            for offset in offsets:
                target = k * spec.base + offset * spec.sideband
                if target <= 0 or target > nyquist:
                    continue
                found, amplitude, ratio, snr, detected = _search(freqs, spectrum, target, tolerance, resolution,
                                                                 threshold_db, floor, noise_power)
                result.lines.append(Line(k, offset, target, found, amplitude, ratio, detected, snr))
        results.append(result)
    _attribute(results, tolerance, resolution)
    _relative_floor(results, relative_floor_db)
    for result in results:  # a sideband needs its carrier
        carriers = {line.order for line in result.harmonics if line.detected}
        for line in result.lines:
            if line.offset and line.order not in carriers:
                line.detected = False
    return results


def _attribute(results: list[FamilyResult], tolerance: float, resolution: float) -> None:
    """Each detected spectral line to the family whose line explains it best (see above)."""
    candidates = [(rank, r.name, line) for rank, r in enumerate(results) for line in r.lines if line.detected]

    def misfit(entry):
        # A defect family before the others (BSF, FTF, shaft only describe), then the closest match,
        # a harmonic before a sideband.
        rank, name, line = entry
        return (name not in DEFECT_FAMILIES,
                abs(line.found - line.expected) / line.expected + (tolerance / 4 if line.offset else 0.0), rank)

    for entry in candidates:
        _, name, line = entry
        rivals = [other for other in candidates if other[2] is not line and other[2].detected
                  and abs(other[2].found - line.found) <= max(tolerance * line.found, 1.5 * resolution)]
        best = min(rivals + [entry], key=misfit)
        if best is not entry:
            line.detected, line.shared_with = False, best[1]
            continue
        # A defect family's line that a stronger defect family's comb explains better.
        if name in DEFECT_FAMILIES:
            own = abs(line.found - line.expected) / line.expected
            for other in results:
                if other.name in DEFECT_FAMILIES and other.name != name and other.strongest > line.amplitude \
                        and other.comb_misfit(line.found) < own:
                    line.detected, line.shared_with = False, other.name
                    break


def _relative_floor(results: list[FamilyResult], relative_floor_db: float) -> None:
    strongest = max((line.amplitude for r in results if r.name in DEFECT_FAMILIES for line in r.lines
                     if line.detected), default=0.0)
    for r in results:
        for line in r.lines:
            if line.detected and line.amplitude < strongest * 10 ** (-relative_floor_db / 20):
                line.detected = False


@dataclass(frozen=True)
class Calibration:
    """The diagnosis' logistic model: a defect family's logit is ``score_weight`` x its score plus
    ``strength_weight`` x its strength; healthy's is ``healthy_logit``.  Fitted by maximum
    likelihood on the labelled evaluation set (``benchmarks/diagnosis_eval.py --fit``)."""

    score_weight: float
    strength_weight: float
    healthy_logit: float


# benchmarks/diagnosis_eval.py --per-cell 8 --seed 3 --fit (320 signals; evaluated on seed 4: docs/validation.md)
CALIBRATION = Calibration(score_weight=13.94, strength_weight=31.73, healthy_logit=20.56)


def diagnose(results: list[FamilyResult], calibration: Calibration = CALIBRATION) -> Diagnosis:
    """The probabilities of outer race, inner race, ball and healthy, and the most probable.

    Each defect family's evidence is its lines (:attr:`FamilyResult.score`, after attribution)
    and how far above a real sensor's noise it stands (:attr:`FamilyResult.strength`); healthy
    is the answer when no family has either.  A softmax over the calibrated logits gives
    probabilities whose confidence means what it says on the evaluation set (docs/validation.md).
    """
    defect = [r for r in results if r.name in DEFECT_FAMILIES and r.resolvable]
    unresolved = [r.name for r in results if r.name in DEFECT_FAMILIES and not r.resolvable]
    short = f"; {', '.join(unresolved)} not searched: the record is too short for them" if unresolved else ""
    logits = {r.name: calibration.score_weight * r.score + calibration.strength_weight * r.strength for r in defect}
    logits["healthy"] = calibration.healthy_logit
    top = max(logits.values())
    weights = {name: math.exp(value - top) for name, value in logits.items()}
    total = sum(weights.values())
    probabilities = {DEFECT_FAMILIES.get(name, name): round(w / total, 4) for name, w in weights.items()}
    best = max(logits, key=logits.get)
    confidence = round(weights[best] / total, 3)
    strongest = max(defect, key=lambda r: logits[r.name])
    if best == "healthy":
        return Diagnosis("healthy", None, confidence,
                         f"no defect family stands out: the strongest, {strongest.name}, has {strongest.n_detected} "
                         f"of {len(strongest.harmonics)} harmonics (evidence {strongest.score:.2f}, "
                         f"{STRENGTH_CAP_DB * strongest.strength:.0f} dB over the sensor noise){short}", probabilities)
    family = next(r for r in defect if r.name == best)
    sidebands = f", {family.n_sidebands_detected} {family.sideband_label} sidebands" if family.sideband_label else ""
    return Diagnosis(DEFECT_FAMILIES[best], best, confidence,
                     f"{best}: {family.n_detected} of {len(family.harmonics)} harmonics{sidebands}; evidence "
                     f"{family.score:.2f}, strongest line {STRENGTH_CAP_DB * family.strength:.0f} dB over the "
                     f"sensor noise{short}", probabilities)
