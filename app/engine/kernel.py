"""Numba right-hand side of the bench: 5-DoF defective bearing (paper eq. 1-37), and in bench mode
the DC drive and the electro-hydraulic loading (eq. 43-58), integrated together by one of the
kernels (ETDRK4 by default, classical RK4 as the reference).

State vector ``y`` (float64[N_STATE], or float64[N_STATE_BENCH] in bench mode), the record's
rows and every scratch slot: ``app.engine.layout``.

In prescribed mode the speed and load are profiles of time; in bench mode they are the outputs of
the drive (omega_s, state 14) and of the load spring (k (x_piston) + c v_piston), and the profiles
are the controllers' set-points.  The coupling is one-way for the load (the shaft's micrometre
motion does not feed back into the cylinder) and two-way for the speed (the bearing's contact force
sets the friction torque the drive sees).

Tricks, each cheap to verify:

* Ball angles by rotation: theta_j = theta_c + offset_j, so cos/sin theta_j come from one cos/sin
  of the cage angle and the per-ball cos/sin of the offsets (updated only when slip changes them),
  instead of n_b trigonometric pairs per stage.
* Slip (eq. 6-7) is piecewise constant: it is updated between steps, never inside the right-hand
  side, so every RK stage sees the same ODE and the result is deterministic.
* Accelerations and contact forces are recorded from the first RK stage, which evaluates the
  right-hand side at the sample point anyway: no finite differences, no extra evaluation.
* No reference counting: the kernels are compiled with ``_nrt=False`` and use scratch arrays the
  caller owns, so they allocate nothing.  With counting on, numba incremented and decremented the
  count of every array handed to a helper, atomically: 57 % of the run time under perf.  Small
  helpers are ``inline="always"``; ``derivatives`` is called (a call is cheap without counts),
  and inlined only in the exponential kernel's four stages (``derivatives_inline``).
* ``error_model="numpy"`` drops the zero-division checks of the divisions (a division by zero
  gives inf/NaN, which the divergence check reports).

The kernels run ``n_steps`` steps per call and keep all state in arrays owned by the caller, so
the caller can report progress and stop between chunks.  This module holds the right-hand side
and its pieces; the kernels are ``app.engine.exponential`` (ETDRK4, the default) and
``app.engine.rk4`` (``simulation.integrator = "rk4"``).
"""

import math

import numpy as np
from numba import njit

from app.engine.layout import (
    AUX_CAGE,
    AUX_CAGE_COS,
    AUX_CAGE_SIN,
    AUX_LOAD_COMMAND,
    AUX_SPEED_COMMAND,
    AUX_TORQUE,
    AUX_VALVE_CURRENT,
    AUX_VOLTAGE,
    N_AUX,
    N_DISPLACEMENTS,
    ROW_ACC_PEDESTAL_X,
    ROW_ACC_PEDESTAL_Y,
    ROW_ACC_SENSOR,
    ROW_ACC_X,
    ROW_ACC_Y,
    ROW_CYLINDER_PRESSURE,
    ROW_FX,
    ROW_FY,
    ROW_LOAD,
    ROW_LOAD_COMMAND,
    ROW_MOTOR_CURRENT,
    ROW_MOTOR_SPEED,
    ROW_MOTOR_VOLTAGE,
    ROW_OMEGA,
    ROW_PISTON_POSITION,
    ROW_PISTON_VELOCITY,
    ROW_SHAFT_TORQUE,
    ROW_SPEED_COMMAND,
    ROW_VALVE_CURRENT,
    ROW_VALVE_FLOW,
    ROW_XS,
    S_CURRENT,
    S_FLOW,
    S_FLOW_RATE,
    S_LOAD_D,
    S_LOAD_I,
    S_MOTOR_SPEED,
    S_PISTON,
    S_PISTON_SPEED,
    S_PRESSURE,
    S_SHAFT_SPEED,
    S_SPEED_D,
    S_SPEED_I,
    S_THETA,
    S_TWIST,
    S_VXP,
    S_VXS,
    S_VYB,
    S_VYP,
    S_VYS,
    S_XP,
    S_XS,
    S_YB,
    S_YP,
    S_YS,
    VELOCITY,
    ball_rows,
)
from app.engine.model import (
    B_BALL,
    B_DEPTH_INNER,
    B_DEPTH_OUTER,
    B_PHASE,
    B_SPAN_INNER,
    B_SPAN_OUTER,
    C_GAIN,
    C_LIMIT,
    C_ND,
    C_OPEN,
    C_OPEN_OUTPUT,
    C_TD,
    C_TI,
    FRICTION_SPEED,
    P_BENCH,
    P_CAGE_RATIO,
    P_CLEARANCE,
    P_G,
    P_KB,
    P_KP,
    P_KR,
    P_KS,
    P_MP,
    P_MR,
    P_MS,
    P_RP,
    P_RR,
    P_RS,
    P_SLIP_ANGLE,
    P_SLIP_FRACTION,
    P_SLIP_MODE,
    P_SPIN_RATIO,
    Q_AP,
    Q_BC,
    Q_BETA,
    Q_CENV,
    Q_CM,
    Q_CSHAFT,
    Q_JL,
    Q_JM,
    Q_KC,
    Q_KE,
    Q_KENV,
    Q_KF,
    Q_KSHAFT,
    Q_KSV,
    Q_KT,
    Q_L,
    Q_LOAD_PID,
    Q_MT,
    Q_MU,
    Q_PITCH_RADIUS,
    Q_POSITION_LOOP,
    Q_POSITION_PER_NEWTON,
    Q_R,
    Q_SPEED_PID,
    Q_TL,
    Q_VT,
    Q_WSV,
    Q_ZSV,
    R_DEPTH,
    R_INNER,
    R_PHI1,
    R_PHI2,
    R_SHAPE,
    R_SPAN,
    R_START,
    SLIP_OFF,
    SLIP_RANDOM,
)
from app.engine.shapes import race_release

