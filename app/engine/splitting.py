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

L keeps only two diagonal blocks (:func:`blocks`): the bearing and the torsional shaft.  In the
bearing's, the horizontal motion (x_s, x_p) is apart from the vertical (y_s, y_p, y_b): the
cross stiffness of the contact, K_xy = d f_x / d v, averages to a fraction of a per cent of K_xx
over a ball pitch under a radial load, and N carries what there is.  L is then two blocks of 4 and
6 states instead of one of 10, which halves the cost of its products, and the contact's share of
L is (K_xx, K_yy), from which the kernel forms N without a product
(``exponential.remainder``).  It takes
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

from app.engine.kernel import derivatives, new_aux
from app.engine.layout import (
    HORIZONTAL,
    HORIZONTAL_AT,
    N_BEARING,
    N_STATE,
    PACKED,
    REST_AT,
    S_THETA,
    S_VXP,
    S_VXS,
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
)
from app.engine.model import P_CAGE_RATIO, P_KB, P_MP, P_MS, BearingModel

CAGE_SAMPLES = 8  # cage angles over one ball spacing that the Jacobian is averaged over
RELATIVE_STEP = 1e-7  # central differences: relative to the state, plus ABSOLUTE_STEP
ABSOLUTE_STEP = 1e-10
# The supports are linear: central differences are exact for any step, and a large one (m, m/s)
# keeps the rounding of f out (relative 1e-17 instead of 1e-9).
SUPPORT_STEP = 1e-3


def jacobian(model: BearingModel, t: float, y: np.ndarray, columns, step: float | None = None) -> np.ndarray:
    """d f / d y of the full right-hand side at (t, y) by central differences, in the given
    columns (the others zero); ``step`` fixes the difference step instead of scaling it."""
    n = y.size
    n_b = model.n_balls
    offsets = model.ball_base_angles.copy()
    cos_off, sin_off = np.cos(offsets), np.sin(offsets)
    scratch = (np.empty(n_b), np.empty(n_b))
    aux = new_aux()

    def f(state):
        out = np.zeros(n)
        derivatives(t, state, model.params, model.rig, model.speed_t, model.speed_v, model.load_t, model.load_v,
                    model.race_defects, model.ball_defects, offsets, cos_off, sin_off, *scratch, out, aux)
        return out

    jac = np.zeros((n, n))
    for c in columns:
        dy = RELATIVE_STEP * abs(y[c]) + ABSOLUTE_STEP if step is None else step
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
        inside[np.ix_(block, block)] = True
    # By small steps only what is not linear: the contact (through u = x_s - x_p and v = y_s - y_p,
    # read off the shaft's columns) and the torsional shaft; the bearing's rows are rebuilt below.
    columns = [S_XS, S_YS] + ([] if n == N_STATE else list(TORSION))
    L = np.zeros((n, n))
    for k in range(CAGE_SAMPLES):
        y = y_equilibrium.copy()
        y[S_THETA] = k * spacing / CAGE_SAMPLES
        L += jacobian(healthy, 0.0, y, columns) / CAGE_SAMPLES
    # The bearing's rows again, exact: the supports (the Jacobian without the contact) and the
    # contact's averaged stiffness, where f takes the contact force (-f_x / m_s, -f_y / m_s,
    # +f_x / m_p, +f_y / m_p of u = x_s - x_p, v = y_s - y_p).  Then N = f - L y holds to
    # rounding in the closed form of the kernel (exponential.remainder), which knows only K.
    ms, mp = model.params[P_MS], model.params[P_MP]
    k_xx, k_yy = contact_terms(L, model)[:2]
    params = healthy.params.copy()
    params[P_KB] = 0.0
    supports = dataclasses.replace(healthy, params=params)
    L[:N_BEARING] = jacobian(supports, 0.0, y_equilibrium, range(N_BEARING), step=SUPPORT_STEP)[:N_BEARING]
    for (row_x, row_y), mass, sign in (((S_VXS, S_VYS), ms, -1.0), ((S_VXP, S_VYP), mp, 1.0)):
        L[row_x, [S_XS, S_XP]] += sign * k_xx / mass * np.array([1.0, -1.0])
        L[row_y, [S_YS, S_YP]] += sign * k_yy / mass * np.array([1.0, -1.0])
    L[~inside] = 0.0
    return L


