"""The units a measured signal may be given in (the CLI's ``--unit``, the API's ``unit``): the
report and the JSON state it.  This module imports nothing, so that the CLI's parser and the
API's parameters can list the choices without loading the analysis."""

from typing import Literal, get_args

Unit = Literal["g", "m/s^2", "mm/s", "V"]
UNITS: tuple[str, ...] = get_args(Unit)
DEFAULT_UNIT: Unit = "m/s^2"
_SPELLINGS = {"g": "g", "m/s^2": "m/s^2", "m/s2": "m/s^2", "m/s²": "m/s^2", "mm/s": "mm/s", "v": "V"}


def normalise_unit(text: str) -> str:
    """The unit as the report writes it (``m/s2`` and ``m/s²`` are ``m/s^2``); ValueError for
    another unit."""
    try:
        return _SPELLINGS[text.strip().lower()]
    except (KeyError, AttributeError):
        raise ValueError(f"unit {text!r}: one of {', '.join(UNITS)} (m/s2 for m/s^2)") from None


def spelled_unit(value):
    """A model's ``mode="before"`` validator of a unit field: the unit as the report writes it,
    or the value unchanged for the field's ``Literal`` to refuse with the choices."""
    try:
        return normalise_unit(value) if isinstance(value, str) else value
    except ValueError:
        return value

