"""Characteristic defect frequencies of a rolling-element bearing (paper eq. 38-42)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class FaultFrequencies:
    """Characteristic frequencies in Hz at one shaft speed.

    Attributes
    ----------
    shaft : shaft rotation frequency f
    bpfo, bpfi : ball pass frequency of the outer and the inner race
    bsf : ball spin frequency (one revolution of a ball about its own axis)
    ftf : fundamental train (cage) frequency
    edf : element defect frequency, 2 x BSF (a ball spall strikes both races once per revolution)
    """

    shaft: float
    bpfo: float
    bpfi: float
    bsf: float
    ftf: float
    edf: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    def orders(self) -> "FaultFrequencies":
        """The same frequencies divided by the shaft frequency (orders of shaft speed)."""
        return FaultFrequencies(*(value / self.shaft for value in asdict(self).values()))


def fault_frequencies(
    n_balls: int,
    ball_diameter: float,
    pitch_diameter: float,
    shaft_hz: float,
    contact_angle_deg: float = 0.0,
) -> FaultFrequencies:
    """Characteristic frequencies of a bearing with a stationary outer race.

    Parameters
    ----------
    n_balls : number of rolling elements n_b
    ball_diameter, pitch_diameter : D_b and D_p, m (any common unit works)
    shaft_hz : shaft rotation frequency f, Hz
    contact_angle_deg : contact angle alpha, degrees

    Returns
    -------
    FaultFrequencies
        BPFO = n_b f/2 (1 - r), BPFI = n_b f/2 (1 + r), BSF = f D_p/(2 D_b) (1 - r^2),
        FTF = f/2 (1 - r), EDF = 2 BSF, with r = D_b/D_p cos(alpha).
    """
    if n_balls < 1 or ball_diameter <= 0 or pitch_diameter <= ball_diameter:
        raise ValueError("need n_balls >= 1 and 0 < ball_diameter < pitch_diameter")
    r = diameter_ratio(ball_diameter, pitch_diameter, contact_angle_deg)
    ftf = shaft_hz / 2 * (1 - r)
    bsf = shaft_hz * pitch_diameter / (2 * ball_diameter) * (1 - r * r)
    return FaultFrequencies(
        shaft=shaft_hz,
        bpfo=n_balls * ftf,
        bpfi=n_balls * shaft_hz / 2 * (1 + r),
        bsf=bsf,
        ftf=ftf,
        edf=2 * bsf,
    )


@dataclass(frozen=True)
class BearingGeometry:
    """The kinematic geometry of a ball bearing: what its characteristic frequencies depend on.

    Attributes
    ----------
    n_balls : int
        Number of rolling elements n_b.
    ball_diameter, pitch_diameter : float
        D_b and D_p, m.
    contact_angle_deg : float
        Contact angle alpha, degrees.

    Examples
    --------
    >>> paper = BearingGeometry(n_balls=9, ball_diameter=0.00794, pitch_diameter=0.03932)
    >>> f = paper.frequencies(shaft_hz=10.0)
    >>> round(f.bpfo, 3), round(f.bpfi, 3), round(f.ftf, 3)
    (35.913, 54.087, 3.99)
    """

    n_balls: int
    ball_diameter: float
    pitch_diameter: float
    contact_angle_deg: float = 0.0

    def frequencies(self, shaft_hz: float) -> FaultFrequencies:
        """:func:`fault_frequencies` of this bearing at ``shaft_hz`` (Hz)."""
        return fault_frequencies(self.n_balls, self.ball_diameter, self.pitch_diameter, shaft_hz,
                                 self.contact_angle_deg)

    @classmethod
    def of(cls, values: Mapping[str, Any]) -> BearingGeometry:
        """The geometry in a mapping with the four keys: a scenario's ``bearing`` (a catalog entry
        gives its own as ``.geometry``)."""
        return cls(int(values["n_balls"]), float(values["ball_diameter"]), float(values["pitch_diameter"]),
                   float(values.get("contact_angle_deg") or 0.0))


def diameter_ratio(ball_diameter: float, pitch_diameter: float, contact_angle_deg: float = 0.0) -> float:
    """r = D_b / D_p cos(alpha), the ratio every characteristic frequency is a function of."""
    return ball_diameter / pitch_diameter * math.cos(math.radians(contact_angle_deg))


def cage_ratio(ball_diameter: float, pitch_diameter: float, contact_angle_deg: float = 0.0) -> float:
    """omega_cage / omega_shaft = (1 - D_b/D_p cos alpha) / 2 (eq. 5)."""
    return (1 - diameter_ratio(ball_diameter, pitch_diameter, contact_angle_deg)) / 2


def spin_ratio(ball_diameter: float, pitch_diameter: float, contact_angle_deg: float = 0.0) -> float:
    """omega_ball / omega_shaft = D_p/(2 D_b) (1 - (D_b/D_p cos alpha)^2) (eq. 16)."""
    r = diameter_ratio(ball_diameter, pitch_diameter, contact_angle_deg)
    return pitch_diameter / (2 * ball_diameter) * (1 - r * r)
