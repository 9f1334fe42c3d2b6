"""The internal time grid: which step each integrator takes for a scenario, and why.

The exponential integrator (ETDRK4) solves the linear part L exactly, so its error comes from
what is left in N = f - L y: the contact's deviation from its linearisation (the stiffness
changes as balls roll through the load zone, lose contact or drop into a defect), the defects and
the rig's slow states.  That remainder oscillates with the modes of the bearing that move the
shaft against the pedestal, and ETDRK4's quadrature of it is fourth order.  A mode i excites N
through the contact and is excited by it through the contact, so its share of the error grows as
p_i^2 (omega_i h)^4, where p_i is how much the mode moves the contact (its relative
shaft-pedestal displacement against its largest displacement).  The step keeps that product
under one budget for every mode of the scenario's own L, taken at its largest load
(:func:`modal_step`): with the paper's bodies the resonator mode (16 kHz, p = 0.15) allows the
20 us cap; a 0.3 kg shaft on a 0.5 kg pedestal puts a mode at 26 kHz with p = 1 and gets 4 us.
The budget is calibrated by the fidelity campaign (benchmarks/fidelity_campaign.py,
docs/validation.md).  The other limits: ten steps for a ball to cross the narrowest defect; the
rig's states that are not in L (RK4 inside ETDRK4) are stepped within
|lambda| h <= 0.5; a right-hand side that jumps (a ball spall, an Hr1 defect, slip) takes at most
10 us and two steps per output sample, and so does a scenario with a mode above the
anti-aliasing filter's passband, so that the filter has something to remove (at one step per
sample nothing is filtered).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.engine.decimation import PASSBAND_EDGE
from app.engine.errors import UnsupportedScenario
from app.engine.layout import N_BEARING, N_DISPLACEMENTS, S_XP, S_XS, S_YP, S_YS
from app.engine.model import BearingModel, fastest_decay, has_jumps, highest_mode, narrowest_crossing
from app.scenario.models import MAX_STEPS_PER_SAMPLE, Scenario, record_window

# RK4 (``integrator: rk4``): largest step, s, and the step per radian of the stiffest mode.  With
# the defaults the stiffest mode is the resonator against the pedestal (~16 kHz); omega_max h =
# 0.55 (about 11 RK4 steps per period).
MAX_INTERNAL_STEP = 5e-6
STEP_PER_RADIAN = 0.55
DECAY_STEP = 1.5  # lambda h for the fastest real mode: inside RK4's stability limit of 2.78
# ETDRK4: the cap, and the cap where the right-hand side jumps (ball spall, rectangular race
# defect, slip), whose edges are located and averaged over their sample's cell.
EXPONENTIAL_MAX_STEP = 20e-6
EXPONENTIAL_JUMP_STEP = 10e-6
# p^2 (omega h)^4 at most this for every mode of L (see the module docstring).
MODE_BUDGET = 0.4
# |lambda| h at most this for the rig's states outside L, which ETDRK4 steps as classical RK4.
RIG_STEP_PER_RATE = 0.5
# A mode counts as moving the contact when p is at least this (for the sampling rule).
CONTACT_PARTICIPATION = 0.1
STEPS_PER_DEFECT_CROSSING = 10


@dataclass(frozen=True)
class StepPlan:
    """Internal time grid: t_n = n h, output sample k at internal index first + k factor.

    ``reason`` says which limit set the step (metadata of every result).
    """

    h: float
    factor: int
    first: int
    n_out: int
    reason: str


@dataclass(frozen=True)
class BearingModes:
    """Oscillatory modes of the bearing block of L: frequencies (Hz) and contact participation p."""

    frequency: np.ndarray
    participation: np.ndarray

    @classmethod
    def of(cls, L: np.ndarray) -> BearingModes:
        values, vectors = np.linalg.eig(L[:N_BEARING, :N_BEARING])
        keep = values.imag > 0
        values, vectors = values[keep], vectors[:N_DISPLACEMENTS, keep]
        relative = np.hypot(np.abs(vectors[S_XS] - vectors[S_XP]), np.abs(vectors[S_YS] - vectors[S_YP]))
        participation = relative / np.max(np.abs(vectors), axis=0)
        return cls(np.abs(values) / (2 * math.pi), participation)


def modal_step(modes: BearingModes) -> tuple[float, str]:
    """The largest h with p^2 (omega h)^4 <= MODE_BUDGET for every mode, s, and the mode that sets it."""
    best, reason = math.inf, ""
    for f, p in zip(modes.frequency, modes.participation):
        if p <= 0:
            continue
        h = (MODE_BUDGET / p**2) ** 0.25 / (2 * math.pi * f)
        if h < best:
            best, reason = h, f"the mode at {f / 1e3:.3g} kHz (contact participation {p:.2f})"
    return best, reason


def rig_step(rig_rates: float) -> float:
    """Largest step for the rig states ETDRK4 integrates as RK4, s (inf without)."""
    return RIG_STEP_PER_RATE / rig_rates if rig_rates > 0 else math.inf


def rk4_stable_step(model: BearingModel) -> float:
    """RK4's step for the stiffest modes, s: accuracy for the oscillatory, stability for the real."""
    decay = fastest_decay(model)
    return min(MAX_INTERNAL_STEP, STEP_PER_RADIAN / highest_mode(model),
               DECAY_STEP / decay if decay > 0 else math.inf)


