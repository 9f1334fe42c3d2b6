"""Defaults of the analysis that its callers (the CLI, the API's upload parameters) state too,
kept here so that they cannot drift apart; this module imports nothing."""

DEFAULT_NOISE_FLOOR = 0.01  # m/s^2 RMS, about 1 mg: an industrial accelerometer's noise
