"""What one server lets one scenario cost: a policy of the service, not a property of the scenario.

A scenario is valid or not by itself (:class:`app.scenario.models.Scenario` reads no setting);
a server then refuses, with the same kind of error naming the field, what is valid but more than
it accepts (``BENCH_MAX_SAMPLES_PER_CHANNEL``, ``BENCH_MAX_SIMULATED_SECONDS``,
``BENCH_MAX_DEFECTS``).  The CLI applies the same limits from the same settings.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from app.scenario.models import Scenario, invalid


@dataclass(frozen=True)
class ScenarioLimits:
    """Largest record (samples per channel), simulated time (s) and number of defects accepted."""

    max_samples_per_channel: int = 1_000_000
    max_simulated_seconds: float = 60.0
    max_defects: int = 64

    @classmethod
    def of(cls, settings) -> ScenarioLimits:
        """The limits of an :class:`app.core.config.Settings`."""
        return cls(settings.max_samples_per_channel, settings.max_simulated_seconds, settings.max_defects)


def check_limits(scenario: Scenario, limits: ScenarioLimits) -> Scenario:
    """``scenario`` if within ``limits``; else a pydantic ValidationError naming each field."""
    sim = scenario.simulation
    errors: list[tuple[tuple, Any, str]] = []
    samples = (sim.duration - sim.record_from) * sim.sample_rate
    if samples > limits.max_samples_per_channel:
        errors.append((("simulation", "duration"), sim.duration,
                       f"record of {samples:.0f} samples per channel exceeds this server's limit of "
                       f"{limits.max_samples_per_channel} (duration - record_from) x sample_rate"))
    if sim.duration > limits.max_simulated_seconds:
        errors.append((("simulation", "duration"), sim.duration,
                       f"duration {sim.duration:g} s exceeds this server's limit of {limits.max_simulated_seconds:g} s"))
    if len(scenario.defects) > limits.max_defects:
        errors.append((("defects",), len(scenario.defects),
                       f"{len(scenario.defects)} defects exceed this server's limit of {limits.max_defects}"))
    if errors:
        raise invalid("Scenario", errors)
    return scenario
