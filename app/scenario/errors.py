"""Validation errors in the words a user reads: which field (as ``defects[0].width``) and why."""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError
from pydantic_core import InitErrorDetails, PydanticCustomError

# Pydantic puts the tag of a discriminated union into the location (defects.0.outer.width);
# the user wrote no such key, so it is dropped.
_UNION_TAGS = {"outer", "inner", "ball"}


@dataclass(frozen=True)
class FieldError:
    field: str
    message: str


def field_path(loc: tuple) -> str:
    parts: list[str] = []
    for i, item in enumerate(loc):
        if isinstance(item, int):
            parts.append(f"[{item}]")
        elif item in _UNION_TAGS and i > 0 and isinstance(loc[i - 1], int) and i + 1 < len(loc):
            continue
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts) or "scenario"


def error_location(error: Mapping[str, Any]) -> tuple:
    """Where a pydantic error is, as deep as it goes: a discriminated union's bad or missing tag
    is the tag field itself (defects[0].location), not the whole entry."""
    loc = tuple(error["loc"])
    if error["type"] in ("union_tag_invalid", "union_tag_not_found"):
        tag = str(error.get("ctx", {}).get("discriminator", "")).strip("'")
        if tag:
            loc += (tag,)
    return loc


def field_errors(error: ValidationError) -> list[FieldError]:
    return [FieldError(field_path(error_location(e)), error_message(e)) for e in error.errors()]


def error_message(error: Mapping[str, Any]) -> str:
    """Pydantic's message, with the field meant where a name is a near miss of one (duraton)."""
    if error["type"] == "extra_forbidden" and error["loc"] and isinstance(error["loc"][-1], str):
        import difflib

        close = difflib.get_close_matches(error["loc"][-1], KNOWN_FIELDS, n=1, cutoff=0.75)
        if close:
            return f"{error['msg']}: did you mean {close[0]!r}?"
    if error["type"] == "string_pattern_mismatch":  # a choice, not a regular expression to read
        import re

        choice = re.fullmatch(r"\^\(([\w .|-]+)\)\$", str(error.get("ctx", {}).get("pattern", "")))
        if choice:
            return f"one of {', '.join(choice[1].split('|'))}, not {error['input']!r}"
    return error["msg"]


# Every field name of the scenario's models, what a near miss is matched to: each module of models
# registers its own (register_fields), so that this module imports none of them.
KNOWN_FIELDS: set[str] = set()


def register_fields(namespace: Mapping[str, Any]) -> None:
    """Add the field names of the pydantic models in ``namespace`` (a module's ``vars()``)."""
    from pydantic import BaseModel

    for value in list(namespace.values()):
        if isinstance(value, type) and issubclass(value, BaseModel) and value is not BaseModel:
            KNOWN_FIELDS.update(value.model_fields)


def one_line(error: ValidationError) -> str:
    """All errors on one line: ``field: reason; field: reason``."""
    return "; ".join(f"{e.field}: {e.message}" for e in field_errors(error))


def invalid(model: str, errors: list[tuple[tuple, Any, str]]) -> ValidationError:
    """A ValidationError whose entries point at fields: ``(location, input, message)``."""
    details = [
        InitErrorDetails(type=PydanticCustomError("value_error", message), loc=loc, input=value)
        for loc, value, message in errors
    ]
    return ValidationError.from_exception_data(model, details)
