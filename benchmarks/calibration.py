"""The diagnosis' calibration (app.analysis.faults.Calibration) fitted on labelled records.

A record is a dict with ``label`` (outer race, inner race, ball or healthy), ``features`` (each
defect family's score, by family name) and ``impulsiveness``, as benchmarks/diagnosis_eval.py and
benchmarks/real_recordings.py write them.  The fit maximises the likelihood of the true labels
under the softmax of :func:`app.analysis.faults.logits`, with a Gaussian prior on the parameters
(separable classes would drive them to infinity) and optional weights per record (a few real
recordings beside hundreds of simulated signals).
"""

from __future__ import annotations

import math

import numpy as np

from app.analysis.faults import (
    CANDIDATE_PROBABILITY, DECISION_PROBABILITY, DEFECT_FAMILIES, Calibration, logits,
)

FAMILY_LABEL = DEFECT_FAMILIES
ANSWERS = list(DEFECT_FAMILIES) + ["healthy"]
PRIOR_SCALE = 10.0


def _name(label: str) -> str:
    return next((n for n, lab in FAMILY_LABEL.items() if lab == label), "healthy")


def probabilities(record: dict, calibration: Calibration) -> dict[str, float]:
    """Each answer's probability (by label) for one record under ``calibration``."""
    values = logits(record["features"], record["impulsiveness"], calibration)
    top = max(values.values())
    weights = {FAMILY_LABEL.get(n, n): math.exp(v - top) for n, v in values.items()}
    total = sum(weights.values())
    return {label: w / total for label, w in weights.items()}


def fit(records: list[dict], weights: list[float] | None = None, start: Calibration | None = None) -> Calibration:
    """The maximum a-posteriori calibration on ``records`` (``weights``: each record's weight)."""
    from scipy.optimize import minimize

    scores = np.array([[r["features"].get(n, 0.0) for n in FAMILY_LABEL] for r in records])
    impulsive = np.log1p(np.maximum([r["impulsiveness"] for r in records], 0.0))
    truth = np.array([ANSWERS.index(_name(r["label"])) for r in records])
    w = np.ones(len(records)) if weights is None else np.asarray(weights, dtype=float)

    def loss(p):
        z = np.column_stack([p[0] * scores, p[1] - p[2] * impulsive])
        z -= z.max(axis=1, keepdims=True)
        log_likelihood = z[np.arange(len(records)), truth] - np.log(np.exp(z).sum(axis=1))
        return -np.sum(w * log_likelihood) + np.sum(np.square(p)) / (2 * PRIOR_SCALE**2)

    x0 = [4.0, 4.0, 1.5] if start is None else [start.score_weight, start.healthy_logit, start.impulsiveness_weight]
    best = minimize(loss, x0=x0, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 4000})
    return Calibration(*(round(float(v), 3) for v in best.x))


def verdict(record: dict, calibration: Calibration) -> tuple[str, float]:
    """(answer, confidence) as :func:`app.analysis.faults.diagnose` gives them: ``undetermined``
    below DECISION_PROBABILITY."""
    p = probabilities(record, calibration)
    best = max(p, key=p.get)
    return ("undetermined" if p[best] < DECISION_PROBABILITY else best), p[best]


def rediagnose(records: list[dict], calibration: Calibration) -> None:
    """Each record's answer and confidence again, under ``calibration``."""
    for r in records:
        r["ours"], r["confidence"] = verdict(r, calibration)
        r["candidates"] = [label for label, q in sorted(probabilities(r, calibration).items(), key=lambda kv: -kv[1])
                           if q >= CANDIDATE_PROBABILITY]
