"""The diagnosis' calibration (app.analysis.faults.Calibration) fitted on labelled records.

A record is a dict with ``label`` (outer race, inner race, ball or healthy), ``features`` (each
defect family's score, by family name) and ``impulsiveness``, as benchmarks/diagnosis_eval.py and
benchmarks/real_recordings.py write them.  The fit maximises the likelihood of the true labels
under the softmax of :func:`app.analysis.faults.logits`, with a Gaussian prior on the parameters
(separable classes would drive them to infinity) and optional weights per record (a few real
recordings beside hundreds of simulated signals).
"""

from __future__ import annotations

import numpy as np

from app.analysis.faults import DEFECT_FAMILIES, Calibration, verdict

ANSWERS = list(DEFECT_FAMILIES) + ["healthy"]
PRIOR_SCALE = 10.0


def fit(records: list[dict], weights: list[float] | None = None, start: Calibration | None = None) -> Calibration:
    """The maximum a-posteriori calibration on ``records`` (``weights``: each record's weight)."""
    from scipy.optimize import minimize

    scores = np.array([[r["features"].get(n, 0.0) for n in DEFECT_FAMILIES] for r in records])
    impulsive = np.log1p(np.maximum([r["impulsiveness"] for r in records], 0.0))
    names = {label: name for name, label in DEFECT_FAMILIES.items()} | {"healthy": "healthy"}
    truth = np.array([ANSWERS.index(names[r["label"]]) for r in records])
    w = np.ones(len(records)) if weights is None else np.asarray(weights, dtype=float)

    def loss(p):
        z = np.column_stack([p[0] * scores, p[1] - p[2] * impulsive])
        z -= z.max(axis=1, keepdims=True)
        log_likelihood = z[np.arange(len(records)), truth] - np.log(np.exp(z).sum(axis=1))
        return -np.sum(w * log_likelihood) + np.sum(np.square(p)) / (2 * PRIOR_SCALE**2)

    x0 = [4.0, 4.0, 1.5] if start is None else [start.score_weight, start.healthy_logit, start.impulsiveness_weight]
    best = minimize(loss, x0=x0, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 4000})
    return Calibration(*(round(float(v), 3) for v in best.x))


def rediagnose(records: list[dict], calibration: Calibration) -> None:
    """Each record's answer, confidence and candidates again, under ``calibration``."""
    for r in records:
        r["ours"], r["confidence"], _, candidates = verdict(r["features"], r["impulsiveness"], calibration)
        r["candidates"] = list(candidates)


def peer_family(freqs: np.ndarray, ses: np.ndarray, fault) -> str:
    """Smith & Randall's family rule: the defect family (BPFO, BPFI, 2xBSF of ``fault``, a
    FaultFrequencies) whose first three harmonics stand highest over the SES's median."""
    floor = np.median(ses[1:])
    resolution = freqs[1] - freqs[0]
    strength = {}
    for name, base in (("BPFO", fault.bpfo), ("BPFI", fault.bpfi), ("2xBSF", 2 * fault.bsf)):
        windows = [np.abs(freqs - k * base) <= max(0.02 * k * base, 1.5 * resolution) for k in (1, 2, 3)]
        strength[name] = sum(ses[inside].max() / floor for inside in windows if inside.any())
    return DEFECT_FAMILIES[max(strength, key=strength.get)]
