"""Sweep designs: which values each member of a sweep takes.  Pure functions, no database.

A parameter is a path into the scenario (``defects[0].width``) with either a list of ``values``
(numbers or strings: a bearing designation, a defect shape) or a numeric ``range``.  Designs:

- ``factorial``: every combination; a range contributes ``num`` points from start to stop,
  linear or logarithmic;
- ``latin_hypercube``: ``samples`` members; each parameter's range is cut into ``samples`` equal
  strata and every stratum is used exactly once (a value list: its entries as evenly as possible);
- ``random``: ``samples`` independent uniform draws (log-uniform on a log range).

The same seed gives the same design.  Each member is repeated ``repetitions`` times, every
repetition with its own simulation seed.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

_PATH = re.compile(r"[A-Za-z_]\w*(\[\d+\])*(\.[A-Za-z_]\w*(\[\d+\])*)*")
_STEP = re.compile(r"([A-Za-z_]\w*)|\[(\d+)\]")


def parse_path(path: str) -> list[str | int]:
    """``"defects[0].width"`` -> ``["defects", 0, "width"]``; raises ValueError on a malformed path."""
    if not _PATH.fullmatch(path):
        raise ValueError(f"{path!r} is not a field path: names and [index] joined by dots, e.g. defects[0].width")
    return [name if name else int(index) for name, index in _STEP.findall(path)]


def set_path(document: dict, path: str, value: Any) -> None:
    """Set ``value`` at ``path`` in a scenario dict, creating objects on the way; a list index must
    exist already (the base scenario says how many defects there are)."""
    steps = parse_path(path)
    node: Any = document
    for step, following in zip(steps[:-1], steps[1:]):
        if isinstance(step, int):
            if not isinstance(node, list) or step >= len(node):
                raise ValueError(f"{path!r}: the base scenario has no element [{step}] there")
            node = node[step]
        else:
            if not isinstance(node, dict):
                raise ValueError(f"{path!r}: {step!r} is not inside an object")
            if step not in node or node[step] is None:
                if isinstance(following, int):
                    raise ValueError(f"{path!r}: the base scenario has no list {step!r}")
                node[step] = {}
            node = node[step]
    last = steps[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ValueError(f"{path!r}: the base scenario has no element [{last}] there")
    elif not isinstance(node, dict):
        raise ValueError(f"{path!r}: {last!r} is not inside an object")
    node[last] = value


def factorial_points(start: float, stop: float, num: int, log: bool) -> np.ndarray:
    return np.geomspace(start, stop, num) if log else np.linspace(start, stop, num)


def unit_design(kind: str, n_parameters: int, samples: int, seed: int) -> np.ndarray:
    """(samples, n_parameters) points in [0, 1): a Latin hypercube or independent uniform draws."""
    rng = np.random.default_rng(seed)
    if kind == "random":
        return rng.random((samples, n_parameters))
    # Latin hypercube: stratum k of parameter j is [k, k+1) / samples, in a random order per parameter.
    strata = np.stack([rng.permutation(samples) for _ in range(n_parameters)], axis=1)
    return (strata + rng.random((samples, n_parameters))) / samples


def from_unit(u: np.ndarray, start: float, stop: float, log: bool) -> np.ndarray:
    """Map points of [0, 1) onto [start, stop] (log-uniformly on a log range)."""
    if log:
        return np.exp(np.log(start) + u * (np.log(stop) - np.log(start)))
    return start + u * (stop - start)


def member_seed(sweep_seed: int, member: int, repetition: int) -> int:
    """A simulation seed for each (member, repetition): distinct, and fixed by the sweep's seed."""
    return int(np.random.default_rng([sweep_seed, member, repetition]).integers(0, 2**62))
