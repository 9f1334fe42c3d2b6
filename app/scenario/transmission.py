"""The measurement chain of a twin: from the bearing housing to the accelerometer of a real rig.

The paper's five bodies give the bearing's contact dynamics and the housing's acceleration
(``acc_sensor``).  A real rig's accelerometer sees that acceleration through the structure
between them (its modes), and sees more besides: the shaft's own harmonics (unbalance,
misalignment) and the sensor's and the machine's background noise.  This section says what the
twin's ``acc_sensor`` is made of; ``bench calibrate`` fits it to recordings (docs/model.md,
"The twin's measurement chain").  Without it, ``acc_sensor`` is the model's housing
acceleration, as before.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from app.scenario.errors import register_fields

MAX_MODES = 8
MAX_HARMONICS = 50
MAX_NOISE_POINTS = 512


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)


class PathMode(_Model):
    """One structural mode between the housing and the sensor, a band-pass resonance:
    H(s) = gain 2 zeta w s / (s^2 + 2 zeta w s + w^2), w = 2 pi frequency_hz."""

    frequency_hz: float = Field(ge=50, le=100_000, description="natural frequency, Hz")
    damping_ratio: float = Field(ge=0.002, le=0.7, description="damping ratio zeta, dimensionless")
    gain: float = Field(ge=-1000, le=1000, description="gain at the natural frequency, dimensionless "
                        "(sensor acceleration per housing acceleration); its sign is the mode shape's at the "
                        "sensor against the bearing's")


class Harmonic(_Model):
    """A shaft-synchronous line at ``order`` times the shaft speed."""

    order: int = Field(ge=1, le=200, description="multiple of the shaft speed")
    amplitude: float = Field(ge=0, le=1e4, description="amplitude (peak), m/s^2")
    phase_deg: float | None = Field(None, description="phase at t = 0, degrees (null: drawn from the seed)")


class NoiseSpectrum(_Model):
    """Background noise as a one-sided PSD, interpolated log-log between the points and held
    flat beyond them: Gaussian, and drawn from the scenario's seed."""

    frequency_hz: list[float] = Field(min_length=2, max_length=MAX_NOISE_POINTS,
                                      description="increasing frequencies, Hz (> 0)")
    psd: list[float] = Field(min_length=2, max_length=MAX_NOISE_POINTS,
                             description="power spectral density at each frequency, (m/s^2)^2/Hz (> 0)")

    @model_validator(mode="after")
    def _check_table(self) -> NoiseSpectrum:
        from app.scenario.errors import invalid

        errors: list[tuple[tuple, Any, str]] = []
        if len(self.psd) != len(self.frequency_hz):
            errors.append((("psd",), len(self.psd), f"psd has {len(self.psd)} values for "
                           f"{len(self.frequency_hz)} frequencies: give one per frequency"))
        if any(f <= 0 for f in self.frequency_hz) or any(b <= a for a, b in zip(self.frequency_hz,
                                                                               self.frequency_hz[1:])):
            errors.append((("frequency_hz",), None, "frequencies must be positive and increasing"))
        if any(p <= 0 or p > 1e6 for p in self.psd):
            errors.append((("psd",), None, "every psd value must be in (0, 1e6] (m/s^2)^2/Hz"))
        if errors:
            raise invalid("NoiseSpectrum", errors)
        return self


class Transmission(_Model):
    """What the twin's accelerometer (``acc_sensor``) measures: the housing acceleration through
    ``direct`` plus the path modes, the shaft harmonics, and the background noise."""

    direct: float = Field(1.0, ge=0, le=1000, description="flat part of the path, dimensionless "
                          "(1 with no modes: the housing acceleration itself)")
    modes: list[PathMode] = Field(default_factory=list, max_length=MAX_MODES, description="path modes, summed")
    harmonics: list[Harmonic] = Field(default_factory=list, max_length=MAX_HARMONICS,
                                      description="shaft-synchronous lines, at the commanded shaft speed")
    noise: NoiseSpectrum | None = Field(None, description="background noise (null: none)")


register_fields(vars())  # the names a misspelt field is matched to (errors.error_message)
