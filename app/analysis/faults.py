"""Fault-frequency families in a squared envelope spectrum, and the diagnosis they support.

A family is a base frequency with its harmonics and, where the physics puts them, sidebands:
inner race BPFI +- shaft frequency (the defect turns through the load zone once per revolution),
ball 2 x BSF +- FTF (the defective ball turns with the cage).  Each harmonic is searched within a
relative tolerance that covers slip and judged by how far it stands out of the local scatter of
the spectrum (a ratio of the signal's own powers: nothing depends on its unit); each spectral
line is evidence for one family at most.  The diagnosis is a calibrated probability over outer
race, inner race, ball and healthy, or "undetermined" where no answer is probable enough.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.special import erfcinv, gammaincc, gammaincinv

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

    ``ratio_db`` is the power of the strongest bin of the search window over the local median
    (dB).  ``significance`` is how unlikely noise is to reach it: the Gaussian-equivalent z of
    the chance that the largest of the window's bins of a line-free averaged spectrum stands as
    high over the local floor.  It is a ratio of powers of the signal, so the same for the signal
    in g or in m/s^2.
    ``counted`` is whether it is evidence at all: at least COUNT_SIGMA, and not explained better
    by another family's line (``shared_with``), which it is then that family's evidence;
    ``detected``, whether it is also a line on its own (DETECTION_SIGMA), as reports show them.
    """

    order: int
    offset: int
    expected: float
    found: float
    amplitude: float
    ratio_db: float
    detected: bool
    significance: float = 0.0
    shared_with: str | None = None
    counted: bool = False

    @property
    def evidence(self) -> float:
        """ln(1 + significance - COUNT_SIGMA) of a counted line, else 0: a family's weak lines add
        up (each alone may be noise, five of them at 2 sigma are not), a clear line counts, a
        towering one (a noise-free simulation's, a large spall's) not a hundred times as much."""
        return math.log1p(max(self.significance - COUNT_SIGMA, 0.0)) if self.counted else 0.0


def _line_weight(line: Line) -> float:
    """Harmonic k weighs 1/sqrt(k); a sideband half its harmonic."""
    return 1.0 / np.sqrt(line.order) * (0.5 if line.offset else 1.0)


# A line this far below the strongest defect line (dB of the SES amplitude) is the spectrum's
# residue, not evidence: a noise-free outer-race spectrum has "BPFI" at -90 dB, an inner-race one
# the load zone's ball passes at BPFO 34 dB below BPFI.
RELATIVE_FLOOR_DB = 30.0
COMB_ORDERS = 3  # sidebands of a modulation comb that claim their lines (searched: the first only)
SHAFT_ORDERS = 1  # shaft-rate sidebands every family's comb may carry (a load zone, a run-out)
DETECTION_SIGMA = 3.0  # a line is detected where noise would reach it as rarely as a 3-sigma excursion
COUNT_SIGMA = 1.0  # a line this significant counts as evidence, with the family's others
EFFECTIVE_SEGMENTS = 0.9  # independent averages per half-overlapping Hann segment (Welch, 1967)


@dataclass
class FamilyResult:
    name: str
    base: float
    lines: list[Line] = field(default_factory=list)
    sideband_label: str = ""
    sideband: float = 0.0  # spacing of the modulation comb around each harmonic (0: none)
    resolvable: bool = True  # False: the record holds fewer than three periods; nothing was searched
    shaft: float = 0.0  # the shaft's rate (same unit as base): its sidebands are part of the comb

    def comb_misfit(self, frequency: float) -> float:
        """How well this family's modulation comb (k base + m sideband, |m| <= COMB_ORDERS, and
        +- SHAFT_ORDERS shaft orders around each, k up to the harmonics searched) explains a line
        at ``frequency``: the relative distance.  An inner race's SES holds BPFI +- several shaft
        orders, and those lines are its own, whatever other family's harmonic they fall near."""
        orders = COMB_ORDERS if self.sideband else 0
        shafts = SHAFT_ORDERS if self.shaft and self.shaft != self.sideband else 0
        return min(abs(frequency - (k * self.base + m * self.sideband + j * self.shaft)) / frequency
                   for k in range(1, len(self.harmonics) + 1) for m in range(-orders, orders + 1)
                   for j in range(-shafts, shafts + 1))

    @property
    def strongest(self) -> float:
        return max((line.amplitude for line in self.lines if line.counted), default=0.0)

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
        """Evidence from the lines: each detected line's :attr:`Line.evidence` weighted by
        :func:`_line_weight`, over the weight of the harmonics searched (sidebands add to it):
        0 without a line, about 1.4 for every harmonic 3 deviations clear, 2.4 for 10."""
        full = sum(_line_weight(line) for line in self.harmonics)
        got = sum(_line_weight(line) * line.evidence for line in self.lines)
        return got / full if full else 0.0

    def as_dict(self) -> dict:
        return {"name": self.name, "base": self.base, "sideband": self.sideband_label,
                "resolvable": self.resolvable, "detected_harmonics": self.n_detected,
                "detected_sidebands": self.n_sidebands_detected, "score": self.score,
                "lines": [asdict(line) for line in self.lines]}