def largest_step(scenario: Scenario, model: BearingModel, modes: BearingModes | None,
                 rig_rates: float = 0.0) -> tuple[float, str]:
    """The internal step the integrator may take, s, before rounding to the output period, and why.

    ``modes`` and ``rig_rates`` (the largest |lambda| of the rig's states outside L, 1/s) are the
    exponential integrator's; RK4 ignores them.
    """
    sim = scenario.simulation
    if sim.internal_step:
        return sim.internal_step, "simulation.internal_step"
    limits = [(narrowest_crossing(model) / STEPS_PER_DEFECT_CROSSING,
               f"{STEPS_PER_DEFECT_CROSSING} steps across the narrowest defect")]
    if sim.integrator == "rk4":
        limits.append((rk4_stable_step(model), "RK4 on the stiffest mode"))
        return min(limits)
    assert modes is not None, "the exponential integrator steps by the modes of its L"
    jumps = has_jumps(model)
    limits.append((EXPONENTIAL_JUMP_STEP, "a jump (ball spall, Hr1 defect or slip)") if jumps else
                  (EXPONENTIAL_MAX_STEP, "the exponential integrator's cap"))
    limits.append(modal_step(modes))
    limits.append((rig_step(rig_rates), "the drive and loading states"))
    fast = modes.frequency[modes.participation >= CONTACT_PARTICIPATION]
    if jumps or (fast.size and fast.max() > PASSBAND_EDGE * sim.sample_rate):
        limits.append((0.5 / sim.sample_rate, "two steps per output sample, for the anti-aliasing filter"))
    return min(limits)


def plan_steps(scenario: Scenario, model: BearingModel, modes: BearingModes | None = None,
               rig_rates: float = 0.0) -> StepPlan:
    """The grid for ``scenario``: the largest step that divides the output period."""
    sim = scenario.simulation
    max_step, reason = largest_step(scenario, model, modes, rig_rates)
    factor = max(1, math.ceil(1.0 / (sim.sample_rate * max_step) - 1e-9))
    if factor > MAX_STEPS_PER_SAMPLE:
        raise UnsupportedScenario(
            f"the internal step {max_step:.3g} s ({reason}) needs {factor} steps per output sample "
            f"(limit {MAX_STEPS_PER_SAMPLE}): raise simulation.sample_rate to at least "
            f"{math.ceil(1 / (MAX_STEPS_PER_SAMPLE * max_step))} Hz"
        )
    first, end = record_window(sim.record_from, sim.duration, sim.sample_rate)
    return StepPlan(h=1.0 / (sim.sample_rate * factor), factor=factor, first=first * factor,
                    n_out=end - first, reason=reason)
