"""Turn a validated scenario into the flat arrays and scalars the numba kernel takes.

Nothing here runs in the time loop: it is the one place where pydantic objects become numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.engine.frequencies import cage_ratio, spin_ratio
from app.engine.hydraulics import hydraulic_stiffness
from app.engine.shapes import HR1, HR2, HR3, HR4
from app.scenario.models import BallDefect, RaceDefect, Scenario

G = 9.80665  # standard gravity, m/s^2

# Layout of the parameter vector ``p`` (compile-time constants in the kernel).
P_MS, P_RS, P_KS = 0, 1, 2
P_MP, P_RP, P_KP = 3, 4, 5
P_MR, P_RR, P_KR = 6, 7, 8
P_KB, P_CLEARANCE, P_G = 9, 10, 11
P_CAGE_RATIO, P_SPIN_RATIO = 12, 13
P_SLIP_MODE, P_SLIP_ANGLE, P_SLIP_FRACTION = 14, 15, 16
P_MAX_DISPLACEMENT = 17
P_BENCH = 18  # 1.0: drive and loading states are integrated (operation.mode "bench")
N_PARAMS = 19

# Layout of the rig parameter vector ``q`` (bench mode): drive, speed controller, loading, load
# controller.  Controllers share one layout, at offsets Q_SPEED_PID and Q_LOAD_PID.
(Q_JM, Q_CM, Q_KT, Q_KE, Q_R, Q_L, Q_KSHAFT, Q_CSHAFT, Q_JL, Q_TL, Q_MU, Q_PITCH_RADIUS,
 Q_KF, Q_KSV, Q_WSV, Q_ZSV, Q_AP, Q_VT, Q_BETA, Q_MT, Q_BC, Q_KC, Q_KENV, Q_CENV,
 Q_POSITION_LOOP, Q_POSITION_PER_NEWTON) = range(26)
Q_SPEED_PID, Q_LOAD_PID = 26, 33
# Controller fields, relative to its offset.
C_GAIN, C_TI, C_TD, C_ND, C_LIMIT, C_OPEN, C_OPEN_OUTPUT = range(7)
N_RIG_PARAMS = 40

SLIP_OFF, SLIP_FIXED, SLIP_RANDOM = 0, 1, 2

# Bearing friction and load torque change sign through standstill as tanh(omega / FRICTION_SPEED).
FRICTION_SPEED = 0.5  # rad/s

# Columns of the race-defect table.
R_INNER, R_START, R_SPAN, R_DEPTH, R_SHAPE, R_PHI1, R_PHI2 = range(7)
# Columns of the ball-defect table.
B_BALL, B_PHASE, B_SPAN_OUTER, B_SPAN_INNER, B_DEPTH_OUTER, B_DEPTH_INNER = range(6)

# A relative shaft-pedestal displacement beyond this is not a bearing any more (Hertz deflections
# are tens of micrometres): the integration has run away.
MAX_DISPLACEMENT = 5e-3  # m

_SHAPES = {"hr1": HR1, "hr2": HR2, "hr3": HR3, "hr4": HR4}


def sagitta(chord: float, diameter: float) -> float:
    """Height in m of the circular segment cut by a chord on a circle of the given diameter."""
    return (diameter - math.sqrt(diameter * diameter - chord * chord)) / 2


def max_release_depth(width: float, ball_diameter: float, race_diameter: float | None = None,
                      inner: bool = False) -> float:
    """How deep a ball can sink into a race defect of the given width, m.

    The ball's sagitta over the chord ``width`` (eq. 36) corrected by the race's own curvature:
    the outer race curves with the ball (its sagitta is subtracted), the inner race away from it
    (added), as eq. 22 does for a ball defect.  Without ``race_diameter``, eq. 36 as the paper
    writes it (the ball's sagitta alone).  A defect at least as wide as the ball lets it reach
    the bottom: no geometric limit (inf).
    """
    if width >= ball_diameter:
        return math.inf
    depth = sagitta(width, ball_diameter)
    if race_diameter is not None:
        depth += sagitta(width, race_diameter) if inner else -sagitta(width, race_diameter)
    return depth


def race_shape(defect: RaceDefect, ball_diameter: float) -> int:
    """Shape code per the table of docs/model.md, section 2 (or the forced shape)."""
    if defect.shape != "auto":
        return _SHAPES[defect.shape]
    length = defect.axial_length
    eta_bd = ball_diameter / min(length, defect.width)
    eta_d = length / defect.width
    if eta_bd > defect.hr1_threshold:
        return HR1
    if eta_bd <= 1:
        return HR4
    return HR2 if eta_d <= 1 else HR3


def race_defect_row(defect: RaceDefect, ball_diameter: float, pitch_diameter: float) -> np.ndarray:
    """One row of the race-defect table: span from eq. 12, released depth c'_d from eq. 36-37
    (geometric, or the paper's eq. 36 with ``depth_rule`` "paper")."""
    inner = defect.location == "inner"
    race_diameter = pitch_diameter - ball_diameter if inner else pitch_diameter + ball_diameter
    span = 2 * math.asin(defect.width / race_diameter)
    limit = max_release_depth(defect.width, ball_diameter,
                              race_diameter if defect.depth_rule == "geometric" else None, inner)
    depth = min(defect.depth, limit)
    shape = race_shape(defect, ball_diameter)
    ramp = 0.25 if shape == HR4 else defect.lambda_
    row = np.empty(7)
    row[R_INNER] = 1.0 if inner else 0.0
    row[R_START] = math.radians(defect.angle_deg) % (2 * math.pi)
    row[R_SPAN] = span
    row[R_DEPTH] = depth
    row[R_SHAPE] = shape
    row[R_PHI1] = ramp * span
    row[R_PHI2] = (1 - ramp) * span
    return row


def ball_defect_row(defect: BallDefect, ball_diameter: float, pitch_diameter: float) -> np.ndarray:
    """One row of the ball-defect table (eq. 15-23).

    Rolling without slip, the spall meets a race while the ball spins through the spall's own
    span 2 asin(w / D_b) (``window`` "rolling").  The paper compares the spin angle with the
    spall's width measured on each race, D_b / D_o and D_b / D_i of that (``window`` "paper").
    """
    outer_race, inner_race = pitch_diameter + ball_diameter, pitch_diameter - ball_diameter
    span = 2 * math.asin(defect.width / ball_diameter)
    paper = defect.window == "paper"
    ball_sagitta = sagitta(defect.width, ball_diameter)
    row = np.empty(6)
    row[B_BALL] = defect.ball - 1
    row[B_PHASE] = math.radians(defect.angle_deg) % (2 * math.pi)
    row[B_SPAN_OUTER] = span * ball_diameter / outer_race if paper else span
    row[B_SPAN_INNER] = span * ball_diameter / inner_race if paper else span
    row[B_DEPTH_OUTER] = ball_sagitta - sagitta(defect.width, outer_race)
    row[B_DEPTH_INNER] = ball_sagitta + sagitta(defect.width, inner_race)
    return row


def profile_arrays(points, constant: float, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """Node times (s) and values (times ``scale``) of a piecewise-linear profile or a constant."""
    if points is None:
        return np.zeros(1), np.array([constant * scale])
    data = np.asarray(points, dtype=float)
    return np.ascontiguousarray(data[:, 0]), np.ascontiguousarray(data[:, 1] * scale)


@dataclass(frozen=True)
class BearingModel:
    """Everything the kernel needs, as arrays.

    Attributes
    ----------
    params : float64[N_PARAMS], see the ``P_*`` indices
    rig : float64[N_RIG_PARAMS], drive and loading (bench mode; zeros otherwise), ``Q_*`` indices
    race_defects : float64[n, 7], see the ``R_*`` columns
    ball_defects : float64[n, 6], see the ``B_*`` columns
    ball_base_angles : float64[n_b], 2 pi (j - 1) / n_b + phi_0 in [0, 2 pi), rad
    speed_t, speed_v : shaft speed profile nodes, s and rad/s
    load_t, load_v : radial load profile nodes, s and N
    """

    params: np.ndarray
    rig: np.ndarray
    race_defects: np.ndarray
    ball_defects: np.ndarray
    ball_base_angles: np.ndarray
    speed_t: np.ndarray
    speed_v: np.ndarray
    load_t: np.ndarray
    load_v: np.ndarray

    @property
    def n_balls(self) -> int:
        return self.ball_base_angles.size


def _controller(q: np.ndarray, offset: int, controller, open_loop: bool, open_output: float) -> None:
    q[offset + C_GAIN] = controller.gain
    q[offset + C_TI] = controller.integral_time
    q[offset + C_TD] = controller.derivative_time
    q[offset + C_ND] = controller.derivative_filter
    q[offset + C_LIMIT] = controller.output_limit
    q[offset + C_OPEN] = 1.0 if open_loop else 0.0
    q[offset + C_OPEN_OUTPUT] = open_output


def rig_params(scenario: Scenario) -> np.ndarray:
    """The drive and loading of a bench-mode scenario as the ``q`` vector."""
    d, ld, b = scenario.drive, scenario.loading, scenario.bearing
    q = np.zeros(N_RIG_PARAMS)
    k_shaft = d.torsional_stiffness(b.ball_diameter, b.pitch_diameter)
    q[[Q_JM, Q_CM, Q_KT, Q_KE, Q_R, Q_L]] = (d.motor_inertia, d.motor_damping, d.torque_constant,
                                             d.back_emf_constant, d.resistance, d.inductance)
    q[[Q_KSHAFT, Q_CSHAFT, Q_JL, Q_TL]] = k_shaft, d.shaft_damping_ratio * k_shaft, d.load_inertia, d.load_torque
    q[Q_MU], q[Q_PITCH_RADIUS] = d.friction_coefficient, b.pitch_diameter / 2
    q[[Q_KF, Q_KSV, Q_WSV, Q_ZSV]] = (ld.amplifier_gain, ld.valve_gain, ld.valve_natural_frequency,
                                      ld.valve_damping)
    q[[Q_AP, Q_VT, Q_BETA, Q_MT, Q_BC, Q_KC]] = (ld.piston_area, ld.volume, ld.bulk_modulus,
                                                 ld.piston_mass, ld.piston_damping, ld.leakage)
    q[Q_KENV], q[Q_CENV] = ld.load_spring_stiffness, ld.load_spring_damping
    q[Q_POSITION_LOOP] = 1.0 if ld.loop == "position" else 0.0
    q[Q_POSITION_PER_NEWTON] = ld.commanded_position_per_newton()
    # The load controller's output limit is a voltage; the speed controller's, the motor voltage.
    _controller(q, Q_SPEED_PID, d.controller, d.control == "open_loop", d.open_loop_voltage)
    _controller(q, Q_LOAD_PID, ld.controller, ld.control == "open_loop", ld.open_loop_voltage)
    return q


def cage_angle(scenario: Scenario) -> float:
    """phi_0 of eq. 4 in rad: the given angle, or one drawn from the seed for 'random'.

    The draw uses the third child of the seed's SeedSequence; slip and noise use the first two,
    so a random cage angle leaves their draws as they were.
    """
    angle = scenario.operation.cage_angle_deg
    if angle != "random":
        return math.radians(angle) % (2 * math.pi)
    child = np.random.SeedSequence(scenario.simulation.seed).spawn(3)[2]
    return float(np.random.default_rng(child).uniform(0.0, 2 * math.pi))


def build_model(scenario: Scenario) -> BearingModel:
    b = scenario.bearing
    p = np.zeros(N_PARAMS)
    p[[P_MS, P_RS, P_KS]] = b.shaft.mass, b.shaft.damping, b.shaft.stiffness
    p[[P_MP, P_RP, P_KP]] = b.pedestal.mass, b.pedestal.damping, b.pedestal.stiffness
    p[[P_MR, P_RR, P_KR]] = b.resonator.mass, b.resonator.damping, b.resonator.stiffness
    p[P_KB], p[P_CLEARANCE], p[P_G] = b.ball_stiffness, b.clearance, G
    p[P_CAGE_RATIO] = cage_ratio(b.ball_diameter, b.pitch_diameter, b.contact_angle_deg)
    p[P_SPIN_RATIO] = spin_ratio(b.ball_diameter, b.pitch_diameter, b.contact_angle_deg)
    p[P_SLIP_MODE] = {"off": SLIP_OFF, "fixed": SLIP_FIXED, "random": SLIP_RANDOM}[b.slip.mode]
    p[P_SLIP_ANGLE], p[P_SLIP_FRACTION] = b.slip.slip_angle(b.n_balls), b.slip.fraction
    p[P_MAX_DISPLACEMENT] = MAX_DISPLACEMENT
    p[P_BENCH] = 1.0 if scenario.operation.mode == "bench" else 0.0

    races = [race_defect_row(d, b.ball_diameter, b.pitch_diameter)
             for d in scenario.defects if isinstance(d, RaceDefect)]
    balls = [ball_defect_row(d, b.ball_diameter, b.pitch_diameter)
             for d in scenario.defects if isinstance(d, BallDefect)]
    op = scenario.operation
    speed_t, speed_v = profile_arrays(op.speed_profile, op.speed_hz, 2 * math.pi)
    load_t, load_v = profile_arrays(op.load_profile, op.load_n, 1.0)
    return BearingModel(
        params=p,
        rig=rig_params(scenario) if p[P_BENCH] else np.zeros(N_RIG_PARAMS),
        race_defects=np.array(races).reshape(-1, 7),
        ball_defects=np.array(balls).reshape(-1, 6),
        ball_base_angles=(2 * math.pi * np.arange(b.n_balls) / b.n_balls + cage_angle(scenario)) % (2 * math.pi),
        speed_t=speed_t,
        speed_v=speed_v,
        load_t=load_t,
        load_v=load_v,
    )


def highest_mode(model: BearingModel) -> float:
    """Upper estimate in rad/s of the highest natural frequency of eq. 1, for the step size.

    Sums the squares of the uncoupled modes: resonator against pedestal, shaft and pedestal on
    their supports, and the Hertz contact between them linearised at Stribeck's maximum ball load
    (4.37 F / n_b) for the largest load of the profile.
    """
    p = model.params
    load = float(np.max(np.abs(model.load_v))) + (p[P_MS] + p[P_MP]) * G
    ball_load = 4.37 * load / model.n_balls
    contact = 1.5 * p[P_KB] ** (2 / 3) * ball_load ** (1 / 3) * model.n_balls / 2
    squares = (
        p[P_KR] * (1 / p[P_MP] + 1 / p[P_MR])
        + contact * (1 / p[P_MS] + 1 / p[P_MP])
        + p[P_KS] / p[P_MS]
        + p[P_KP] / p[P_MP]
    )
    q = model.rig
    if p[P_BENCH]:
        k_h = hydraulic_stiffness(q[Q_BETA], q[Q_AP], q[Q_VT])
        squares += (q[Q_KSHAFT] * (1 / q[Q_JM] + 1 / q[Q_JL]) + q[Q_WSV] ** 2
                    + (k_h + q[Q_KENV]) / q[Q_MT]
                    + q[Q_KT] * q[Q_KE] / (q[Q_L] * q[Q_JM]))  # electro-mechanical mode
    return math.sqrt(squares)


def lead_in_time(model: BearingModel) -> float:
    """Ten decay times 2 m / R of the slowest-decaying body of eq. 1, s (60 ms with the defaults)."""
    p = model.params
    return 10 * max(2 * p[P_MS] / p[P_RS], 2 * p[P_MP] / p[P_RP], 2 * p[P_MR] / p[P_RR])


def fastest_decay(model: BearingModel) -> float:
    """Largest rate in 1/s of the overdamped (real) modes of the drive and loading, 0 without.

    These limit the step by stability only (RK4 is stable for real lambda h > -2.78), not by
    accuracy: the torsional shaft's damping c_S (1/J_M + 1/J_L) ~ 8e4 1/s, the armature R/L,
    the piston's B_c/M_t and the controllers' derivative filters.
    """
    p, q = model.params, model.rig
    if not p[P_BENCH]:
        return 0.0
    load = float(np.max(np.abs(model.load_v)))
    rates = [
        q[Q_CSHAFT] * (1 / q[Q_JM] + 1 / q[Q_JL]),  # damped torsional shaft
        q[Q_R] / q[Q_L],  # armature
        (q[Q_BC] + q[Q_CENV]) / q[Q_MT],  # piston on its damping and the load path's
        4 * q[Q_BETA] * q[Q_KC] / q[Q_VT],  # leakage
        2 * q[Q_ZSV] * q[Q_WSV],  # valve
        # friction torque near standstill: d(mu |f| r tanh(w / w0)) / dw / J_L, |f| <= the load
        q[Q_MU] * load * q[Q_PITCH_RADIUS] / (FRICTION_SPEED * q[Q_JL]),
    ]
    for c in (Q_SPEED_PID, Q_LOAD_PID):
        if q[c + C_TD] > 0:
            rates.append(q[c + C_ND] / q[c + C_TD])
    return max(rates)


def rig_rates(model: BearingModel) -> float:
    """Largest rate in 1/s of the rig's dynamics outside the exponential integrator's L (which
    holds the bearing and the torsional shaft), 0 in prescribed mode: ETDRK4 steps these states
    as classical RK4.  The armature and the electro-mechanical mode, the servo valve, the
    cylinder (hydraulic stiffness and load spring against the piston, its damping and leakage)
    and the controllers' derivative filters."""
    p, q = model.params, model.rig
    if not p[P_BENCH]:
        return 0.0
    k_h = hydraulic_stiffness(q[Q_BETA], q[Q_AP], q[Q_VT])
    rates = [
        q[Q_R] / q[Q_L],
        math.sqrt(q[Q_KT] * q[Q_KE] / (q[Q_L] * q[Q_JM])),
        q[Q_WSV] * (1 + 2 * q[Q_ZSV]),
        math.sqrt((k_h + q[Q_KENV]) / q[Q_MT]) + (q[Q_BC] + q[Q_CENV]) / q[Q_MT],
        4 * q[Q_BETA] * q[Q_KC] / q[Q_VT],
    ]
    for c in (Q_SPEED_PID, Q_LOAD_PID):
        if q[c + C_TD] > 0:
            rates.append(q[c + C_ND] / q[c + C_TD])
    return max(rates)


def race_crossing_time(model: BearingModel, row: np.ndarray) -> float:
    """Time in s a ball needs to cross the race defect of ``row`` at the profile's highest speed
    (``inf`` if the shaft does not turn).  A ball runs over the outer race at the cage speed, over
    the inner race at shaft minus cage speed."""
    omega = float(np.max(model.speed_v))
    ratio = 1 - model.params[P_CAGE_RATIO] if row[R_INNER] > 0 else model.params[P_CAGE_RATIO]
    return row[R_SPAN] / (ratio * omega) if omega > 0 else math.inf


def ball_crossing_time(model: BearingModel, row: np.ndarray) -> float:
    """Time in s the ball spall of ``row`` needs to cross the narrower of its windows on the
    races at the profile's highest speed: it turns with the ball's spin (``inf`` at rest)."""
    omega = float(np.max(model.speed_v))
    window = min(row[B_SPAN_OUTER], row[B_SPAN_INNER])
    return window / (model.params[P_SPIN_RATIO] * omega) if omega > 0 else math.inf


def narrowest_crossing(model: BearingModel) -> float:
    """Shortest time in s a ball needs to cross a defect at the highest speed of the profile,
    ``inf`` without defects."""
    return min([race_crossing_time(model, row) for row in model.race_defects]
               + [ball_crossing_time(model, row) for row in model.ball_defects], default=math.inf)


def has_jumps(model: BearingModel) -> bool:
    """True if the right-hand side jumps: a released deformation at a defect's edge (a ball
    spall, or a race defect of shape Hr1; the other shapes start and end continuously), or a
    slipping ball's angle where it enters or leaves the load zone."""
    return (model.ball_defects.shape[0] > 0 or bool(np.any(model.race_defects[:, R_SHAPE] == HR1))
            or model.params[P_SLIP_MODE] != SLIP_OFF)


_SHAPE_NAMES = {code: name for name, code in _SHAPES.items()}


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def defect_summary(scenario: Scenario, model: BearingModel) -> list[dict]:
    """What the engine made of each defect, in the scenario's order, for a result's metadata:
    the shape used, the released depth and angular spans it computed, the time a ball takes to
    cross it at the highest speed (``crossing_s``, None at rest), and which of the defect's
    fields are at their default values (the defaults decided them)."""
    summary = []
    races, balls = iter(model.race_defects), iter(model.ball_defects)
    for defect in scenario.defects:
        # At their default value rather than "not given": the service stores a scenario with every
        # default filled in, so what the user left out is only seen as a value equal to the default.
        fields = type(defect).model_fields
        defaulted = sorted(field.alias or name for name, field in fields.items()
                           if name != "location" and getattr(defect, name) == field.get_default(call_default_factory=True))
        if isinstance(defect, RaceDefect):
            row = next(races)
            summary.append({
                "location": defect.location, "shape": _SHAPE_NAMES[int(row[R_SHAPE])],
                "axial_length": defect.axial_length, "released_depth": float(row[R_DEPTH]),
                "span_deg": math.degrees(row[R_SPAN]), "crossing_s": _finite(race_crossing_time(model, row)),
                "defaulted": defaulted})
        else:
            row = next(balls)
            summary.append({
                "location": "ball", "ball": defect.ball,
                "released_depth_outer": float(row[B_DEPTH_OUTER]), "released_depth_inner": float(row[B_DEPTH_INNER]),
                "window_outer_deg": math.degrees(row[B_SPAN_OUTER]),
                "window_inner_deg": math.degrees(row[B_SPAN_INNER]),
                "crossing_s": _finite(ball_crossing_time(model, row)), "defaulted": defaulted})
    return summary