@dataclass(frozen=True)
class Diagnosis:
    """The verdict: ``label`` (outer race, inner race, ball, healthy, or undetermined where the
    evidence does not separate them), the family behind it, the probability of the most probable
    answer (``confidence``), the answers still in question (``candidates``, most probable first)
    and the probability of every answer (``probabilities``)."""

    label: str
    family: str | None
    confidence: float
    reason: str
    probabilities: dict = field(default_factory=dict)
    candidates: tuple = ()

    def as_dict(self) -> dict:
        return {**asdict(self), "candidates": list(self.candidates)}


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


def _significance(relative: float, dof: float, bins: int) -> float:
    """The Gaussian-equivalent significance of the largest of ``bins`` averaged-spectrum bins
    standing ``relative`` times the local mean power, where a bin of noise is a mean of ``dof``
    exponential powers (Gamma-distributed): z with P(N(0,1) > z) = P(the largest of the bins of
    noise reaches it)."""
    tail = float(gammaincc(dof, dof * relative))
    chance = min(1.0, max(-math.expm1(bins * math.log1p(-min(tail, 1 - 1e-16))), 1e-300))
    return float(math.sqrt(2.0) * erfcinv(2.0 * chance)) if chance < 0.5 else 0.0


def _search(freqs, power, target, tolerance, resolution, floor_width, dof, median_of_mean
            ) -> tuple[float, float, float, float]:
    """(found, amplitude, ratio_db, significance) of the line nearest ``target``;
    ``median_of_mean``: the median of a noise bin over its mean."""
    half_width = max(tolerance * target, 1.0 * resolution)
    lo, hi = np.searchsorted(freqs, (target - half_width, target + half_width + 1e-9 * target))
    if hi <= lo:
        return target, 0.0, 0.0, 0.0
    i = lo + int(np.argmax(power[lo:hi]))
    # The local floor: a window floor_width to either side, the search window left out; its median
    # over a noise bin's median-to-mean ratio is the noise's mean power there.
    window = max(floor_width, 20 * resolution)
    a, b = np.searchsorted(freqs, (target - window, target + window))
    around = np.concatenate([power[a:lo], power[hi:b]])
    median = float(np.median(around)) if around.size >= 8 else 0.0
    if median <= 0 or power[i] <= 0:
        return float(freqs[i]), float(np.sqrt(max(power[i], 0.0))), 0.0, 0.0
    significance = _significance(power[i] * median_of_mean / median, dof, hi - lo)
    return float(freqs[i]), float(np.sqrt(power[i])), float(10 * np.log10(power[i] / median)), significance


