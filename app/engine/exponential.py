"""Exponential integrator of the bench (ETDRK4): the default engine.

dy/dt = L y + N(t, y), with L the block-diagonal linear part of ``app.engine.splitting`` and
N = f - L y.  Cox and Matthews' fourth-order exponential time differencing (J. Comput. Phys.
176, 2002) integrates L y exactly and N by a four-stage quadrature; with L = 0 it is classical
RK4.  Because the stiff, linear modes (the resonator at ~16 kHz, the torsional shaft) are in L,
the step is set by N, i.e. by the contact's nonlinearity and the defects: 20 us instead of RK4's
5 us, within 1 % RMS of a 4x finer step (docs/validation.md).

One step of h from (t, y), each N an evaluation of :func:`derivatives` minus L times the state
(:func:`remainder`; the last three evaluations only of what that needs, ``forces_and_rig``):

    a  = e^{hL/2} y + P2 N(t, y)
    b  = e^{hL/2} y + P2 N(t + h/2, a)
    c  = e^{hL/2} a + P2 (2 N(t + h/2, b) - N(t, y))
       = e^{hL} y + C1 N(t, y) + 2 P2 N(t + h/2, b),   C1 = e^{hL/2} P2 - P2
    y' = e^{hL} y + B1 N(t, y) + B2 (N(t + h/2, a) + N(t + h/2, b)) + B4 N(t + h, c)

(the second form of c shares e^{hL} y with y': two products with a state per step, not three).

The matrices are precomputed for h (``ExponentialOperators``) and applied block by block: the
bearing's horizontal and vertical motion, the torsional shaft, a scalar for the rest; the
forcing matrices skip the displacement columns, where N is zero.  Between defect edges the
kernel neither searches for edges nor, while no ball is on a defect, evaluates the defects
(``edges.edge_clearance``).  Slip, recording and the divergence check are the RK4 kernel's
(``app.engine.kernel``); ``docs/performance.md`` (issue 18) says what each of these bought.
"""

import math

import numpy as np
from numba import njit

from app.engine.edges import edge_clearance, first_edge
from app.engine.kernel import (
    STATUS_OK,
    derivatives,
    derivatives_inline,
    forces_and_rig,
    load_spring_force,
    profile_value,
    record_sample,
    rk4_stages,
    state_status,
    update_slip,
)
from app.engine.layout import (
    BALL_FORCE,
    BALL_RELEASE,
    HORIZONTAL,
    HORIZONTAL_AT,
    JUMP_AFTER,
    JUMP_BEFORE,
    JUMP_CARRIED,
    M_B1,
    M_B2,
    M_B4,
    M_C1,
    M_E,
    M_E2,
    M_P2,
    N_BEARING,
    N_DISPLACEMENTS,
    N_STATE,
    N_STATE_BENCH,
    REST_AT,
    S_THETA,
    S_VXP,
    S_VXS,
    S_VYB,
    S_VYP,
    S_VYS,
    S_XP,
    S_XS,
    S_YP,
    S_YS,
    TORSION,
    TORSION_AT,
    VERTICAL,
    VERTICAL_AT,
    WORK_F,
    WORK_FULL_DECAY,
    WORK_HALF_DECAY,
    WORK_K2,
    WORK_K3,
    WORK_K4,
    WORK_N1,
    WORK_N2,
    WORK_N3,
    WORK_N4,
    WORK_SPAN_K1,
    WORK_SPAN_STAGE,
    WORK_STAGE_A,
)
from app.engine.model import P_BENCH, P_G, P_MAX_DISPLACEMENT, P_SLIP_MODE, SLIP_OFF

FIRST_FORCED = N_DISPLACEMENTS  # N is zero in the displacement rows
EDGE_GAP = 1e-6  # of h: how far before and after its edge a piece ends and the next begins
ZERO = np.zeros(N_STATE_BENCH)  # the base of a product (add_block)


# Where N is not zero in each bearing block: from its first velocity (the blocks list their
# displacements first).
HORIZONTAL_FORCED = next(i for i, state in enumerate(HORIZONTAL) if state >= FIRST_FORCED)
VERTICAL_FORCED = next(i for i, state in enumerate(VERTICAL) if state >= FIRST_FORCED)


