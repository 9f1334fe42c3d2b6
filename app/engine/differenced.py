"""Channels formed from the displacement record instead of sampled (``DifferencedChannels``).

Above one step per output sample, the five accelerations are second differences of the
displacements and the contact forces follow from the shaft's equation of motion: a point sample
of an impact's acceleration folds what lies above the internal grid's Nyquist frequency into the
band (docs/validation.md, "Across the parameter space").  This module says which record rows
make which channel; ``app.engine.decimation.DifferencedChannels`` forms and filters them.
"""

import numpy as np

from app.engine.layout import DISPLACEMENT_NAMES, RECORD_ROWS
from app.engine.model import P_G, P_KS, P_MS, P_RS, BearingModel

# Record rows the differenced channels are formed from, and their positions in it.
DIFFERENCE_CHANNELS = ("load", *DISPLACEMENT_NAMES)
DIFFERENCE_ROWS = np.array([RECORD_ROWS[name] for name in DIFFERENCE_CHANNELS])
LOAD, XS, YS, XP, YP, YB = range(len(DIFFERENCE_CHANNELS))
DIFFERENCED = ("acc_x", "acc_y", "acc_pedestal_x", "acc_pedestal_y", "acc_sensor", "fx", "fy")
# The differences see the state's rounding, eps |x| / h^2 in m/s^2: at most this much.
ROUNDING = np.finfo(float).eps
ROUNDING_FLOOR = 1e-6  # m/s^2, 0.1 ug


def differenced_coefficients(names: list[str], model: BearingModel
                             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A, B, C, d of :class:`DifferencedChannels` over DIFFERENCE_ROWS for the given channels:
    second derivatives of the displacements (eq. 1's accelerations), and the contact forces from
    the shaft's equation, f_x = -(m_s x_s'' + R_s x_s' + K_s x_s), f_y = F_y - m_s g - (...)."""
    p = model.params
    A, B, C = (np.zeros((len(names), DIFFERENCE_ROWS.size)) for _ in range(3))
    d = np.zeros(len(names))
    for i, name in enumerate(names):
        if name == "acc_x":
            A[i, XS], A[i, XP] = 1.0, -1.0
        elif name == "acc_y":
            A[i, YS], A[i, YP] = 1.0, -1.0
        elif name.startswith("acc_"):
            A[i, {"acc_pedestal_x": XP, "acc_pedestal_y": YP, "acc_sensor": YB}[name]] = 1.0
        else:
            row = XS if name == "fx" else YS
            A[i, row], B[i, row], C[i, row] = -p[P_MS], -p[P_RS], -p[P_KS]
            if name == "fy":
                C[i, LOAD], d[i] = 1.0, -p[P_MS] * p[P_G]
    return A, B, C, d