STATUS_OK, STATUS_NOT_FINITE, STATUS_RUNAWAY = 0, 1, 2

ROTATION_LIMIT = 1e-2  # rad
record_ball_rows = njit(cache=True, inline="always")(ball_rows)


TWO_PI = 2.0 * math.pi


def new_aux() -> np.ndarray:
    """A scratch array ``aux`` for the right-hand side, with no cage angle evaluated yet."""
    aux = np.zeros(N_AUX)
    aux[AUX_CAGE] = np.nan
    return aux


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
    # Not ``= 0.0``: that loop becomes a memset, whose wide stores the contact loop's loads of
    # ``release`` cannot forward from; the stall doubled the cost of a contact evaluation.  The
    # square keeps the zero positive.
    for j in range(offsets.size):
        release[j] = 0.0 * (offsets[j] * offsets[j])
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
def cage_trig(cage, aux):
    """cos and sin of the cage angle ``cage`` (rad), rotated from the last angle evaluated.

    ``aux[AUX_CAGE]``, ``aux[AUX_CAGE_COS]``, ``aux[AUX_CAGE_SIN]`` hold that angle and its cos
    and sin (NaN before the first).
    Within ROTATION_LIMIT of it, the difference d is a rotation by the series of cos d and sin d
    to d^6 and d^7, whose remainder (d^8 / 8! < 3e-21) is below rounding: four of these cost
    what one cos-sin pair costs, and the four stages of a step lie within 1e-3 rad of each other.
    """
    d = cage - aux[AUX_CAGE]
    if abs(d) <= ROTATION_LIMIT:  # False for NaN
        d2 = d * d
        cd = 1.0 - 0.5 * d2 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0))
        sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)))
        c0, s0 = aux[AUX_CAGE_COS], aux[AUX_CAGE_SIN]
        return c0 * cd - s0 * sd, s0 * cd + c0 * sd
    c, s = math.cos(cage), math.sin(cage)
    aux[AUX_CAGE], aux[AUX_CAGE_COS], aux[AUX_CAGE_SIN] = cage, c, s
    return c, s


@njit(cache=True, error_model="numpy", inline="always")
def contact_forces(u, v, theta_s, p, race, balldef, offsets, cos_off, sin_off, release, force):
    """Hertz contact (eq. 2-3, 8-10) at relative displacement (u, v); returns (f_x, f_y) in N.

    Fills ``release`` (m) and ``force`` (N) per ball.
    """
    cage = p[P_CAGE_RATIO] * theta_s
    return contact_forces_at(u, v, theta_s, math.cos(cage), math.sin(cage), p, race, balldef, offsets, cos_off,
                             sin_off, release, force)


@njit(cache=True, error_model="numpy", inline="always")
def contact_forces_at(u, v, theta_s, cc, sc, p, race, balldef, offsets, cos_off, sin_off, release, force):
    """:func:`contact_forces` given cc, sc: the cos and sin of the cage angle."""
    defects = race.shape[0] + balldef.shape[0] > 0
    if defects:
        ball_releases(theta_s, p, race, balldef, offsets, release)
    kb = p[P_KB]
    clearance = p[P_CLEARANCE]
    fx = 0.0
    fy = 0.0
    for j in range(offsets.size):
        c = cc * cos_off[j] - sc * sin_off[j]
        s = sc * cos_off[j] + cc * sin_off[j]
        delta = u * c + v * s - clearance
        if defects:
            delta -= release[j]
        else:
            release[j] = 0.0
        f = kb * delta * math.sqrt(delta) if delta > 0.0 else 0.0
        force[j] = f
        fx += f * c
        fy += f * s
    return fx, fy


