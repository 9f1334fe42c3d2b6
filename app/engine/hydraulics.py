"""Derived quantities of the electro-hydraulic loading cylinder (paper eq. 48-58)."""


def hydraulic_stiffness(bulk_modulus: float, piston_area: float, volume: float) -> float:
    """k_h = 4 beta_e A_p^2 / V_t, N/m: the stiffness of the oil column under the piston.

    Parameters
    ----------
    bulk_modulus : effective bulk modulus beta_e, Pa
    piston_area : piston area A_p, m^2
    volume : total compressed volume V_t, m^3

    Examples
    --------
    >>> round(hydraulic_stiffness(7e8, 15.26e-4, 0.1072) / 1e3, 1)  # the paper's cylinder, kN/m
    60.8
    """
    return 4 * bulk_modulus * piston_area ** 2 / volume
