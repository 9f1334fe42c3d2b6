"""Fault-frequency families in a squared envelope spectrum, and the diagnosis they support.

A family is a base frequency with its harmonics and, where the physics puts them, sidebands:
inner race BPFI +- shaft frequency (the defect turns through the load zone once per revolution),
ball 2 x BSF +- FTF (the defective ball turns with the cage).  Each harmonic is searched within a
relative tolerance that covers slip (1-2 % in real bearings) and judged by its ratio to the local
median of the spectrum.
"""

from __future__ import annotations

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
    """One searched line: harmonic ``order`` of a family, or its sideband ``offset`` (-1, +1)."""

    order: int
    offset: int
    expected: float
    found: float
    amplitude: float
    ratio_db: float
    detected: bool


def _line_weight(line: Line) -> float:
    """Harmonic k weighs 1/sqrt(k); a sideband half its harmonic."""
    return 1.0 / np.sqrt(line.order) * (0.5 if line.offset else 1.0)


@dataclass
class FamilyResult:
    name: str
    base: float
    lines: list[Line] = field(default_factory=list)
    sideband_label: str = ""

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
        """Evidence in dB: the detected harmonics' ratios, the first ones weighted most, and half
        the weight for detected sidebands."""
        return sum(_line_weight(line) * line.ratio_db for line in self.lines if line.detected)

    def as_dict(self) -> dict:
        return {"name": self.name, "base": self.base, "sideband": self.sideband_label,
                "detected_harmonics": self.n_detected, "detected_sidebands": self.n_sidebands_detected,
                "score": self.score, "lines": [asdict(line) for line in self.lines]}


@dataclass(frozen=True)
class Diagnosis:
    """The verdict: ``label`` (outer race, inner race, ball or healthy), the family behind it and a
    confidence in [0, 1]."""

    label: str
    family: str | None
    confidence: float
    reason: str

    def as_dict(self) -> dict:
        return asdict(self)


def fault_families(freqs: FaultFrequencies, harmonics: int = 5) -> list[FamilySpec]:
    """The families of docs/model.md, section 9, for one set of characteristic frequencies."""
    return [
        FamilySpec("BPFO", freqs.bpfo, harmonics),
        FamilySpec("BPFI", freqs.bpfi, harmonics, sideband=freqs.shaft, sideband_label="±f_s"),
        FamilySpec("2xBSF", 2 * freqs.bsf, harmonics, sideband=freqs.ftf, sideband_label="±FTF"),
        FamilySpec("BSF", freqs.bsf, harmonics),
        FamilySpec("FTF", freqs.ftf, harmonics),
        FamilySpec("shaft", freqs.shaft, harmonics),
    ]


def _search(freqs, spectrum, target, tolerance, resolution, threshold_db, floor_level,
            min_amplitude) -> tuple[float, float, float, bool]:
    half_width = max(tolerance * target, 1.5 * resolution)
    inside = (freqs >= target - half_width) & (freqs <= target + half_width)
    if not inside.any():
        return target, 0.0, 0.0, False
    i = np.flatnonzero(inside)[np.argmax(spectrum[inside])]
    # Local median: a window 10 search widths wide (at least 20 bins) around the line.
    window = max(10 * half_width, 20 * resolution)
    around = (freqs >= target - window) & (freqs <= target + window) & ~inside
    floor = max(np.median(spectrum[around]) if around.any() else 0.0, floor_level)
    ratio = 20 * np.log10(spectrum[i] / floor) if floor > 0 and spectrum[i] > 0 else 0.0
    detected = ratio >= threshold_db and spectrum[i] >= min_amplitude
    return float(freqs[i]), float(spectrum[i]), float(ratio), bool(detected)