@njit(cache=True, error_model="numpy", inline="always")
def pid(error, integral, filtered, q, c):
    """Modelica-style PID with output limit and anti-windup by conditional integration.

    While the output is limited and the error drives it further into the limit, the integrator
    holds.  (Back-calculation would store the excess in the integrator; with the library's
    T_i = 800 s of the load loop it then takes hours to bleed off.)  Parameters at ``q[c + C_*]``.
    Returns (limited output, d integral / dt, d filter / dt).
    """
    if q[c + C_OPEN] > 0.0:
        return q[c + C_OPEN_OUTPUT], 0.0, 0.0
    k, ti, td = q[c + C_GAIN], q[c + C_TI], q[c + C_TD]
    derivative = 0.0
    d_filtered = 0.0
    if td > 0.0:
        nd = q[c + C_ND]
        derivative = nd * (error - filtered)
        d_filtered = nd / td * (error - filtered)
    u = k * (error + integral / ti + derivative)
    limit = q[c + C_LIMIT]
    limited = min(max(u, -limit), limit)
    d_integral = 0.0 if (limited != u and error * u > 0.0) else error
    return limited, d_integral, d_filtered


@njit(cache=True, error_model="numpy", inline="always")
def friction_sign(omega):
    """sign(omega), smoothed over FRICTION_SPEED so the torque is continuous through standstill."""
    x = omega / FRICTION_SPEED
    # tanh(x) rounds to +-1 exactly beyond |x| = 19.1: then skip the call.
    if abs(x) > 20.0:
        return math.copysign(1.0, x)
    return math.tanh(x)


@njit(cache=True, error_model="numpy", inline="always")
def load_spring_force(y, q):
    """Force in the load path, N: the radial load F_y on the shaft in bench mode."""
    return q[Q_KENV] * y[S_PISTON] + q[Q_CENV] * y[S_PISTON_SPEED]


@njit(cache=True, error_model="numpy", inline="always")
def rig_derivatives(t, y, q, speed_t, speed_v, load_t, load_v, contact_force, dydt, aux):
    """Drive (eq. 43-47) and loading (eq. 48-58) with their controllers, into ``dydt[S_CURRENT:]``.

    ``aux`` receives motor voltage, valve current, shaft torque, speed and load commands (AUX_*).
    """
    omega_command = profile_value(t, speed_t, speed_v)
    voltage, d_si, d_sd = pid((omega_command - y[S_SHAFT_SPEED]) / TWO_PI, y[S_SPEED_I], y[S_SPEED_D],
                              q, Q_SPEED_PID)
    current, motor, shaft = y[S_CURRENT], y[S_MOTOR_SPEED], y[S_SHAFT_SPEED]
    torque = q[Q_KSHAFT] * y[S_TWIST] + q[Q_CSHAFT] * (motor - shaft)
    # Load torque (a brake) and bearing friction both oppose the rotation.
    resisting = (q[Q_TL] + q[Q_MU] * contact_force * q[Q_PITCH_RADIUS]) * friction_sign(shaft)
    dydt[S_CURRENT] = (voltage - q[Q_R] * current - q[Q_KE] * motor) / q[Q_L]
    dydt[S_MOTOR_SPEED] = (q[Q_KT] * current - q[Q_CM] * motor - torque) / q[Q_JM]
    dydt[S_TWIST] = motor - shaft
    dydt[S_SHAFT_SPEED] = (torque - resisting) / q[Q_JL]
    dydt[S_SPEED_I] = d_si
    dydt[S_SPEED_D] = d_sd

    load_command = profile_value(t, load_t, load_v)
    force = load_spring_force(y, q)
    if q[Q_POSITION_LOOP] > 0.0:
        error = load_command * q[Q_POSITION_PER_NEWTON] - y[S_PISTON]
    else:
        error = load_command - force
    u, d_li, d_ld = pid(error, y[S_LOAD_I], y[S_LOAD_D], q, Q_LOAD_PID)
    valve_current = q[Q_KF] * u
    w = q[Q_WSV]
    dydt[S_FLOW] = y[S_FLOW_RATE]
    dydt[S_FLOW_RATE] = w * w * (q[Q_KSV] * valve_current - y[S_FLOW]) - 2.0 * q[Q_ZSV] * w * y[S_FLOW_RATE]
    flow = y[S_FLOW] - q[Q_KC] * y[S_PRESSURE]
    dydt[S_PRESSURE] = 4.0 * q[Q_BETA] / q[Q_VT] * (flow - q[Q_AP] * y[S_PISTON_SPEED])
    dydt[S_PISTON] = y[S_PISTON_SPEED]
    dydt[S_PISTON_SPEED] = (q[Q_AP] * y[S_PRESSURE] - q[Q_BC] * y[S_PISTON_SPEED] - force) / q[Q_MT]
    dydt[S_LOAD_I] = d_li
    dydt[S_LOAD_D] = d_ld
    aux[AUX_VOLTAGE] = voltage
    aux[AUX_VALVE_CURRENT] = valve_current
    aux[AUX_TORQUE] = torque
    aux[AUX_SPEED_COMMAND] = omega_command
    aux[AUX_LOAD_COMMAND] = load_command
    return force, shaft


