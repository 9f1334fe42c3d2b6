"""What the documentation states about the code, checked against the code."""

import re
from pathlib import Path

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
        else:
            assert documented[name].strip("`") == default, name
