"""Numba kernel of the 5-DoF defective-bearing model (paper eq. 1-37), fixed-step RK4.

State vector ``y`` (float64[N_STATE]):

    0-4   x_s, y_s, x_p, y_p, y_b           displacements, m
    5-9   their velocities                  m/s
    10    theta_s, shaft angle              rad (cage and ball-spin angles are fixed multiples)

Tricks, each cheap to verify:

* Ball angles by rotation: theta_j = theta_c + offset_j, so cos/sin theta_j come from one cos/sin
  of the cage angle and the per-ball cos/sin of the offsets (updated only when slip changes them),
  instead of n_b trigonometric pairs per stage.
* Slip (eq. 6-7) is piecewise constant: it is updated between steps, never inside the right-hand
  side, so every RK stage sees the same ODE and the result is deterministic.
* Accelerations and contact forces are recorded from the first RK stage, which evaluates the
  right-hand side at the sample point anyway: no finite differences, no extra evaluation.
* Helpers are ``inline="always"``: called as functions, numba increments and decrements the
  reference count of every array argument on every call, which cost 60 % of the run time.
  ``error_model="numpy"`` drops the zero-division checks of the divisions (a division by zero gives
  inf/NaN, which the divergence check reports).

The kernel runs ``n_steps`` steps per call and keeps all state in arrays owned by the caller, so
the caller can report progress, stop between chunks, and later couple drive and loading states
into the same loop.
"""

import math

import numpy as np
from numba import njit

from app.engine.model import (
    B_BALL, B_DEPTH_INNER, B_DEPTH_OUTER, B_PHASE, B_SPAN_INNER, B_SPAN_OUTER,
    P_CAGE_RATIO, P_CLEARANCE, P_G, P_KB, P_KP, P_KR, P_KS, P_MAX_DISPLACEMENT, P_MP, P_MR, P_MS,
    P_RP, P_RR, P_RS, P_SLIP_ANGLE, P_SLIP_FRACTION, P_SLIP_MODE, P_SPIN_RATIO,
    R_DEPTH, R_INNER, R_PHI1, R_PHI2, R_SHAPE, R_SPAN, R_START, SLIP_OFF, SLIP_RANDOM,
)
from app.engine.shapes import race_release

N_STATE = 11
# Rows of the internal-rate record, in the order of BEARING_CHANNELS; per-ball rows follow:
# released deformation of balls 1..n_b, then contact force of balls 1..n_b.
N_RECORD = 14

STATUS_OK, STATUS_NOT_FINITE, STATUS_RUNAWAY = 0, 1, 2

TWO_PI = 2.0 * math.pi


@njit(cache=True, error_model="numpy", inline="always")
def wrap(angle):
    """Angle reduced to [0, 2 pi)."""
    return angle - TWO_PI * math.floor(angle / TWO_PI)


@njit(cache=True, error_model="numpy", inline="always")
def profile_value(t, times, values):
    """Piecewise-linear profile at time t, held constant before the first and after the last node."""
    n = times.size
    if n == 1 or t <= times[0]:
        return values[0]
    if t >= times[n - 1]:
        return values[n - 1]
    i = np.searchsorted(times, t, side="right") - 1
    w = (t - times[i]) / (times[i + 1] - times[i])
    return values[i] + w * (values[i + 1] - values[i])


@njit(cache=True, error_model="numpy", inline="always")
def ball_releases(theta_s, p, race, balldef, offsets, release):
    """Deformation released by all defects at each ball (eq. 11-27), summed per ball, into ``release``."""
    cage = p[P_CAGE_RATIO] * theta_s
    for j in range(offsets.size):
        release[j] = 0.0
    for r in range(race.shape[0]):
        start = race[r, R_START]
        if race[r, R_INNER] > 0.0:
            start += theta_s  # an inner-race defect turns with the shaft (eq. 14)
        span = race[r, R_SPAN]
        # One wrap per defect: offsets lie in [-0.1, 2 pi + 0.1) rad (base angle plus at most
        # 0.1 rad of slip), so lead + offset needs one or two corrections by 2 pi, no division.
        lead = wrap(cage - start)
        for j in range(offsets.size):
            phi = lead + offsets[j]
            while phi >= TWO_PI:
                phi -= TWO_PI
            while phi < 0.0:
                phi += TWO_PI
            if phi < span:
                release[j] += race_release(phi, span, race[r, R_DEPTH], int(race[r, R_SHAPE]),
                                           race[r, R_PHI1], race[r, R_PHI2])
    for d in range(balldef.shape[0]):
        spin = wrap(p[P_SPIN_RATIO] * theta_s + balldef[d, B_PHASE])
        j = int(balldef[d, B_BALL])
        if spin < balldef[d, B_SPAN_OUTER]:
            release[j] += balldef[d, B_DEPTH_OUTER]
        elif math.pi <= spin < math.pi + balldef[d, B_SPAN_INNER]:
            release[j] += balldef[d, B_DEPTH_INNER]