@njit(cache=True, error_model="numpy", inline="always")
def forces_and_rig(t, y, p, q, speed_t, speed_v, load_t, load_v, race, balldef, offsets, cos_off, sin_off, release,
                   force, dydt, aux):
    """What the exponential kernel's later stages need of :func:`derivatives`: the contact force,
    the radial load and the shaft speed (returned as f_x, f_y, F_y, omega_s), and ``dydt`` from
    the shaft angle's row on.  The bearing's rows are left out: that kernel forms them in closed
    form (``exponential.remainder``), and their five divisions were a tenth of a stage."""
    cc, sc = cage_trig(p[P_CAGE_RATIO] * y[S_THETA], aux)
    fx, fy = contact_forces_at(y[S_XS] - y[S_XP], y[S_YS] - y[S_YP], y[S_THETA], cc, sc, p, race, balldef,
                               offsets, cos_off, sin_off, release, force)
    if p[P_BENCH] > 0.0:
        load, omega = rig_derivatives(t, y, q, speed_t, speed_v, load_t, load_v,
                                      math.sqrt(fx * fx + fy * fy), dydt, aux)
    else:
        load = profile_value(t, load_t, load_v)
        omega = profile_value(t, speed_t, speed_v)
    dydt[S_THETA] = omega
    return fx, fy, load, omega


@njit(cache=True, error_model="numpy", _nrt=False)
def derivatives(t, y, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                offsets, cos_off, sin_off, release, force, dydt, aux):
    """Right-hand side of eq. 1, and of the drive and loading in bench mode.

    Returns (f_x, f_y, F_y, omega_s): contact force, radial load and shaft speed at t.  ``aux``
    (:func:`new_aux`) receives the rig's outputs and keeps the cage angle of :func:`cage_trig`.
    """
    fx, fy, load, omega = forces_and_rig(t, y, p, q, speed_t, speed_v, load_t, load_v, race, balldef, offsets,
                                         cos_off, sin_off, release, force, dydt, aux)
    g = p[P_G]
    ms, rs, ks = p[P_MS], p[P_RS], p[P_KS]
    mp, rp, kp = p[P_MP], p[P_RP], p[P_KP]
    mr, rr, kr = p[P_MR], p[P_RR], p[P_KR]
    for i in range(N_DISPLACEMENTS):
        dydt[i] = y[i + VELOCITY]
    dydt[S_VXS] = (-rs * y[S_VXS] - ks * y[S_XS] - fx) / ms
    dydt[S_VYS] = (load - ms * g - rs * y[S_VYS] - ks * y[S_YS] - fy) / ms
    dydt[S_VXP] = (-rp * y[S_VXP] - kp * y[S_XP] + fx) / mp
    dydt[S_VYP] = (-mp * g - (rp + rr) * y[S_VYP] - (kp + kr) * y[S_YP] + rr * y[S_VYB] + kr * y[S_YB] + fy) / mp
    dydt[S_VYB] = (-mr * g - rr * (y[S_VYB] - y[S_VYP]) - kr * (y[S_YB] - y[S_YP])) / mr
    return fx, fy, load, omega


# The same function inlined, for the exponential kernel's four stages (about 15 % of its time
# was the calls).  Elsewhere it is called: without reference counts (_nrt=False) a call is cheap,
# and inlining it into the RK4 pieces of edge steps too made the first compilation take minutes.
derivatives_inline = njit(cache=True, error_model="numpy", inline="always")(derivatives.py_func)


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

    A ball is in the load zone on the side of :func:`load_zone_side`; on each entry it takes the
    next eps of its row of ``eps_table``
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


