"""What the documentation states about the code, checked against the code."""

import doctest
import importlib
import json
import re
from pathlib import Path

import pytest

from app.core.config import Settings

README = Path(__file__).resolve().parent.parent / "README.md"


def test_the_readme_lists_every_setting_and_no_other():
    rows = re.findall(r"^\| `BENCH_([A-Z_]+)` \| ([^|]+) \|", README.read_text(), flags=re.MULTILINE)
    documented = {name.lower(): default.strip() for name, default in rows}
    assert sorted(documented) == sorted(Settings.model_fields)
    for name, field in Settings.model_fields.items():
        default = field.default
        if default is None:
            assert documented[name] in ("unset", "host name"), name
        elif isinstance(default, bool):
            assert documented[name] == f"`{str(default).lower()}`", name
        elif isinstance(default, (int, float)):
            assert float(documented[name].replace(" ", "")) == default, name
        elif isinstance(default, list):  # a JSON list, as the variable is given
            assert json.loads(documented[name].strip("`")) == default, name
        else:
            assert documented[name].strip("`") == default, name


@pytest.mark.parametrize("module", ["app.engine.frequencies", "app.engine.hydraulics", "app.analysis.analyze"])
def test_the_examples_in_the_docstrings_run(module):
    failed, tried = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert tried > 0 and failed == 0
