"""Static equilibrium of eq. 1, the initial state of every simulation (no start-up transient)."""

import math

import numpy as np
from scipy.optimize import root

from app.engine.kernel import N_STATE, contact_forces
from app.engine.model import P_G, P_KB, P_KP, P_KR, P_KS, P_MP, P_MR, P_MS, BearingModel


def static_equilibrium(model: BearingModel, load: float, offsets, cos_off, sin_off,
                       theta_s: float = 0.0) -> np.ndarray:
    """State of eq. 1 at rest under the radial load ``load`` (N) and gravity, balls frozen.

    The five static equations reduce to two in the relative displacement (u, v) = (x_s - x_p,
    y_s - y_p): the shaft and pedestal springs carry the contact force f(u, v), the resonator
    hangs on the pedestal.

    Returns
    -------
    float64[N_STATE], velocities zero, shaft angle ``theta_s``.
    """
    p = model.params
    ks, kp, kr = p[P_KS], p[P_KP], p[P_KR]
    ms, mp, mr, g = p[P_MS], p[P_MP], p[P_MR], p[P_G]
    n_b = model.n_balls
    release, force = np.empty(n_b), np.empty(n_b)
    scale = 1e6  # solve in micrometres so that the residuals are of order one

    def displacements(u, v):
        fx, fy = contact_forces(u, v, theta_s, p, model.race_defects, model.ball_defects,
                                offsets, cos_off, sin_off, release, force)
        xs, xp = -fx / ks, fx / kp
        ys, yp = (load - ms * g - fy) / ks, (fy - (mp + mr) * g) / kp
        return xs, ys, xp, yp

    def residual(uv):
        u, v = uv / scale
        xs, ys, xp, yp = displacements(u, v)
        return np.array([u - (xs - xp), v - (ys - yp)]) * scale

    # Initial guess: Stribeck's maximum ball load 4.37 F / n_b along the net force.
    net = load - ms * g
    guess_depth = (4.37 * abs(net) / (n_b * p[P_KB])) ** (2 / 3)
    guess = np.array([0.0, math.copysign(guess_depth, net)]) * scale
    solution = root(residual, guess, method="hybr", options={"xtol": 1e-13})
    if not solution.success or np.max(np.abs(residual(solution.x))) > 1e-6:
        raise RuntimeError(f"static equilibrium not found: {solution.message}")
    u, v = solution.x / scale
    xs, ys, xp, yp = displacements(u, v)
    y = np.zeros(N_STATE)
    y[:5] = xs, ys, xp, yp, yp - mr * g / kr
    y[10] = theta_s
    return y