def evaluate_families(freqs: np.ndarray, spectrum: np.ndarray, families: list[FamilySpec],
                      tolerance: float = 0.02, threshold_db: float = 6.0, floor: float = 0.0,
                      min_amplitude: float = 0.0) -> list[FamilyResult]:
    """Search every harmonic (and sideband) of every family in a spectrum.

    Parameters
    ----------
    freqs, spectrum : the SES (Hz or orders, and amplitude)
    families : what to search, see :func:`fault_families`
    tolerance : relative half-width of the search band (slip), at least 1.5 bins
    threshold_db : ratio to the local median above which a line counts as detected
    floor : lowest floor the ratio is taken against (the SES level of the sensor's noise)
    min_amplitude : smallest line amplitude that counts (SES units): a line weaker than the
        sensor's noise power could be a real periodicity (the varying compliance of a healthy
        bearing is one) but is no defect a sensor would show
    """
    resolution = freqs[1] - freqs[0]
    nyquist = freqs[-1]
    results = []
    for spec in families:
        result = FamilyResult(spec.name, spec.base, sideband_label=spec.sideband_label)
        for k in range(1, spec.harmonics + 1):
            offsets = (0, -1, 1) if spec.sideband else (0,)
            for offset in offsets:
                target = k * spec.base + offset * spec.sideband
                if target <= 0 or target > nyquist:
                    continue
                found, amplitude, ratio, detected = _search(freqs, spectrum, target, tolerance, resolution,
                                                            threshold_db, floor, min_amplitude)
                result.lines.append(Line(k, offset, target, found, amplitude, ratio, detected))
        results.append(result)
    return results


def exclusive_scores(results: list[FamilyResult], tolerance: float) -> dict[str, float]:
    """Evidence of each defect family from the lines it explains best.

    Harmonics of different families can fall within the tolerance of each other (4 x BPFO and
    3 x 2BSF of the paper bearing; sidebands of BPFI and harmonics of BPFO): such a spectral line
    counts only for the family whose expected frequency it matches most closely.
    """
    detected = [(r.name, line) for r in results if r.name in DEFECT_FAMILIES for line in r.lines if line.detected]
    scores = {name: 0.0 for name in DEFECT_FAMILIES}
    for name, line in detected:
        deviation = abs(line.found - line.expected) / line.expected
        beaten = any(
            other != name and abs(rival.found - line.found) <= tolerance * line.found
            and abs(rival.found - rival.expected) / rival.expected < deviation
            for other, rival in detected
        )
        if not beaten:
            scores[name] += _line_weight(line) * line.ratio_db
    return scores


def diagnose(results: list[FamilyResult], band_kurtosis: float, min_score_db: float = 20.0,
             min_kurtosis: float = 5.0, tolerance: float = 0.02) -> Diagnosis:
    """Name the dominant defect family, or healthy.

    A defect needs impacts, i.e. an impulsive band (spectral kurtosis at least ``min_kurtosis``;
    the varying-compliance vibration of a healthy bearing is periodic at BPFO too, but not
    impulsive), and a family with at least two detected harmonics and ``min_score_db`` of
    evidence from the lines it explains best (:func:`exclusive_scores`).  Confidence =
    best / (best + runner-up + min_score_db): near 1 for one clear family, lower when another
    family or weak evidence competes.
    """
    scores = exclusive_scores(results, tolerance)
    candidates = sorted((r for r in results if r.name in DEFECT_FAMILIES), key=lambda r: scores[r.name], reverse=True)
    best = candidates[0]
    best_score = scores[best.name]
    runner_up = scores[candidates[1].name] if len(candidates) > 1 else 0.0
    if band_kurtosis < min_kurtosis:
        confidence = 1.0 - 0.5 * max(band_kurtosis, 0.0) / min_kurtosis
        return Diagnosis("healthy", None, round(confidence, 3),
                         f"no impacts: the band's spectral kurtosis {band_kurtosis:.2f} is below {min_kurtosis:g}")
    if best.n_detected < 2 or best_score < min_score_db:
        confidence = 1.0 - min(best_score, min_score_db) / (2 * min_score_db)
        return Diagnosis("healthy", None, round(confidence, 3),
                         f"no defect family reaches two harmonics and {min_score_db:g} dB of evidence "
                         f"(strongest: {best.name}, {best.n_detected} harmonics, {best_score:.1f} dB)")
    confidence = float(best_score / (best_score + runner_up + min_score_db))
    sidebands = f", {best.n_sidebands_detected} {best.sideband_label} sidebands" if best.sideband_label else ""
    return Diagnosis(DEFECT_FAMILIES[best.name], best.name, round(confidence, 3),
                     f"{best.name}: {best.n_detected} of {len(best.harmonics)} harmonics above the "
                     f"threshold{sidebands}; evidence {best_score:.1f} dB against {runner_up:.1f} dB")