@dataclass(frozen=True)
class ExponentialOperators:
    """What the exponential kernel applies per step of h (ETDRK4, Cox and Matthews 2002).

    Packed arrays, [matrix, PACKED] (:func:`pack`): the kernel multiplies block by block.

    linear : [L], to form N = f - L y
    contact : (K_xx, K_yy), N/m, the contact's share of L, and 1/m_s, 1/m_p (:func:`contact_terms`)
    state : e^{hL}, e^{hL/2}, applied to states
    forcing : P2 = (h/2) phi1(hL/2), B1 = h (phi1 - 3 phi2 + 4 phi3), B2 = h (2 phi2 - 4 phi3),
        B4 = h (4 phi3 - phi2), C1 = e^{hL/2} P2 - P2, applied to values of N
    """

    linear: np.ndarray
    contact: np.ndarray
    state: np.ndarray
    forcing: np.ndarray


def blocks(n: int) -> list[tuple[int, ...]]:
    """The diagonal blocks of L (their states) for a state of size n (N_STATE or N_STATE_BENCH)."""
    if n == N_STATE:
        return [HORIZONTAL, VERTICAL]
    return [HORIZONTAL, VERTICAL, TORSION]


def pack(M: np.ndarray, rest: float = 0.0) -> np.ndarray:
    """The blocks of the n x n matrix M, each row by row at its offset, and ``rest``, the
    value of M on the diagonal outside the blocks."""
    packed = np.zeros(PACKED)
    for block, at in zip(blocks(M.shape[0]), (HORIZONTAL_AT, VERTICAL_AT, TORSION_AT)):
        packed[at:at + len(block) ** 2] = M[np.ix_(block, block)].ravel()
    packed[REST_AT] = rest
    return packed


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


def contact_terms(L: np.ndarray, model: BearingModel) -> np.ndarray:
    """(K_xx, K_yy) of L, N/m, and 1/m_s, 1/m_p, 1/kg: what the kernel's closed form of N needs
    (``exponential.remainder``).  The pedestal's accelerations see the shaft's displacement
    through the contact alone, as K / m_p."""
    ms, mp = model.params[P_MS], model.params[P_MP]
    return np.array([L[S_VXP, S_XS] * mp, L[S_VYP, S_YS] * mp, 1 / ms, 1 / mp])


def exponential_operators(L: np.ndarray, h: float, model: BearingModel) -> ExponentialOperators:
    """The matrix functions of :class:`ExponentialOperators` for step ``h`` (s), block by block."""
    n = L.shape[0]
    state, forcing = np.zeros((2, n, n)), np.zeros((5, n, n))
    for block in blocks(n):
        at = np.ix_(block, block)
        E, phi1, phi2, phi3 = phi_functions(h * L[at])
        E2, half_phi1, _, _ = phi_functions(0.5 * h * L[at])
        state[(slice(None),) + at] = E, E2
        P2 = 0.5 * h * half_phi1
        forcing[(slice(None),) + at] = (P2, h * (phi1 - 3 * phi2 + 4 * phi3), h * (2 * phi2 - 4 * phi3),
                                        h * (4 * phi3 - phi2), E2 @ P2 - P2)
    # Outside the blocks L is zero: e^0 = 1 and phi_k(0) = 1 / k!, the weights of classical RK4.
    rest_state = (1.0, 1.0)
    rest_forcing = (0.5 * h, h * (1 - 3 / 2 + 4 / 6), h * (2 / 2 - 4 / 6), h * (4 / 6 - 1 / 2), 0.0)
    return ExponentialOperators(
        linear=pack(L)[np.newaxis], contact=contact_terms(L, model),
        state=np.array([pack(M, r) for M, r in zip(state, rest_state)]),
        forcing=np.array([pack(M, r) for M, r in zip(forcing, rest_forcing)]))
