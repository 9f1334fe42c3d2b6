"""Where everything sits in the kernels' arrays: the state, the record, ``aux`` and the scratch.

The kernels index flat float64 arrays (numba compiles module-level integers to constants, so a
name costs nothing).  Every index the kernels use is named here, once:

* the state vector ``y`` (``S_*``): eq. 1's bearing, then in bench mode the drive and loading;
* the record's rows (``ROW_*``): generated from the channel list of ``app.scenario.channels``,
  so that a channel's row is its position in ``BEARING_CHANNELS + BENCH_CHANNELS``, then the
  per-ball rows (``kernel.record_sample`` writes them; a test checks each row holds its channel);
* the right-hand side's scratch ``aux`` (``AUX_*``);
* the kernels' scratch matrices ``work``, ``ball_work`` and ``jumps`` (``WORK_*``, ``BALL_*``,
  ``JUMP_*``) with which rows live when, so that two users of one row never overlap in time.

A change here changes compiled code: ``jit_cache`` digests this file with the engine's others
and the channel list, and discards stale kernels.
"""

from app.scenario.channels import BEARING_CHANNELS, BENCH_CHANNELS

# --- State vector y -----------------------------------------------------------------------------
# Eq. 1: five displacements (m), then their velocities (m/s) in the same order, then the shaft
# angle (rad; the cage and ball-spin angles are fixed multiples of it).
S_XS, S_YS, S_XP, S_YP, S_YB = range(5)
N_DISPLACEMENTS = 5
VELOCITY = N_DISPLACEMENTS  # offset of a displacement's velocity: y[S_XS + VELOCITY] is x_s'
S_VXS, S_VYS, S_VXP, S_VYP, S_VYB = (s + VELOCITY for s in range(N_DISPLACEMENTS))
N_BEARING = 2 * N_DISPLACEMENTS  # the bearing's displacements and velocities
S_THETA = N_BEARING
N_STATE = S_THETA + 1
# Bench mode appends the drive (motor current A, motor speed rad/s, shaft twist rad, bearing-side
# speed rad/s, speed controller integral and derivative-filter states) and the loading (valve
# flow m^3/s and its rate, load pressure Pa, piston position m and velocity m/s, load controller
# integral and derivative-filter states).
S_CURRENT, S_MOTOR_SPEED, S_TWIST, S_SHAFT_SPEED, S_SPEED_I, S_SPEED_D = range(11, 17)
S_FLOW, S_FLOW_RATE, S_PRESSURE, S_PISTON, S_PISTON_SPEED, S_LOAD_I, S_LOAD_D = range(17, 24)
N_STATE_BENCH = 24

# --- The exponential integrator's operators (splitting.ExponentialOperators) -------------------
# Blocks of L: the bearing's horizontal and vertical motion (states 0-9, displacements and
# velocities of eq. 1) and, in bench mode, the torsional shaft, whose damping is the drive's one
# stiff mode (~8e4 1/s).  Every other state (shaft angle, current, controllers, loading) is slow
# against a 20 us step and has no L: there ETDRK4 is classical RK4, and its matrices are scalars.
HORIZONTAL = (S_XS, S_XP, S_VXS, S_VXP)
VERTICAL = (S_YS, S_YP, S_YB, S_VYS, S_VYP, S_VYB)
TORSION = (S_MOTOR_SPEED, S_TWIST, S_SHAFT_SPEED)
# A packed operator: each block row by row at its offset, then the scalar of the states
# outside the blocks.  62 values instead of a dense 24 x 24 matrix: the six operators fit in a
# few kB of cache.
HORIZONTAL_AT = 0
VERTICAL_AT = HORIZONTAL_AT + len(HORIZONTAL) ** 2
TORSION_AT = VERTICAL_AT + len(VERTICAL) ** 2
REST_AT = TORSION_AT + len(TORSION) ** 2
PACKED = REST_AT + 1
# Matrices of the operator arrays: ``state`` holds e^{hL}, e^{hL/2}; ``forcing`` P2, B1, B2, B4, C1.
M_E, M_E2 = 0, 1
M_P2, M_B1, M_B2, M_B4, M_C1 = 0, 1, 2, 3, 4

