"""Classical RK4 kernel of the bench (``simulation.integrator = "rk4"``), the reference integrator.

The same right-hand side as the exponential kernel (``app.engine.kernel``), stepped by RK4, with
defect edges located as the exponential kernel does (``edge_step``): a step that would cross the
jump of a ball spall or an Hr1 defect is split at the edge, so RK4 converges at fourth order
there too (stepped over, a jump makes it first order: 2.4-3.9 % off at 5 us).
"""

from numba import njit

from app.engine.edges import first_edge
from app.engine.exponential import edge_step
from app.engine.kernel import (
    STATUS_OK,
    derivatives,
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
    JUMP_CARRIED,
    S_THETA,
    WORK_F,
    WORK_K2,
    WORK_K3,
    WORK_K4,
    WORK_STAGE,
)
from app.engine.model import P_BENCH, P_MAX_DISPLACEMENT


@njit(cache=True, error_model="numpy", nogil=True, _nrt=False)  # heartbeat threads run meanwhile
def integrate_chunk(y, step0, n_steps, h, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                    base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off, record, columns,
                    rig_rows, rk4_step, averaged, work, ball_work, jumps, aux):
    """Advance ``y`` in place by ``n_steps`` RK4 steps of ``h`` s from t = step0 h.

    Row i of ``record`` receives the recorded channels at t = (step0 + i) h, before step i, in
    the columns ``columns`` gives them (``kernel.record_sample``; ``rig_rows`` is 0 or
    N_RECORD_BENCH: whether the drive and loading channels are computed at all).
    ``rk4_step``, ``averaged`` and ``jumps`` are those of :func:`app.engine.exponential.edge_step`.

    Returns
    -------
    (status, steps): STATUS_OK and n_steps, or the failure status and the number of the step
    (1-based within the chunk) after which the state was non-finite or ran away.
    """
    k1, k2, k3, k4, tmp = work[WORK_F], work[WORK_K2], work[WORK_K3], work[WORK_K4], work[WORK_STAGE]
    release, force = ball_work[BALL_RELEASE], ball_work[BALL_FORCE]
    bench = p[P_BENCH] > 0.0
    limit = p[P_MAX_DISPLACEMENT]
    pending = True  # a jump correction may be waiting from the previous chunk (zero if not)
    for i in range(n_steps):
        t = (step0 + i) * h
        load_now = load_spring_force(y, q) if bench else profile_value(t, load_t, load_v)
        update_slip(y[S_THETA], load_now, p, base, eps_table, in_zone, passes, eps, offsets, cos_off, sin_off)
        fx, fy, load, omega = derivatives(t, y, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                                          offsets, cos_off, sin_off, release, force, k1, aux)
        record_sample(record, i, columns, y, k1, fx, fy, load, omega, aux, release, force, rig_rows)
        if pending:
            for r in range(averaged.size):
                record[i, r] += jumps[JUMP_CARRIED, r]
                jumps[JUMP_CARRIED, r] = 0.0
            pending = False
        if first_edge(y[S_THETA], k1[S_THETA] * h, p, race, balldef, offsets, base) <= 1.0:
            edge_step(t, h, i, min(rk4_step, h), y, k1, work, jumps, averaged, record, columns, rig_rows, p, q,
                      speed_t, speed_v, load_t, load_v, race, balldef, base, eps_table, in_zone, passes, eps,
                      offsets, cos_off, sin_off, release, force, aux)
            pending = True
        else:
            rk4_stages(t, h, y, k1, k2, k3, k4, tmp, p, q, speed_t, speed_v, load_t, load_v, race, balldef,
                       offsets, cos_off, sin_off, release, force, aux)
        status = state_status(y, limit)
        if status != STATUS_OK:
            return status, i + 1
    return STATUS_OK, n_steps
