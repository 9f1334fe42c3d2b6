"""Exponential integrator of the bench (ETDRK4): the default engine.

dy/dt = L y + N(t, y), with L the block-diagonal linear part of ``app.engine.splitting`` and
N = f - L y.  Cox and Matthews' fourth-order exponential time differencing (J. Comput. Phys.
176, 2002) integrates L y exactly and N by a four-stage quadrature; with L = 0 it is classical
RK4.  Because the stiff, linear modes (the resonator at ~16 kHz, the torsional shaft) are in L,
the step is set by N, i.e. by the contact's nonlinearity and the defects: 20 us instead of RK4's
5 us, within 1 % RMS of a 4x finer step (docs/validation.md).

One step of h from (t, y), each N an evaluation of :func:`derivatives` minus L times the state:

    a  = e^{hL/2} y + P2 N(t, y)
    b  = e^{hL/2} y + P2 N(t + h/2, a)
    c  = e^{hL/2} a + P2 (2 N(t + h/2, b) - N(t, y))
    y' = e^{hL} y + B1 N(t, y) + B2 (N(t + h/2, a) + N(t + h/2, b)) + B4 N(t + h, c)

The matrices are precomputed for h (``ExponentialOperators``) and applied as dense diagonal
blocks; the forcing matrices skip the displacement columns, where N is zero.  Slip, recording and
the divergence check are the RK4 kernel's (``app.engine.kernel``).
"""

import math

from numba import njit

from app.engine.edges import first_edge
from app.engine.kernel import (
    N_STATE, N_STATE_BENCH, STATUS_OK, derivatives, derivatives_inline, load_spring_force, profile_value,
    record_sample, rk4_stages, state_status, update_slip,
)
from app.engine.model import P_BENCH, P_MAX_DISPLACEMENT
from app.engine.splitting import N_BEARING, TORSION

TORSION_START, TORSION_END = TORSION.start, TORSION.stop

# Rows of the operator arrays (see splitting.ExponentialOperators).
M_E, M_E2 = 0, 1
M_P2, M_B1, M_B2, M_B4 = 0, 1, 2, 3
FIRST_FORCED = 5  # N is zero in the displacement rows 0-4
EDGE_GAP = 1e-6  # of h: how far before and after its edge a piece ends and the next begins


# The products' bounds are compile-time constants (N_BEARING, TORSION): the compiler unrolls and
# vectorises them, which it did not for bounds read from an array (0.061 against 0.11 s per
# simulated second in prescribed mode).
@njit(cache=True, error_model="numpy", inline="always")
def add_block(MT, m, x, out, start, first, end, sign):
    """out[start:end] += sign M[m, start:end, first:end] x[first:end], column by column from the
    transposed MT: the inner loop runs down a contiguous column, which vectorises."""
    for k in range(first, end):
        xk = sign * x[k]
        for r in range(start, end):
            out[r] += MT[m, k, r] * xk


@njit(cache=True, error_model="numpy", inline="always")
def add_rest(MT, m, x, out, sign):
    """out += sign M[m] x over the states after the bearing's: the torsional shaft's block in
    bench mode, the diagonal for every other state."""
    if x.size == N_STATE:
        out[N_BEARING] += sign * MT[m, N_BEARING, N_BEARING] * x[N_BEARING]
        return
    for r in range(N_BEARING, TORSION_START):
        out[r] += sign * MT[m, r, r] * x[r]
    add_block(MT, m, x, out, TORSION_START, TORSION_START, TORSION_END, sign)
    for r in range(TORSION_END, N_STATE_BENCH):
        out[r] += sign * MT[m, r, r] * x[r]


@njit(cache=True, error_model="numpy", inline="always")
def add_product(MT, m, x, out, first, sign):
    """out += sign M[m] x: the bearing's block from column ``first`` (FIRST_FORCED for values of
    N, which is zero in the displacement rows), then the other states (:func:`add_rest`)."""
    add_block(MT, m, x, out, 0, first, N_BEARING, sign)
    add_rest(MT, m, x, out, sign)


@njit(cache=True, error_model="numpy", inline="always")
def product(MT, m, x, out):
    """out = M[m] x."""
    for r in range(x.size):
        out[r] = 0.0
    add_product(MT, m, x, out, 0, 1.0)


