"""Released-deformation profiles of a raceway defect (paper eq. 31-35), as numba functions.

``phi`` is the angle of the ball past the defect's leading edge, ``span`` the defect's angular span
delta_phi_d, ``depth`` the maximum released deformation c'_d.  Outside ``0 <= phi < span`` the
release is zero.  Hr3 and Hr4 share one form (Hr4 = Hr3 with phi_1 = span/4); its falling ramp is
the cosine form of docs/model.md, section 2, continuous for every lambda.
"""

import math

from numba import njit

from app.engine.jit_cache import discard_once

HR1, HR2, HR3, HR4 = 1, 2, 3, 4


@njit(cache=True, error_model="numpy", inline="always")
def race_release(phi, span, depth, shape, phi1, phi2):
    """Released deformation in m of a ball ``phi`` rad past the leading edge of a race defect."""
    if phi < 0.0 or phi >= span:
        return 0.0
    if shape == HR1:
        return depth
    if shape == HR2:
        return depth * math.sin(math.pi * phi / span)
    if phi < phi1:
        return depth * math.sin(0.5 * math.pi * phi / phi1)
    if phi < phi2:
        return depth
    return depth * math.cos(0.5 * math.pi * (phi - phi2) / phi1)


discard_once(race_release)  # the first kernel module imported: stale kernels go before any is called