def evaluate_families(freqs: np.ndarray, spectrum: np.ndarray, families: list[FamilySpec],
                      tolerance: float = 0.01, threshold: float = DETECTION_SIGMA, floor_width: float = 0.0,
                      shaft: float = 0.0, segments: int = 1,
                      relative_floor_db: float = RELATIVE_FLOOR_DB) -> list[FamilyResult]:
    """Search every harmonic (and sideband) of every family in a spectrum, and attribute each
    spectral line to one family at most.

    Parameters
    ----------
    freqs, spectrum : the SES (Hz or orders, and amplitude; best averaged over segments, see
        :func:`~app.analysis.envelope.averaged_spectrum`, so that its floor is steady)
    families : what to search, see :func:`fault_families` (earlier families win ties)
    tolerance : relative half-width of the search window (slip), at least one bin
    threshold : significance (sigma, see :class:`Line`) of a detected line
    floor_width : the local floor and scatter are taken this far to either side of a line (same
        unit as ``freqs``), at least 20 bins
    shaft : the shaft's rate in that unit: every family's comb may carry shaft-rate sidebands
    segments : how many half-overlapping Hann segments the spectrum averages (a bin of noise is
        then about a mean of 0.9 x segments exponential powers)
    relative_floor_db : a line this far below the strongest defect line does not count

    A line found by two families (4 x BPFO and 3 x 2BSF of the paper bearing; a BPFI sideband on a
    BPFO harmonic) counts for the one whose expected frequency it matches most closely, a
    harmonic before a sideband, a defect family before the descriptive ones (BSF, FTF, shaft);
    a sideband counts only beside its detected carrier.  Nothing here depends on the spectrum's
    scale: the same lines are found in a signal in g and in m/s^2.
    """
    resolution = freqs[1] - freqs[0]
    nyquist = freqs[-1]
    power = np.asarray(spectrum, dtype=float) ** 2
    dof = max(1.0, EFFECTIVE_SEGMENTS * segments)
    median_of_mean = float(gammaincinv(dof, 0.5)) / dof  # of a mean of dof exponentials (Gamma)
    results = []
    for spec in families:
        result = FamilyResult(spec.name, spec.base, sideband_label=spec.sideband_label, sideband=spec.sideband,
                              shaft=shaft)
        for k in range(1, spec.harmonics + 1):
            offsets = (0, -1, 1) if spec.sideband else (0,)
            for offset in offsets:
                target = k * spec.base + offset * spec.sideband
                if target <= 0 or target > nyquist:
                    continue
                found, amplitude, ratio, significance = _search(
                    freqs, power, target, tolerance, resolution, floor_width, dof, median_of_mean)
                result.lines.append(Line(k, offset, target, found, amplitude, ratio, False, significance,
                                         counted=significance >= min(COUNT_SIGMA, threshold)))
        results.append(result)
    _attribute(results, tolerance, resolution)
    _relative_floor(results, relative_floor_db)
    for result in results:  # a sideband needs its carrier
        carriers = {line.order for line in result.harmonics if line.counted}
        for line in result.lines:
            if line.offset and line.order not in carriers:
                line.counted = False
            line.detected = line.counted and line.significance >= threshold
    return results


def _attribute(results: list[FamilyResult], tolerance: float, resolution: float) -> None:
    """Each counted spectral line to the family whose line explains it best (see above)."""
    candidates = [(rank, r.name, line) for rank, r in enumerate(results) for line in r.lines if line.counted]

    def misfit(entry):
        # A defect family before the others (BSF, FTF, shaft only describe), then the closest match,
        # a harmonic before a sideband.
        rank, name, line = entry
        return (name not in DEFECT_FAMILIES,
                abs(line.found - line.expected) / line.expected + (tolerance / 4 if line.offset else 0.0), rank)

    for entry in candidates:
        _, name, line = entry
        rivals = [other for other in candidates if other[2] is not line and other[2].counted
                  and abs(other[2].found - line.found) <= max(tolerance * line.found, 1.5 * resolution)]
        best = min(rivals + [entry], key=misfit)
        if best is not entry:
            line.counted, line.shared_with = False, best[1]
            continue
        # A defect family's line that a stronger defect family's comb explains better.
        if name in DEFECT_FAMILIES:
            own = abs(line.found - line.expected) / line.expected
            for other in results:
                if other.name in DEFECT_FAMILIES and other.name != name and other.strongest > line.amplitude \
                        and other.comb_misfit(line.found) < own:
                    line.counted, line.shared_with = False, other.name
                    break


def _relative_floor(results: list[FamilyResult], relative_floor_db: float) -> None:
    strongest = max((line.amplitude for r in results if r.name in DEFECT_FAMILIES for line in r.lines
                     if line.counted), default=0.0)
    for r in results:
        for line in r.lines:
            if line.counted and line.amplitude < strongest * 10 ** (-relative_floor_db / 20):
                line.counted = False


@dataclass(frozen=True)
class Calibration:
    """The diagnosis' logistic model: a defect family's logit is ``score_weight`` x its
    :attr:`FamilyResult.score`; healthy's is ``healthy_logit`` less ``impulsiveness_weight`` x
    ln(1 + the signal's largest spectral kurtosis): an impulsive signal whose impacts show no
    family's period is a fault the envelope cannot place, not a healthy bearing.  Fitted by
    maximum likelihood on real recordings and simulated signals together, cross-validated by
    record (``benchmarks/real_recordings.py --calibrate``, docs/validation.md)."""

    score_weight: float
    healthy_logit: float
    impulsiveness_weight: float


# benchmarks/real_recordings.py --calibrate (19 CWRU records and 160 simulated signals of
# benchmarks/diagnosis_eval.py --per-cell 4 --seed 3; docs/validation.md, "Calibration")
CALIBRATION = Calibration(score_weight=5.328, healthy_logit=4.235, impulsiveness_weight=2.231)
# Below this probability the most probable answer is not given: the diagnosis is "undetermined",
# with the answers still in question.
DECISION_PROBABILITY = 0.6
CANDIDATE_PROBABILITY = 0.15  # an answer this probable is named among an undetermined one's candidates