# The blocks' states, sizes and offsets are compile-time constants (tuples and integers of
# ``splitting``): the compiler unrolls the products.
#
# Every result is written once, as ``base + product``, never copied first and then added to: a
# copy or a clearing loop becomes a memcpy or memset, and loads that follow its wide stores
# cannot be forwarded from them and stall (the same stall took half of a contact evaluation).
@njit(cache=True, error_model="numpy", inline="always")
def add_block(M, m, x, base, out, states, at, first, scale):
    """out[states] = base[states] + scale B x[states] for the block B of ``states`` stored row by
    row at ``at`` in the packed operator M[m], from its column ``first`` (the others being zero
    in x).  ``out`` may be ``base``.

    Row by row, each a sum in a register: column by column, every term was a store and a reload
    of ``out``, which the compiler cannot keep in a register (it may alias x or M).
    """
    size = len(states)
    for a in range(size):
        total = 0.0
        for b in range(first, size):
            total += M[m, at + a * size + b] * x[states[b]]
        out[states[a]] = base[states[a]] + scale * total


@njit(cache=True, error_model="numpy", inline="always")
def add_rest(M, m, x, base, out, scale):
    """:func:`add_block` over the states after the bearing's: the torsional shaft's block in bench
    mode, the scalar of the states outside the blocks for the others."""
    c = scale * M[m, REST_AT]
    if x.size == N_STATE:
        out[N_BEARING] = base[N_BEARING] + c * x[N_BEARING]
        return
    for r in range(N_BEARING, TORSION[0]):
        out[r] = base[r] + c * x[r]
    add_block(M, m, x, base, out, TORSION, TORSION_AT, 0, scale)
    for r in range(TORSION[-1] + 1, N_STATE_BENCH):
        out[r] = base[r] + c * x[r]


@njit(cache=True, error_model="numpy", inline="always")
def add_forcing(M, m, x, base, out, scale):
    """out = base + scale M[m] x for a value x of N, which is zero in the bearing's displacement
    rows; ``out`` may be ``base``."""
    add_block(M, m, x, base, out, HORIZONTAL, HORIZONTAL_AT, HORIZONTAL_FORCED, scale)
    add_block(M, m, x, base, out, VERTICAL, VERTICAL_AT, VERTICAL_FORCED, scale)
    add_rest(M, m, x, base, out, scale)


@njit(cache=True, error_model="numpy", inline="always")
def product(M, m, x, out):
    """out = M[m] x."""
    # The base is the constant ZERO, not an array cleared here (see above); every state is in a
    # block or the rest, so every row is written.
    add_block(M, m, x, ZERO, out, HORIZONTAL, HORIZONTAL_AT, 0, 1.0)
    add_block(M, m, x, ZERO, out, VERTICAL, VERTICAL_AT, 0, 1.0)
    add_rest(M, m, x, ZERO, out, 1.0)


@njit(cache=True, error_model="numpy", inline="always")
def remainder(dydt, y, fx, fy, load, p, L, contact, out):
    """N = f - L y, from f in ``dydt`` and the contact force (fx, fy) and radial load it came with.

    In the bearing's rows in closed form, without the product L y: f holds the supports' springs
    and dampers, which L holds exactly, and the contact force, of which L holds the linear part
    (K_xx, K_yy) = ``contact[:2]`` (``splitting.linear_part``).  What is left is the contact's
    residual, the load and gravity, over the masses (``contact[2:]`` = 1/m_s, 1/m_p, so that no
    division is left here); N is zero in the displacement rows.
    """
    g = p[P_G]
    rx = fx - contact[0] * (y[S_XS] - y[S_XP])
    ry = fy - contact[1] * (y[S_YS] - y[S_YP])
    for r in range(FIRST_FORCED):
        out[r] = 0.0
    out[S_VXS] = -rx * contact[2]
    out[S_VYS] = (load - ry) * contact[2] - g
    out[S_VXP] = rx * contact[3]
    out[S_VYP] = ry * contact[3] - g
    out[S_VYB] = -g
    for r in range(N_BEARING, y.size):
        out[r] = dydt[r]
    if y.size == N_STATE_BENCH:  # L is zero outside its blocks
        add_block(L, 0, y, dydt, out, TORSION, TORSION_AT, 0, -1.0)