# --- Record rows ------------------------------------------------------------------------------
# A row per channel, in the channel list's order: the bearing's channels, then (when any bench
# channel is asked for) the drive's and loading's, then per ball its released deformation
# (balls 1..n_b) and its contact force (balls 1..n_b).
RECORD_ROWS: dict[str, int] = {c.name: i for i, c in enumerate(BEARING_CHANNELS + BENCH_CHANNELS)}
N_RECORD = len(BEARING_CHANNELS)
N_RECORD_BENCH = len(BENCH_CHANNELS)
ROW_OMEGA = RECORD_ROWS["omega"]
ROW_LOAD = RECORD_ROWS["load"]
ROW_ACC_X = RECORD_ROWS["acc_x"]
ROW_ACC_Y = RECORD_ROWS["acc_y"]
ROW_ACC_PEDESTAL_X = RECORD_ROWS["acc_pedestal_x"]
ROW_ACC_PEDESTAL_Y = RECORD_ROWS["acc_pedestal_y"]
ROW_ACC_SENSOR = RECORD_ROWS["acc_sensor"]
ROW_XS = RECORD_ROWS["xs"]  # xs, ys, xp, yp, yb in the state's order: ROW_XS + S_*
ROW_FX = RECORD_ROWS["fx"]
ROW_FY = RECORD_ROWS["fy"]
ROW_MOTOR_CURRENT = RECORD_ROWS["motor_current"]
ROW_MOTOR_VOLTAGE = RECORD_ROWS["motor_voltage"]
ROW_MOTOR_SPEED = RECORD_ROWS["motor_speed"]
ROW_SHAFT_TORQUE = RECORD_ROWS["shaft_torque"]
ROW_SPEED_COMMAND = RECORD_ROWS["speed_command"]
ROW_VALVE_CURRENT = RECORD_ROWS["valve_current"]
ROW_VALVE_FLOW = RECORD_ROWS["valve_flow"]
ROW_CYLINDER_PRESSURE = RECORD_ROWS["cylinder_pressure"]
ROW_PISTON_POSITION = RECORD_ROWS["piston_position"]
ROW_PISTON_VELOCITY = RECORD_ROWS["piston_velocity"]
ROW_LOAD_COMMAND = RECORD_ROWS["load_command"]
DISPLACEMENT_NAMES = ("xs", "ys", "xp", "yp", "yb")
assert tuple(RECORD_ROWS[n] for n in DISPLACEMENT_NAMES) == tuple(ROW_XS + s for s in range(N_DISPLACEMENTS))


def ball_rows(rig_rows: int, n_balls: int) -> tuple[int, int]:
    """Rows of ball 1's released deformation and of ball 1's contact force, given how many rig
    rows the record holds (0 or N_RECORD_BENCH)."""
    first = N_RECORD + rig_rows
    return first, first + n_balls


# --- aux: the right-hand side's outputs besides dydt, and its memory of the cage angle -----------
# Written by rig_derivatives (bench mode): motor voltage V, valve current A, shaft torque N m,
# speed command rad/s, load command N.  Then the cage angle last evaluated by cage_trig, with its
# cos and sin (NaN before the first: kernel.new_aux).
AUX_VOLTAGE, AUX_VALVE_CURRENT, AUX_TORQUE, AUX_SPEED_COMMAND, AUX_LOAD_COMMAND = range(5)
AUX_CAGE, AUX_CAGE_COS, AUX_CAGE_SIN = range(5, 8)
N_AUX = 8

# --- work: state-sized scratch rows, float64[N_WORK, n_state] ----------------------------------
# WORK_F lives for a whole step: f(t, y) at the step's start (RK4's k1, ETDRK4's f), and through
# an edge step f just past the last edge.
WORK_F = 0
# An RK4 step of the RK4 kernel (kernel.rk4_stages) takes k2-k4 and its stage state from here;
# an edge step's RK4 spans (exponential.rk4_span) take the same k2-k4 and a k1 and a stage state
# of their own (the k1 must not be WORK_F).  An edge step replaces the step's own stages, so the
# two never overlap; edge_step reuses SPAN_K1 and SPAN_STAGE between its spans.  The two stage
# rows could be one; they are not, because moving the RK4 kernel's to row 5 changed its output
# in the 12th digit (the compiled code differs), and this layout was introduced bit for bit.
WORK_SPAN_K1 = 1
WORK_K2, WORK_K3, WORK_K4 = 2, 3, 4
WORK_SPAN_STAGE = 5
WORK_STAGE = 6
# ETDRK4 (exponential kernel): N at its four stages, e^{hL/2} y, the stages a, b, c, and e^{hL} y
# (which becomes y').  An edge step replaces the step's ETDRK4 stages: it may reuse their rows.
WORK_N1, WORK_N2, WORK_N3, WORK_N4 = 1, 2, 3, 4
WORK_HALF_DECAY = 5  # e^{hL/2} y
WORK_STAGE_A = 6  # a, b, c at WORK_STAGE_A + 0, 1, 2; their N at WORK_N2 + 0, 1, 2
WORK_FULL_DECAY = 9  # e^{hL} y, then y'
N_WORK = 10

# --- ball_work: per-ball scratch, float64[N_BALL_WORK, n_b] -------------------------------------
BALL_RELEASE, BALL_FORCE = 0, 1  # released deformation m, contact force N, of the last evaluation
N_BALL_WORK = 2

# --- jumps: the record's rows at a defect edge, float64[N_JUMPS, n_columns] ---------------------
# JUMP_CARRIED: the part of a jump that belongs to the next sample's cell, added when the next
# sample is recorded (it may wait across a chunk's end); the record just before and just after
# the edge (edge_step).
JUMP_CARRIED, JUMP_BEFORE, JUMP_AFTER = 0, 1, 2
N_JUMPS = 3