def _family_words(family: FamilyResult) -> str:
    sidebands = f", {family.n_sidebands_detected} {family.sideband_label} sidebands" if family.sideband_label else ""
    return f"{family.n_detected} of {len(family.harmonics)} harmonics{sidebands}, evidence {family.score:.2f}"


def logits(scores: dict[str, float], impulsiveness: float, calibration: Calibration = CALIBRATION) -> dict:
    """The calibrated logit of each defect family (by name, from its score) and of healthy."""
    out = {name: calibration.score_weight * score for name, score in scores.items()}
    out["healthy"] = calibration.healthy_logit - calibration.impulsiveness_weight * math.log1p(max(impulsiveness, 0.0))
    return out


def verdict(scores: dict[str, float], impulsiveness: float, calibration: Calibration = CALIBRATION,
            decision_probability: float = DECISION_PROBABILITY) -> tuple[str, float, dict[str, float], tuple]:
    """(answer, its probability, every answer's probability, the candidates) from each defect
    family's score (by family name) and the signal's impulsiveness.  The answer is a label (outer
    race, inner race, ball, healthy) or ``undetermined`` when no label is ``decision_probability``
    probable; the candidates are the labels at least CANDIDATE_PROBABILITY probable, most first."""
    values = logits(scores, impulsiveness, calibration)
    top = max(values.values())
    weights = {DEFECT_FAMILIES.get(name, name): math.exp(value - top) for name, value in values.items()}
    total = sum(weights.values())
    probabilities = {label: w / total for label, w in weights.items()}
    ranked = sorted(probabilities, key=lambda label: probabilities[label], reverse=True)
    best = ranked[0]
    candidates = tuple(label for label in ranked if probabilities[label] >= CANDIDATE_PROBABILITY)
    if probabilities[best] < decision_probability:
        return "undetermined", probabilities[best], probabilities, candidates
    return best, probabilities[best], probabilities, (best,)


def diagnose(results: list[FamilyResult], calibration: Calibration = CALIBRATION,
             decision_probability: float = DECISION_PROBABILITY, impulsiveness: float = 0.0) -> Diagnosis:
    """The probabilities of outer race, inner race, ball and healthy, and the verdict.

    Each defect family's evidence is its lines (:attr:`FamilyResult.score`, after attribution);
    healthy is the answer when no family has enough of it and the signal is not impulsive
    (``impulsiveness``: its largest spectral kurtosis, 0 for Gaussian noise).  A softmax over the
    calibrated logits (:func:`verdict`) gives probabilities whose confidence means what it says on
    the calibration set (docs/validation.md).  When the most probable answer is less probable than
    ``decision_probability``, the verdict is ``undetermined``, naming the candidates.
    """
    defect = [r for r in results if r.name in DEFECT_FAMILIES and r.resolvable]
    unresolved = [r.name for r in results if r.name in DEFECT_FAMILIES and not r.resolvable]
    short = f"; {', '.join(unresolved)} not searched: the record is too short for them" if unresolved else ""
    if not defect:  # no evidence either way: not healthy at confidence 1
        return Diagnosis("undetermined", None, 0.0, "no defect family was searched" + short, {}, ())
    answer, confidence, exact, candidates = verdict({r.name: r.score for r in defect}, impulsiveness, calibration,
                                                    decision_probability)
    probabilities = {label: round(p, 4) for label, p in exact.items()}
    confidence = round(confidence, 3)
    strongest = max(defect, key=lambda r: r.score)
    if answer == "undetermined":
        odds = ", ".join(f"{label} {probabilities[label]:.2f}" for label in candidates)
        return Diagnosis("undetermined", None, confidence,
                         f"the evidence does not separate {' from '.join(candidates) if len(candidates) == 2 else 'the answers'} "
                         f"({odds}); the strongest family, {strongest.name}: {_family_words(strongest)}{short}",
                         probabilities, candidates)
    if answer == "healthy":
        return Diagnosis("healthy", None, confidence,
                         f"no defect family's lines outweigh a healthy bearing's: the strongest, {strongest.name} "
                         f"({_family_words(strongest)}), has probability "
                         f"{probabilities[DEFECT_FAMILIES[strongest.name]]:.2f}{short}", probabilities, candidates)
    family = next(r for r in defect if DEFECT_FAMILIES[r.name] == answer)
    return Diagnosis(answer, family.name, confidence, f"{family.name}: {_family_words(family)}{short}",
                     probabilities, candidates)