@njit(cache=True, error_model="numpy", _nrt=False)
def rk4_span(t, length, rk4_step, y, work, p, q, speed_t, speed_v, load_t, load_v, race, balldef, offsets,
             cos_off, sin_off, release, force, aux):
    """Advance ``y`` from t by ``length`` s in equal RK4 steps of at most ``rk4_step``."""
    k1, k2, k3, k4, tmp = work[WORK_SPAN_K1], work[WORK_K2], work[WORK_K3], work[WORK_K4], work[WORK_SPAN_STAGE]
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
def edge_step(t, h, i, rk4_step, y, f, work, jumps, averaged, record, columns, rig_rows, p, q, speed_t, speed_v,
              load_t, load_v, race, balldef, base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off, release,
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
    ``jumps[JUMP_CARRIED]``, which the caller adds when it records that sample.
    """
    k1, tmp = work[WORK_SPAN_K1], work[WORK_SPAN_STAGE]
    gap = EDGE_GAP * h
    done = 0.0
    while done < h:
        rest = h - done
        fraction = first_edge(y[S_THETA], f[S_THETA] * rest, p, race, balldef, offsets, base)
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
        tmp[S_THETA] -= 2.0 * gap * f[S_THETA]
        fx, fy, load, omega = derivatives(t + done, tmp, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                                          offsets, cos_off, sin_off, release, force, k1, aux)
        record_sample(jumps, JUMP_BEFORE, columns, tmp, k1, fx, fy, load, omega, aux, release, force, rig_rows)
        # A ball that has entered or left the load zone takes its new slip offset here.
        load_now = load_spring_force(y, q) if p[P_BENCH] > 0.0 else profile_value(t + done, load_t, load_v)
        update_slip(y[S_THETA], load_now, p, base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off)
        fx, fy, load, omega = derivatives(t + done, y, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                                          offsets, cos_off, sin_off, release, force, f, aux)
        record_sample(jumps, JUMP_AFTER, columns, y, f, fx, fy, load, omega, aux, release, force, rig_rows)
        at = done / h - EDGE_GAP  # the edge, as a fraction of the step
        for r in range(averaged.size):
            jump = averaged[r] * (jumps[JUMP_AFTER, r] - jumps[JUMP_BEFORE, r])
            if at < 0.5:
                record[i, r] += (0.5 - at) * jump
            else:
                jumps[JUMP_CARRIED, r] -= (at - 0.5) * jump


# nogil: heartbeat threads run meanwhile.  fastmath without nnan and ninf, which would let LLVM
# drop the divergence check's isfinite, and without afn (approximate sqrt, cos and sin).
@njit(cache=True, error_model="numpy", nogil=True, _nrt=False,
      fastmath={"contract", "nsz", "arcp", "reassoc"})
def integrate_chunk_exponential(y, step0, n_steps, h, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                                base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off, record,
                                columns, rig_rows, L, contact, state_ops, forcing_ops, rk4_step, averaged, work,
                                ball_work, jumps, aux):
    """As :func:`app.engine.rk4.integrate_chunk`, by ETDRK4 steps with the packed operators ``L``
    (as a [1, PACKED] array), ``state_ops`` and ``forcing_ops`` and the ``contact`` of
    ``splitting.ExponentialOperators``."""
    n = y.size
    f, n1, n2, n3, n4 = work[WORK_F], work[WORK_N1], work[WORK_N2], work[WORK_N3], work[WORK_N4]
    ey, w = work[WORK_HALF_DECAY], work[WORK_FULL_DECAY]  # e^{hL/2} y for a and b, e^{hL} y for c and y'
    release, force = ball_work[BALL_RELEASE], ball_work[BALL_FORCE]
    bench = p[P_BENCH] > 0.0
    limit = p[P_MAX_DISPLACEMENT]
    half = 0.5 * h
    pending = True  # a correction may be waiting from the previous chunk (zero if not)
    # No edge lies within ``clearance`` of shaft angle ``clear_from``, and there a ball is on a
    # defect if ``engaged`` (edges.edge_clearance); with slip the offsets move, and every step is
    # checked.  A step in the clear with no ball on a defect leaves the defects out of its
    # right-hand sides (``race[:on]``, ``balldef[:on]`` with on = 0): they release nothing.
    fixed_offsets = int(p[P_SLIP_MODE]) == SLIP_OFF
    clear_from, clearance, engaged = 0.0, -1.0, True
    for i in range(n_steps):
        t = (step0 + i) * h
        load_now = load_spring_force(y, q) if bench else profile_value(t, load_t, load_v)
        update_slip(y[S_THETA], load_now, p, base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off)
        cleared = abs(y[S_THETA] - clear_from) < clearance
        on_race, on_ball = race.shape[0], balldef.shape[0]
        if cleared and not engaged:
            on_race, on_ball = 0, 0
        active_race, active_ball = race[:on_race], balldef[:on_ball]
        fx, fy, load, omega = derivatives_inline(t, y, p, q, speed_t, speed_v, load_t, load_v, active_race,
                                                 active_ball, offsets, cos_off, sin_off, release, force, f, aux)
        record_sample(record, i, columns, y, f, fx, fy, load, omega, aux, release, force, rig_rows)
        if pending:  # a jump in this sample's cell, located in the step before (edge_step)
            for r in range(averaged.size):
                record[i, r] += jumps[JUMP_CARRIED, r]
                jumps[JUMP_CARRIED, r] = 0.0
            pending = False
        advance = f[S_THETA] * h
        if cleared and abs(y[S_THETA] - clear_from) + abs(advance) < clearance:
            pass
        elif first_edge(y[S_THETA], advance, p, race, balldef, offsets, base) > 1.0:
            if fixed_offsets:
                clear_from = y[S_THETA]
                clearance, engaged = edge_clearance(y[S_THETA], p, race, balldef, offsets)
        else:
            clearance = -1.0
            edge_step(t, h, i, rk4_step, y, f, work, jumps, averaged, record, columns, rig_rows, p, q, speed_t,
                      speed_v, load_t, load_v, race, balldef, base, eps_table, in_zone, passes, eps, offsets, cos_off,
                      sin_off, release, force, aux)
            pending = True
            status = state_status(y, limit)
            if status != STATUS_OK:
                return status, i + 1
            continue
        remainder(f, y, fx, fy, load, p, L, contact, n1)

        product(state_ops, M_E2, y, ey)
        # The three later stages in a loop: one copy of the right-hand side in the compiled
        # kernel instead of three, for a shorter first compilation.
        for stage in range(3):
            x = work[WORK_STAGE_A + stage]  # a, b, c; their N go to n2, n3, n4
            if stage < 2:
                add_forcing(forcing_ops, M_P2, work[WORK_N1 + stage], ey, x, 1.0)
            else:
                product(state_ops, M_E, y, w)  # e^{hL} y, for c and for y'
                add_forcing(forcing_ops, M_C1, n1, w, x, 1.0)
                add_forcing(forcing_ops, M_P2, n3, x, x, 2.0)
            at = t + half if stage < 2 else t + h
            fx, fy, load, omega = forces_and_rig(at, x, p, q, speed_t, speed_v, load_t, load_v, active_race,
                                                 active_ball, offsets, cos_off, sin_off, release, force, f, aux)
            remainder(f, x, fx, fy, load, p, L, contact, work[WORK_N2 + stage])

        for k in range(FIRST_FORCED, n):
            n2[k] += n3[k]
        add_forcing(forcing_ops, M_B1, n1, w, w, 1.0)
        add_forcing(forcing_ops, M_B2, n2, w, w, 1.0)
        add_forcing(forcing_ops, M_B4, n4, w, y, 1.0)
        status = state_status(y, limit)
        if status != STATUS_OK:
            return status, i + 1
    return STATUS_OK, n_steps
