"""The sweep request (``POST /v1/sweeps``, ``bench sweep``) and its expansion into member scenarios."""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictInt, StringConstraints, ValidationError, model_validator

from app.scenario.errors import field_path
from app.scenario.limits import ScenarioLimits, check_limits
from app.scenario.models import Scenario
from app.sweeps import design
from app.webhooks import CallbackUrl

Value = Union[float, str, bool]  # what a parameter may take: a number, a designation, a shape


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class Range(_Model):
    start: float = Field(description="first value (the lower bound for latin_hypercube and random)")
    stop: float = Field(description="last value (the upper bound)")
    num: StrictInt | None = Field(None, ge=2, le=10_000, description="points of a factorial design, start and stop included")
    scale: Literal["linear", "log"] = Field("linear", description="log: geometric spacing / log-uniform draws")

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if not self.stop > self.start:
            raise ValueError(f"stop ({self.stop:g}) must be greater than start ({self.start:g})")
        if self.scale == "log" and self.start <= 0:
            raise ValueError("a log range must be positive")
        return self


class Parameter(_Model):
    path: str = Field(description="field of the scenario, e.g. defects[0].width, operation.speed_hz")
    values: list[Value] | None = Field(None, min_length=1, max_length=10_000, description="the values to take")
    range: Range | None = Field(None, description="or a numeric range")

    @model_validator(mode="after")
    def _one_source(self) -> Parameter:
        design.parse_path(self.path)  # raises ValueError naming the path
        if (self.values is None) == (self.range is None):
            raise ValueError("give either values or range")
        return self

    def axis(self) -> Range:
        """The range of a parameter given by one (validated: present whenever values is not)."""
        assert self.range is not None
        return self.range

    def factorial_points(self) -> int:
        """How many values the parameter takes in a factorial design (validated: a range has num)."""
        if self.values is not None:
            return len(self.values)
        num = self.axis().num
        assert num is not None
        return num


class Design(_Model):
    type: Literal["factorial", "latin_hypercube", "random"] = "factorial"
    samples: StrictInt | None = Field(None, ge=1, le=100_000, description="members of a latin_hypercube or random design")
    seed: StrictInt = Field(0, ge=0, lt=2**63, description="seed of the design and of the members' simulation seeds")

    @model_validator(mode="after")
    def _samples(self) -> Design:
        if self.type != "factorial" and self.samples is None:
            raise ValueError(f"a {self.type} design needs samples")
        if self.type == "factorial" and self.samples is not None:
            raise ValueError("a factorial design takes every combination: samples does not apply")
        return self

    def sample_count(self) -> int:
        """Members of a latin_hypercube or random design (validated: given for those)."""
        assert self.samples is not None
        return self.samples


class SweepRequest(_Model):
    name: str = Field("", max_length=200)
    base: dict = Field(default_factory=dict, description="the scenario every member starts from")
    parameters: list[Parameter] = Field(min_length=1, max_length=20)
    design: Design = Field(default_factory=Design)
    repetitions: StrictInt = Field(1, ge=1, le=1000, description="runs of each member, each with its own seed")
    report: StrictBool = Field(False, description="render the PDF report and figures of every member")
    analysis: StrictBool = Field(True, description="analyse every member (diagnosis, metrics, the sweep report's "
                                                   "accuracy table); false for a dataset: the members' signals "
                                                   "only, in about half the time")
    callback_url: CallbackUrl | None = None
    priority: StrictInt = Field(0, ge=-100, le=100)
    tags: list[Annotated[str, StringConstraints(min_length=1, max_length=100)]] = Field(default_factory=list,
                                                                                         max_length=20)

    @model_validator(mode="after")
    def _factorial_ranges(self) -> SweepRequest:
        for i, p in enumerate(self.parameters):
            if self.design.type == "factorial" and p.range is not None and p.range.num is None:
                raise ValueError(f"parameters[{i}] ({p.path}): a factorial design needs range.num")
        paths = [p.path for p in self.parameters]
        if len(set(paths)) != len(paths):
            raise ValueError("each path may appear once")
        if self.report and not self.analysis:
            raise ValueError("report: a member's report shows its analysis; it needs analysis true")
        return self


@dataclass(frozen=True)
class Member:
    index: int  # position in the design, 0-based
    repetition: int
    values: dict  # path -> value
    scenario: Scenario