@njit(cache=True, error_model="numpy", inline="always")
def rk4_stages(t, h, y, k1, k2, k3, k4, tmp, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
               offsets, cos_off, sin_off, release, force, aux):
    """Advance ``y`` in place by one RK4 step of h from t, given k1 = f(t, y)."""
    n = y.size
    half = 0.5 * h
    for c in range(n):
        tmp[c] = y[c] + half * k1[c]
    derivatives(t + half, tmp, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                offsets, cos_off, sin_off, release, force, k2, aux)
    for c in range(n):
        tmp[c] = y[c] + half * k2[c]
    derivatives(t + half, tmp, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                offsets, cos_off, sin_off, release, force, k3, aux)
    for c in range(n):
        tmp[c] = y[c] + h * k3[c]
    derivatives(t + h, tmp, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                offsets, cos_off, sin_off, release, force, k4, aux)
    for c in range(n):
        y[c] += h / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c])


@njit(cache=True, error_model="numpy", inline="always")
def state_status(y, limit):
    """STATUS_OK, or STATUS_NOT_FINITE / STATUS_RUNAWAY for a state that has diverged."""
    total = 0.0
    for c in range(y.size):
        total += y[c]
    if not math.isfinite(total):
        return STATUS_NOT_FINITE
    # Relative displacements only: the absolute ones include the static sag, which a large
    # load or a soft support legitimately makes large.
    if abs(y[S_XS] - y[S_XP]) > limit or abs(y[S_YS] - y[S_YP]) > limit or abs(y[S_YB] - y[S_YP]) > limit:
        return STATUS_RUNAWAY
    return STATUS_OK


@njit(cache=True, error_model="numpy", inline="always")
def put(record, i, columns, row, value):
    """record[i, columns[row]] = value, if channel ``row`` is recorded (its column is not -1)."""
    k = columns[row]
    if k >= 0:
        record[i, k] = value


@njit(cache=True, error_model="numpy", inline="always")
def record_sample(record, i, columns, y, dydt, fx, fy, load, omega, aux, release, force, rig_rows):
    """Row i of ``record``: the recorded channels at state ``y`` with right-hand side ``dydt``.

    Channel r (its row in ``layout``: the bearing's channels, then ``rig_rows`` drive and loading
    channels, then the per-ball ones) goes to column ``columns[r]``, or nowhere if that is -1: the
    record holds what was asked for and nothing else.  The accelerations come from ``dydt``: no
    extra evaluation, no finite differences."""
    put(record, i, columns, ROW_OMEGA, omega)
    put(record, i, columns, ROW_LOAD, load)
    put(record, i, columns, ROW_ACC_X, dydt[S_VXS] - dydt[S_VXP])
    put(record, i, columns, ROW_ACC_Y, dydt[S_VYS] - dydt[S_VYP])
    put(record, i, columns, ROW_ACC_PEDESTAL_X, dydt[S_VXP])
    put(record, i, columns, ROW_ACC_PEDESTAL_Y, dydt[S_VYP])
    put(record, i, columns, ROW_ACC_SENSOR, dydt[S_VYB])
    for c in range(N_DISPLACEMENTS):
        put(record, i, columns, ROW_XS + c, y[c])
    put(record, i, columns, ROW_FX, fx)
    put(record, i, columns, ROW_FY, fy)
    if rig_rows > 0:
        put(record, i, columns, ROW_MOTOR_CURRENT, y[S_CURRENT])
        put(record, i, columns, ROW_MOTOR_VOLTAGE, aux[AUX_VOLTAGE])
        put(record, i, columns, ROW_MOTOR_SPEED, y[S_MOTOR_SPEED])
        put(record, i, columns, ROW_SHAFT_TORQUE, aux[AUX_TORQUE])
        put(record, i, columns, ROW_SPEED_COMMAND, aux[AUX_SPEED_COMMAND])
        put(record, i, columns, ROW_VALVE_CURRENT, aux[AUX_VALVE_CURRENT])
        put(record, i, columns, ROW_VALVE_FLOW, y[S_FLOW])
        put(record, i, columns, ROW_CYLINDER_PRESSURE, y[S_PRESSURE])
        put(record, i, columns, ROW_PISTON_POSITION, y[S_PISTON])
        put(record, i, columns, ROW_PISTON_VELOCITY, y[S_PISTON_SPEED])
        put(record, i, columns, ROW_LOAD_COMMAND, aux[AUX_LOAD_COMMAND])
    release_row, force_row = record_ball_rows(rig_rows, release.size)
    if columns.size > release_row:
        for j in range(release.size):
            put(record, i, columns, release_row + j, release[j])
            put(record, i, columns, force_row + j, force[j])