@njit(cache=True, error_model="numpy", inline="always")
def contact_forces(u, v, theta_s, p, race, balldef, offsets, cos_off, sin_off, release, force):
    """Hertz contact (eq. 2-3, 8-10) at relative displacement (u, v); returns (f_x, f_y) in N.

    Fills ``release`` (m) and ``force`` (N) per ball.
    """
    ball_releases(theta_s, p, race, balldef, offsets, release)
    cage = p[P_CAGE_RATIO] * theta_s
    cc = math.cos(cage)
    sc = math.sin(cage)
    kb = p[P_KB]
    clearance = p[P_CLEARANCE]
    fx = 0.0
    fy = 0.0
    for j in range(offsets.size):
        c = cc * cos_off[j] - sc * sin_off[j]
        s = sc * cos_off[j] + cc * sin_off[j]
        delta = u * c + v * s - clearance - release[j]
        f = kb * delta * math.sqrt(delta) if delta > 0.0 else 0.0
        force[j] = f
        fx += f * c
        fy += f * s
    return fx, fy


@njit(cache=True, error_model="numpy", inline="always")
def derivatives(t, y, p, speed_t, speed_v, load_t, load_v, race, balldef,
                offsets, cos_off, sin_off, release, force, dydt):
    """Right-hand side of eq. 1 with prescribed speed and load; returns (f_x, f_y, F_y, omega_s)."""
    fx, fy = contact_forces(y[0] - y[2], y[1] - y[3], y[10], p, race, balldef,
                            offsets, cos_off, sin_off, release, force)
    load = profile_value(t, load_t, load_v)
    omega = profile_value(t, speed_t, speed_v)
    g = p[P_G]
    ms, rs, ks = p[P_MS], p[P_RS], p[P_KS]
    mp, rp, kp = p[P_MP], p[P_RP], p[P_KP]
    mr, rr, kr = p[P_MR], p[P_RR], p[P_KR]
    for i in range(5):
        dydt[i] = y[i + 5]
    dydt[5] = (-rs * y[5] - ks * y[0] - fx) / ms
    dydt[6] = (load - ms * g - rs * y[6] - ks * y[1] - fy) / ms
    dydt[7] = (-rp * y[7] - kp * y[2] + fx) / mp
    dydt[8] = (-mp * g - (rp + rr) * y[8] - (kp + kr) * y[3] + rr * y[9] + kr * y[4] + fy) / mp
    dydt[9] = (-mr * g - rr * (y[9] - y[8]) - kr * (y[4] - y[3])) / mr
    dydt[10] = omega
    return fx, fy, load, omega


@njit(cache=True, error_model="numpy", inline="always")
def load_zone_side(load, p):
    """+1 when the balls of the upper half carry the load, -1 for the lower half.

    The sign of the static relative displacement y_s - y_p without contact: the shaft sags by
    (F_y - m_s g) / K_s, the pedestal by -(m_p + m_R) g / K_p.  A kinematic criterion: it does
    not jitter with the vibration, so each ball enters the zone exactly once per cage turn.
    """
    g = p[P_G]
    bias = (load - p[P_MS] * g) / p[P_KS] + (p[P_MP] + p[P_MR]) * g / p[P_KP]
    return 1.0 if bias >= 0.0 else -1.0


