"""The linear part L of the right-hand side, and the matrix functions of the exponential integrator.

The exponential integrator (``app.engine.exponential``) writes dy/dt = f(t, y) as
L y + N(t, y) with N = f - L y and solves the L y part exactly.  Any L gives the same ODE, so L
need not be exact: it only has to hold the stiff, linear dynamics, so that what is left in N is
slow.  Here L is the Jacobian of f at the static equilibrium under the largest load, of the
healthy bearing, averaged over one ball spacing of cage angle.  It holds the resonator on the
pedestal (~16 kHz, the mode that sets RK4's 5 us step), the supports, the Hertz contact
linearised and, in bench mode, the damped torsional shaft (~8e4 1/s).  N is left with the
contact's nonlinearity and the defects, which vary on the time scale of a ball crossing a
defect, not of the stiffest mode.

L keeps only two diagonal blocks (:func:`blocks`): the bearing and the torsional shaft.  It takes
no derivative with respect to the shaft angle (the contact force depends on it only through the
ball passage, periodically), none between the bearing and the rig (the friction torque and the
radial load: one-way and slow), and none for the slow rig states, which ETDRK4 then integrates as
classical RK4 with diagonal matrices.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from app.engine.kernel import N_STATE, derivatives
from app.engine.model import P_CAGE_RATIO, BearingModel

# Blocks of L: the bearing (states 0-9, displacements and velocities of eq. 1) and, in bench mode,
# the torsional shaft (motor speed, twist, bearing-side speed: 12-14), whose damping is the drive's
# one stiff mode (~8e4 1/s).  Every other state (shaft angle, current, controllers, loading) is
# slow against a 20 us step and has no L: there ETDRK4 is classical RK4, and its matrices are
# diagonal.
N_BEARING = 10
BEARING = slice(0, N_BEARING)
TORSION = slice(12, 15)
CAGE_SAMPLES = 8  # cage angles over one ball spacing that the Jacobian is averaged over
RELATIVE_STEP = 1e-7  # central differences: relative to the state, plus ABSOLUTE_STEP
ABSOLUTE_STEP = 1e-10


def jacobian(model: BearingModel, t: float, y: np.ndarray, columns) -> np.ndarray:
    """d f / d y of the full right-hand side at (t, y) by central differences, in the given
    columns (the others zero)."""
    n = y.size
    n_b = model.n_balls
    offsets = model.ball_base_angles.copy()
    cos_off, sin_off = np.cos(offsets), np.sin(offsets)
    scratch = (np.empty(n_b), np.empty(n_b))
    aux = np.zeros(5)

    def f(state):
        out = np.zeros(n)
        derivatives(t, state, model.params, model.rig, model.speed_t, model.speed_v, model.load_t, model.load_v,
                    model.race_defects, model.ball_defects, offsets, cos_off, sin_off, *scratch, out, aux)
        return out

    jac = np.zeros((n, n))
    for c in columns:
        dy = RELATIVE_STEP * abs(y[c]) + ABSOLUTE_STEP
        up, down = y.copy(), y.copy()
        up[c] += dy
        down[c] -= dy
        jac[:, c] = (f(up) - f(down)) / (2 * dy)
    return jac


def linear_part(model: BearingModel, y_equilibrium: np.ndarray) -> np.ndarray:
    """L of the module docstring for the state ``y_equilibrium`` (any shaft angle)."""
    healthy = dataclasses.replace(model, race_defects=np.zeros((0, 7)), ball_defects=np.zeros((0, 6)))
    n = y_equilibrium.size
    spacing = 2 * np.pi / (model.n_balls * model.params[P_CAGE_RATIO])  # shaft angle per ball pitch
    inside = np.zeros((n, n), dtype=bool)
    for block in blocks(n):
        inside[block, block] = True
    columns = np.flatnonzero(inside.any(axis=0))  # the shaft angle's is not among them
    L = np.zeros((n, n))
    for k in range(CAGE_SAMPLES):
        y = y_equilibrium.copy()
        y[10] = k * spacing / CAGE_SAMPLES
        L += jacobian(healthy, 0.0, y, columns) / CAGE_SAMPLES
    L[~inside] = 0.0
    # The displacements' rates are the velocities, exactly: then N is exactly zero in those rows.
    L[:5, :] = 0.0
    L[np.arange(5), np.arange(5, 10)] = 1.0
    return L


@dataclass(frozen=True)
class ExponentialOperators:
    """What the exponential kernel applies per step of h (ETDRK4, Cox and Matthews 2002).

    Dense arrays, transposed ([matrix, column, row]: the kernel multiplies column by column), of
    which the kernel reads the diagonal :func:`blocks` and, for the other states, the diagonal.

    linear : [L], to form N = f - L y
    state : e^{hL}, e^{hL/2}, applied to states
    forcing : (h/2) phi1(hL/2), h (phi1 - 3 phi2 + 4 phi3), h (2 phi2 - 4 phi3), h (4 phi3 - phi2),
        applied to values of N
    """

    linear: np.ndarray
    state: np.ndarray
    forcing: np.ndarray


def blocks(n: int) -> list[slice]:
    """The diagonal blocks of L for a state of size n (N_STATE or N_STATE_BENCH)."""
    if n == N_STATE:
        return [BEARING]
    return [BEARING, TORSION]


def phi_functions(Z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """e^Z, phi1(Z), phi2(Z), phi3(Z), from one exponential of an augmented matrix (Saad 1992).

    phi_k(Z) = sum_j Z^j / (j + k)!, well defined for singular Z (phi_k(0) = I / k!).
    """
    m = Z.shape[0]
    big = np.zeros((4 * m, 4 * m))
    big[:m, :m] = Z
    for k in range(3):
        big[k * m:(k + 1) * m, (k + 1) * m:(k + 2) * m] = np.eye(m)
    top = expm(big)[:m]
    return top[:, :m], top[:, m:2 * m], top[:, 2 * m:3 * m], top[:, 3 * m:]


def exponential_operators(L: np.ndarray, h: float) -> ExponentialOperators:
    """The matrix functions of :class:`ExponentialOperators` for step ``h`` (s), block by block."""
    n = L.shape[0]
    state, forcing = np.zeros((2, n, n)), np.zeros((4, n, n))
    inside = np.zeros(n, dtype=bool)
    for block in blocks(n):
        inside[block] = True
    for block in blocks(n) + [slice(i, i + 1) for i in np.flatnonzero(~inside)]:
        E, phi1, phi2, phi3 = phi_functions(h * L[block, block])
        E2, half_phi1, _, _ = phi_functions(0.5 * h * L[block, block])
        state[:, block, block] = E, E2
        forcing[:, block, block] = (0.5 * h * half_phi1, h * (phi1 - 3 * phi2 + 4 * phi3),
                                    h * (2 * phi2 - 4 * phi3), h * (4 * phi3 - phi2))
    transposed = (lambda a: np.ascontiguousarray(a.transpose(0, 2, 1)))
    return ExponentialOperators(linear=transposed(L[np.newaxis]), state=transposed(state),
                                forcing=transposed(forcing))