class SweepInvalid(ValueError):
    """A member scenario is invalid; ``errors`` name the member and the field."""

    def __init__(self, errors: list[dict]):
        super().__init__("; ".join(f"{e['field']}: {e['message']}" for e in errors))
        self.errors = errors


def design_size(request: SweepRequest) -> int:
    """Points of the design (before repetitions), from the axes' lengths: nothing is expanded."""
    if request.design.type != "factorial":
        return request.design.sample_count()
    return math.prod(p.factorial_points() for p in request.parameters)


def check_size(request: SweepRequest, max_members: int) -> int:
    """The members of the sweep (points x repetitions), counted from its axes before anything is
    expanded; raises :class:`SweepInvalid` above ``max_members``."""
    points = design_size(request)
    total = points * request.repetitions
    if total > max_members:
        raise SweepInvalid([{"field": "parameters", "message": f"the sweep has {total} members "
                             f"({points} x {request.repetitions} repetitions); the limit is {max_members}"}])
    return total


def design_values(request: SweepRequest) -> list[dict]:
    """The design: one {path: value} per member, before repetitions."""
    params = request.parameters
    if request.design.type == "factorial":
        axes = []
        for p in params:
            if p.values is not None:
                axes.append(list(p.values))
            else:
                r = p.axis()
                points = design.factorial_points(r.start, r.stop, p.factorial_points(), r.scale == "log")
                axes.append([float(v) for v in points])
        return [dict(zip([p.path for p in params], combo)) for combo in itertools.product(*axes)]
    samples = request.design.sample_count()
    u = design.unit_design(request.design.type, len(params), samples, request.design.seed)
    members: list[dict] = [{} for _ in range(samples)]
    for j, p in enumerate(params):
        if p.values is not None:
            # Stratum k of n picks entry floor(u * len(values)): each entry equally often (within one).
            picks = np.minimum((u[:, j] * len(p.values)).astype(int), len(p.values) - 1)
            column = [p.values[k] for k in picks]
        else:
            r = p.axis()
            column = [float(v) for v in design.from_unit(u[:, j], r.start, r.stop, r.scale == "log")]
        for member, value in zip(members, column):
            member[p.path] = value
    return members


def expand(request: SweepRequest, max_members: int, limits: ScenarioLimits = ScenarioLimits()) -> list[Member]:
    """Every member scenario, validated and within ``limits``; raises :class:`SweepInvalid` naming
    each bad combination (and nothing is queued), or when the sweep is too large."""
    return list(members_of(request, max_members, limits))


def members_of(request: SweepRequest, max_members: int, limits: ScenarioLimits = ScenarioLimits()) -> Iterator[Member]:
    """:func:`expand` one member at a time (SweepInvalid once the bad ones have been seen): a large
    sweep is validated without holding every member's scenario at once."""
    check_size(request, max_members)
    try:  # the base is a scenario of its own: the report and the dataset read it
        Scenario.model_validate(request.base)
    except ValidationError as exc:
        raise SweepInvalid([{"field": f"base.{field_path(tuple(e['loc']))}", "message": e["msg"]}
                            for e in exc.errors()]) from None
    values = design_values(request)
    errors: list[dict] = []
    for index, point in enumerate(values):
        for repetition in range(request.repetitions):
            document = copy.deepcopy(request.base)
            try:
                for path, value in point.items():
                    # A range's 12.0 is the integer 12 where the field wants one (the scenario is
                    # strict: n_balls 12.5 is refused, 12.0 accepted as 12).
                    whole = isinstance(value, float) and value.is_integer()
                    design.set_path(document, path, int(value) if whole else value)
                simulation = document.setdefault("simulation", {})
                if not isinstance(simulation, dict):
                    raise ValueError("simulation: an object is needed")
                simulation["seed"] = design.member_seed(request.design.seed, index, repetition)
                scenario = check_limits(Scenario.model_validate(document), limits)
            except ValueError as exc:  # a path the base cannot take, or the scenario's own checks
                combination = ", ".join(f"{k}={v!r}" for k, v in point.items())
                if isinstance(exc, ValidationError):
                    for e in exc.errors():
                        errors.append({"field": f"members[{index}]", "message": f"({combination}) "
                                       f"{field_path(tuple(e['loc']))}: {e['msg']}"})
                else:
                    errors.append({"field": f"members[{index}]", "message": f"({combination}) {exc}"})
                break
            if not errors:
                yield Member(index, repetition, point, scenario)
        if len(errors) >= 20:
            break
    if errors:
        raise SweepInvalid(errors)