@njit(cache=True, error_model="numpy", inline="always")
def update_slip(theta_s, load, p, base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off):
    """Ball offsets with slip (eq. 6-7) for the coming step, at shaft angle ``theta_s`` and load ``load``.

    A ball is in the load zone on the side of :func:`load_zone_side`; on each entry it takes the next eps of its row of ``eps_table``
    (mode random) or the fixed fraction, and keeps it until its next entry.  Arrays ``in_zone``,
    ``passes``, ``eps`` carry the slip state from step to step.
    """
    mode = int(p[P_SLIP_MODE])
    if mode == SLIP_OFF:
        return
    side = load_zone_side(load, p)
    cage = p[P_CAGE_RATIO] * theta_s
    half_angle = 0.5 * p[P_SLIP_ANGLE]
    for j in range(base.size):
        inside = side * math.sin(cage + base[j]) > 0.0
        if inside and in_zone[j] == 0:
            passes[j] += 1
            if mode == SLIP_RANDOM:
                eps[j] = eps_table[j, min(passes[j], eps_table.shape[1] - 1)]
            else:
                eps[j] = p[P_SLIP_FRACTION]
        in_zone[j] = 1 if inside else 0
        offset = base[j] + (half_angle if inside else -half_angle) * eps[j]
        if offset != offsets[j]:
            offsets[j] = offset
            cos_off[j] = math.cos(offset)
            sin_off[j] = math.sin(offset)


@njit(cache=True, error_model="numpy")
def integrate_chunk(y, step0, n_steps, h, p, speed_t, speed_v, load_t, load_v, race, balldef,
                    base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off, record):
    """Advance ``y`` in place by ``n_steps`` RK4 steps of ``h`` s from t = step0 h.

    Column i of ``record`` receives the channels at t = (step0 + i) h, before step i.

    Returns
    -------
    (status, steps): STATUS_OK and n_steps, or the failure status and the number of the step
    (1-based within the chunk) after which the state was non-finite or ran away.
    """
    n = y.size
    nb = base.size
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    tmp = np.empty(n)
    release = np.empty(nb)
    force = np.empty(nb)
    record_balls = record.shape[0] > N_RECORD
    limit = p[P_MAX_DISPLACEMENT]
    half = 0.5 * h
    for i in range(n_steps):
        t = (step0 + i) * h
        update_slip(y[10], profile_value(t, load_t, load_v), p, base, eps_table,
                    in_zone, passes, eps, offsets, cos_off, sin_off)
        fx, fy, load, omega = derivatives(t, y, p, speed_t, speed_v, load_t, load_v, race, balldef,
                                          offsets, cos_off, sin_off, release, force, k1)
        record[0, i] = omega
        record[1, i] = load
        record[2, i] = k1[5] - k1[7]
        record[3, i] = k1[6] - k1[8]
        record[4, i] = k1[7]
        record[5, i] = k1[8]
        record[6, i] = k1[9]
        for c in range(5):
            record[7 + c, i] = y[c]
        record[12, i] = fx
        record[13, i] = fy
        if record_balls:
            for j in range(nb):
                record[N_RECORD + j, i] = release[j]
                record[N_RECORD + nb + j, i] = force[j]

        for c in range(n):
            tmp[c] = y[c] + half * k1[c]
        derivatives(t + half, tmp, p, speed_t, speed_v, load_t, load_v, race, balldef,
                    offsets, cos_off, sin_off, release, force, k2)
        for c in range(n):
            tmp[c] = y[c] + half * k2[c]
        derivatives(t + half, tmp, p, speed_t, speed_v, load_t, load_v, race, balldef,
                    offsets, cos_off, sin_off, release, force, k3)
        for c in range(n):
            tmp[c] = y[c] + h * k3[c]
        derivatives(t + h, tmp, p, speed_t, speed_v, load_t, load_v, race, balldef,
                    offsets, cos_off, sin_off, release, force, k4)
        total = 0.0
        for c in range(n):
            y[c] += h / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c])
            total += y[c]
        if not math.isfinite(total):
            return STATUS_NOT_FINITE, i + 1
        # Relative displacements only: the absolute ones include the static sag, which a large
        # load or a soft support legitimately makes large.
        if abs(y[0] - y[2]) > limit or abs(y[1] - y[3]) > limit or abs(y[4] - y[3]) > limit:
            return STATUS_RUNAWAY, i + 1
    return STATUS_OK, n_steps
