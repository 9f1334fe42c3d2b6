"""Arbitrary JSON into the scenario validator: a valid scenario or a ValidationError, nothing else."""

import json

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from app.scenario import Scenario, load_scenario
from app.scenario.errors import field_errors

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**12, 10**12) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=12,
)

BASE = Scenario().model_dump(mode="json")
BASE["defects"] = [{"location": "outer"}, {"location": "ball"}]
BASE["operation"]["speed_profile"] = [[0, 5], [1, 10]]


def paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from paths(value, prefix + (key,))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from paths(value, prefix + (i,))


ALL_PATHS = [p for p in paths(BASE) if p]


def replaced(path, value):
    data = json.loads(json.dumps(BASE))
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


def check(data):
    try:
        scenario = load_scenario(data)
    except ValidationError as exc:
        errors = field_errors(exc)
        assert errors and all(e.field and e.message for e in errors)
    else:
        assert isinstance(scenario, Scenario)
        Scenario.model_validate_json(scenario.canonical_json())  # what it accepts, it can reproduce


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(ALL_PATHS), json_values)
def test_any_value_in_any_field_is_accepted_or_rejected_cleanly(path, value):
    check(replaced(path, value))


@settings(max_examples=150, deadline=None)
@given(json_values)
def test_any_document_is_accepted_or_rejected_cleanly(value):
    if isinstance(value, dict):
        check(value)
    else:
        try:
            load_scenario({"bearing": value})
        except ValidationError:
            pass