@njit(cache=True, error_model="numpy", inline="always")
def remainder(dydt, y, LT, out):
    """N = f - L y, from f in ``dydt``; zero in the displacement rows, where f and L y are both
    the velocities (``splitting.linear_part`` makes those rows of L exact)."""
    for r in range(y.size):
        out[r] = dydt[r]
    for k in range(N_BEARING):  # the bearing's velocity rows
        yk = y[k]
        for r in range(FIRST_FORCED, N_BEARING):
            out[r] -= LT[0, k, r] * yk
    for r in range(FIRST_FORCED):
        out[r] = 0.0
    add_rest(LT, 0, y, out, -1.0)


@njit(cache=True, error_model="numpy", _nrt=False)
def rk4_span(t, length, rk4_step, y, work, p, q, speed_t, speed_v, load_t, load_v, race, balldef, offsets,
             cos_off, sin_off, release, force, aux):
    """Advance ``y`` from t by ``length`` s in equal RK4 steps of at most ``rk4_step``."""
    k1, k2, k3, k4, tmp = work[1], work[2], work[3], work[4], work[5]
    m = int(math.ceil(length / rk4_step))
    for k in range(m):
        sub = length / m
        ts = t + k * sub
        derivatives(ts, y, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                    offsets, cos_off, sin_off, release, force, k1, aux)
        rk4_stages(ts, sub, y, k1, k2, k3, k4, tmp, p, q, speed_t, speed_v, load_t, load_v, race,
                   balldef, offsets, cos_off, sin_off, release, force, aux)


# Not inlined, nor is rk4_span: edges are rare (about a hundred a second), and inlining them into
# the kernel made its first compilation take minutes instead of seconds.
@njit(cache=True, error_model="numpy", _nrt=False)
def edge_step(t, h, i, rk4_step, y, f, work, jumps, averaged, record, rig_rows, p, q, speed_t, speed_v, load_t,
              load_v, race, balldef, base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off, release,
              force, aux):
    """One step of h across defect edges (``app.engine.edges``) by RK4 steps of at most
    ``rk4_step``, in pieces that end at the edges: each jump is located, not stepped over.  ``f``
    holds f(t, y) on entry, and f just past the last edge on return.

    RK4, because the exponential operators exist for h only; ``rk4_step`` is RK4's stable step.
    The pieces stop EDGE_GAP h short of each edge and restart EDGE_GAP h past it, so that no
    stage of a piece evaluates the far side despite rounding.  The shaft's advance is
    extrapolated from its speed at the piece's start.

    At each edge the recorded channels jump.  A point sample would place the jump on the internal
    grid, and the anti-aliasing filter would pass that quantisation: an error of the order of h
    times the jump, in band (7 % RMS for a ball spall at 20 us).  Instead the sample whose cell
    (t_i +- h/2) holds the jump records the cell's average (the rows where ``averaged`` is 1: the
    anti-aliased channels): sample i now if the jump is in its cell, else sample i + 1, through
    ``jumps[0]``, which the caller adds when it records that sample.
    """
    k1, tmp = work[1], work[5]
    gap = EDGE_GAP * h
    done = 0.0
    while done < h:
        rest = h - done
        fraction = first_edge(y[10], f[10] * rest, p, race, balldef, offsets, base)
        # Up to just before the edge (every stage on the near side), then one step of 2 gap
        # across it, whose error is of the order of gap times the jump.
        piece = rest if fraction > 1.0 else max(0.0, min(rest, fraction * rest) - gap)
        rk4_span(t + done, piece, rk4_step, y, work, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                 offsets, cos_off, sin_off, release, force, aux)
        done += piece
        if fraction > 1.0:
            break
        bridge = min(2.0 * gap, rest - piece)
        rk4_span(t + done, bridge, rk4_step, y, work, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                 offsets, cos_off, sin_off, release, force, aux)
        done += bridge
        # The channels just before the edge (the same state, the shaft turned back over it) and
        # just after.
        for c in range(y.size):
            tmp[c] = y[c]
        tmp[10] -= 2.0 * gap * f[10]
        fx, fy, load, omega = derivatives(t + done, tmp, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                                          offsets, cos_off, sin_off, release, force, k1, aux)
        record_sample(jumps, 1, tmp, k1, fx, fy, load, omega, aux, release, force, rig_rows)
        # A ball that has entered or left the load zone takes its new slip offset here.
        load_now = load_spring_force(y, q) if p[P_BENCH] > 0.0 else profile_value(t + done, load_t, load_v)
        update_slip(y[10], load_now, p, base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off)
        fx, fy, load, omega = derivatives(t + done, y, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                                          offsets, cos_off, sin_off, release, force, f, aux)
        record_sample(jumps, 2, y, f, fx, fy, load, omega, aux, release, force, rig_rows)
        at = done / h - EDGE_GAP  # the edge, as a fraction of the step
        for r in range(averaged.size):
            jump = averaged[r] * (jumps[r, 2] - jumps[r, 1])
            if at < 0.5:
                record[r, i] += (0.5 - at) * jump
            else:
                jumps[r, 0] -= (at - 0.5) * jump


