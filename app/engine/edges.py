"""Where a step crosses a defect's edge, so that the integrator can stop there (numba, inline).

A race defect of shape Hr1 and every ball spall release their depth at once, and a slipping ball's
angle jumps where it enters or leaves the load zone: the right-hand side jumps there, and a step
across the jump is only first-order accurate (a ball spall at 20 us steps: 7 % RMS error, against
0.2 % without defects).  Every edge is a known angle: a ball is ``phi`` past a race defect's
leading edge (edges at phi = 0 and span), a spall's spin angle is ``spin`` (edges at 0,
span_outer, pi and pi + span_inner).  Both move linearly with the shaft angle, so the fraction of
a step at which the first edge is crossed follows from the shaft's advance over the step.
"""

import math

from numba import njit

from app.engine.kernel import TWO_PI, wrap
from app.engine.model import (
    B_PHASE,
    B_SPAN_INNER,
    B_SPAN_OUTER,
    P_CAGE_RATIO,
    P_SLIP_MODE,
    P_SPIN_RATIO,
    R_INNER,
    R_SPAN,
    R_START,
    SLIP_OFF,
)

NO_EDGE = 2.0  # returned when no edge is crossed (any value > 1)
CLEARANCE_MARGIN = 1e-9  # rad of shaft angle: what rounding may move an edge by


@njit(cache=True, error_model="numpy", inline="always")
def _crossing(angle, advance, edge, first):
    """Smaller of ``first`` and the fraction of ``advance`` at which ``angle`` (in [0, 2 pi))
    moving by ``advance`` (rad, |advance| < pi) reaches ``edge`` or ``edge`` +- 2 pi."""
    for shift in (-TWO_PI, 0.0, TWO_PI):
        target = edge + shift
        if advance > 0.0 and angle < target <= angle + advance:
            first = min(first, (target - angle) / advance)
        elif advance < 0.0 and angle + advance <= target < angle:
            first = min(first, (target - angle) / advance)
    return first


# Called, not inlined: rare in the exponential kernel (edge_clearance), and inlined into every
# caller they made the first compilation a quarter longer.
@njit(cache=True, error_model="numpy", _nrt=False)
def first_edge(theta_s, advance, p, race, balldef, offsets, base):
    """Fraction of a step over which the shaft turns from ``theta_s`` by ``advance`` rad at which
    a ball first reaches a defect's edge, or (with slip) the edge of the load zone, where its slip
    offset jumps (``kernel.update_slip``: base angle plus cage angle at 0 or pi); NO_EDGE if none."""
    first = NO_EDGE
    cage = p[P_CAGE_RATIO] * theta_s
    if int(p[P_SLIP_MODE]) != SLIP_OFF:
        for j in range(base.size):
            angle = wrap(cage + base[j])
            first = _crossing(angle, p[P_CAGE_RATIO] * advance, 0.0, first)
            first = _crossing(angle, p[P_CAGE_RATIO] * advance, math.pi, first)
    for r in range(race.shape[0]):
        inner = race[r, R_INNER] > 0.0
        start = race[r, R_START] + (theta_s if inner else 0.0)
        rate = p[P_CAGE_RATIO] - (1.0 if inner else 0.0)  # d phi / d theta_s
        lead = wrap(cage - start)
        for j in range(offsets.size):
            phi = wrap(lead + offsets[j])
            first = _crossing(phi, rate * advance, 0.0, first)
            first = _crossing(phi, rate * advance, race[r, R_SPAN], first)
    for d in range(balldef.shape[0]):
        spin = wrap(p[P_SPIN_RATIO] * theta_s + balldef[d, B_PHASE])
        spin_advance = p[P_SPIN_RATIO] * advance
        first = _crossing(spin, spin_advance, 0.0, first)
        first = _crossing(spin, spin_advance, balldef[d, B_SPAN_OUTER], first)
        first = _crossing(spin, spin_advance, math.pi, first)
        first = _crossing(spin, spin_advance, math.pi + balldef[d, B_SPAN_INNER], first)
    return first


@njit(cache=True, error_model="numpy", inline="always")
def _gap(angle, edge):
    """Distance on the circle between ``angle`` in [0, 2 pi) and ``edge`` in [0, 2 pi]."""
    d = abs(angle - edge)
    return min(d, TWO_PI - d)


@njit(cache=True, error_model="numpy", _nrt=False)
def edge_clearance(theta_s, p, race, balldef, offsets):
    """(clearance, engaged): the shaft angle, rad, by which ``theta_s`` can move either way
    before any ball reaches a defect's edge, for fixed ball offsets (no slip), less a margin for
    rounding; and whether any ball is on a defect meanwhile.

    Edges lie at fixed shaft angles (every ball angle is a fixed multiple of the shaft's plus its
    offset), so a kernel that knows the clearance from one angle skips :func:`first_edge` for
    every step that stays inside it: some hundreds of steps between two edges at 20 us.  And
    while no ball is on a defect, which is most of the time, no defect releases anything: the
    right-hand side can leave the defects out.
    """
    clearance = math.inf
    engaged = False
    cage = p[P_CAGE_RATIO] * theta_s
    for r in range(race.shape[0]):
        inner = race[r, R_INNER] > 0.0
        start = race[r, R_START] + (theta_s if inner else 0.0)
        rate = abs(p[P_CAGE_RATIO] - (1.0 if inner else 0.0))
        span = race[r, R_SPAN]
        lead = wrap(cage - start)
        for j in range(offsets.size):
            phi = wrap(lead + offsets[j])
            engaged = engaged or phi < span
            if rate > 0.0:
                clearance = min(clearance, min(_gap(phi, 0.0), _gap(phi, span)) / rate)
    rate = abs(p[P_SPIN_RATIO])
    for d in range(balldef.shape[0]):
        spin = wrap(p[P_SPIN_RATIO] * theta_s + balldef[d, B_PHASE])
        outer, inner = balldef[d, B_SPAN_OUTER], balldef[d, B_SPAN_INNER]
        engaged = engaged or spin < outer or math.pi <= spin < math.pi + inner
        gap = min(min(_gap(spin, 0.0), _gap(spin, outer)), min(_gap(spin, math.pi), _gap(spin, math.pi + inner)))
        clearance = min(clearance, gap / rate)
    return clearance - CLEARANCE_MARGIN, engaged