@njit(cache=True, error_model="numpy", nogil=True, _nrt=False)  # heartbeat threads run meanwhile
def integrate_chunk_exponential(y, step0, n_steps, h, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                                base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off, record,
                                rig_rows, L, state_ops, forcing_ops, rk4_step, averaged, work, ball_work, jumps, aux):
    """As :func:`app.engine.rk4.integrate_chunk`, by ETDRK4 steps with the operators
    ``L`` (as a [1, n, n] array), ``state_ops`` and ``forcing_ops`` of ``splitting.ExponentialOperators``."""
    n = y.size
    f, n1, n2, n3, n4 = work[0], work[1], work[2], work[3], work[4]
    ey, a, b, c, w = work[5], work[6], work[7], work[8], work[9]  # ey = e^{hL/2} y, for a and b
    release, force = ball_work[0], ball_work[1]
    bench = p[P_BENCH] > 0.0
    limit = p[P_MAX_DISPLACEMENT]
    half = 0.5 * h
    pending = True  # a correction may be waiting from the previous chunk (jumps[0] is zero if not)
    for i in range(n_steps):
        t = (step0 + i) * h
        load_now = load_spring_force(y, q) if bench else profile_value(t, load_t, load_v)
        update_slip(y[10], load_now, p, base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off)
        fx, fy, load, omega = derivatives_inline(t, y, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                                                 offsets, cos_off, sin_off, release, force, f, aux)
        record_sample(record, i, y, f, fx, fy, load, omega, aux, release, force, rig_rows)
        if pending:  # a jump in this sample's cell, located in the step before (edge_step)
            for r in range(averaged.size):
                record[r, i] += jumps[r, 0]
                jumps[r, 0] = 0.0
            pending = False
        if first_edge(y[10], f[10] * h, p, race, balldef, offsets, base) <= 1.0:
            edge_step(t, h, i, rk4_step, y, f, work, jumps, averaged, record, rig_rows, p, q, speed_t, speed_v,
                      load_t, load_v, race, balldef, base, eps_table, in_zone, passes, eps, offsets, cos_off,
                      sin_off, release, force, aux)
            pending = True
            status = state_status(y, limit)
            if status != STATUS_OK:
                return status, i + 1
            continue
        remainder(f, y, L, n1)

        product(state_ops, M_E2, y, ey)
        for k in range(n):
            a[k] = ey[k]
        add_product(forcing_ops, M_P2, n1, a, FIRST_FORCED, 1.0)
        derivatives_inline(t + half, a, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                           offsets, cos_off, sin_off, release, force, f, aux)
        remainder(f, a, L, n2)

        for k in range(n):
            b[k] = ey[k]
        add_product(forcing_ops, M_P2, n2, b, FIRST_FORCED, 1.0)
        derivatives_inline(t + half, b, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                           offsets, cos_off, sin_off, release, force, f, aux)
        remainder(f, b, L, n3)

        product(state_ops, M_E2, a, c)
        for k in range(n):
            w[k] = 2.0 * n3[k] - n1[k]
        add_product(forcing_ops, M_P2, w, c, FIRST_FORCED, 1.0)
        derivatives_inline(t + h, c, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                           offsets, cos_off, sin_off, release, force, f, aux)
        remainder(f, c, L, n4)

        product(state_ops, M_E, y, w)
        add_product(forcing_ops, M_B1, n1, w, FIRST_FORCED, 1.0)
        for k in range(n):
            n2[k] += n3[k]
        add_product(forcing_ops, M_B2, n2, w, FIRST_FORCED, 1.0)
        add_product(forcing_ops, M_B4, n4, w, FIRST_FORCED, 1.0)
        for k in range(n):
            y[k] = w[k]
        status = state_status(y, limit)
        if status != STATUS_OK:
            return status, i + 1
    return STATUS_OK, n_steps
