"""The deployment files, checked without a Docker engine (none runs on our machines): the compose
file parses and wires the services as documented, the commands and variables it uses are real, and
the image installs with the Makefile's own steps."""

import json
import re
import shlex
from pathlib import Path

import pytest
import yaml
from sqlalchemy.engine import make_url

from app.cli import build_parser
from app.core.config import Settings

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def interpolate(value, environment: dict[str, str]):
    """A compose file's values as ``docker compose`` interpolates them (the compose specification:
    ``${VAR}``, ``${VAR:-default}``, ``${VAR-default}``, ``${VAR:?error}``, ``${VAR?error}``,
    ``$$``); a required variable that is missing raises ValueError with its message."""
    if isinstance(value, dict):
        return {k: interpolate(v, environment) for k, v in value.items()}
    if isinstance(value, list):
        return [interpolate(v, environment) for v in value]
    if not isinstance(value, str):
        return value

    def one(match: re.Match) -> str:
        if match.group(0) == "$$":
            return "$"
        name, operator, argument = match.group("name"), match.group("op") or "", match.group("arg") or ""
        present = environment.get(name)
        unset = present is None or (operator.startswith(":") and present == "")
        if operator.endswith("?") and unset:
            raise ValueError(f"required variable {name} is missing a value: {argument}")
        return argument if operator.endswith("-") and unset else (present or "")

    return re.sub(r"\$\$|\$\{(?P<name>[A-Za-z_][A-Za-z0-9_]*)(?:(?P<op>:?[-?])(?P<arg>[^}]*))?\}", one, value)


def dockerfile_instructions() -> list[tuple[str, str]]:
    text = (ROOT / "Dockerfile").read_text().replace("\\\n", " ")
    return [(line.split(None, 1)[0].upper(), line.split(None, 1)[1]) for line in text.splitlines()
            if line.strip() and not line.lstrip().startswith("#")]


def test_compose_has_a_healthy_database_with_a_volume_an_api_and_scalable_workers(compose):
    services = compose["services"]
    assert set(services) == {"db", "api", "worker"}
    db = services["db"]
    assert db["image"].startswith("postgres:") and "pg_isready" in " ".join(db["healthcheck"]["test"])
    assert any(v.split(":")[0] in compose["volumes"] for v in db["volumes"])
    for name in ("api", "worker"):
        assert services[name]["depends_on"]["db"]["condition"] == "service_healthy"
    worker = services["worker"]
    # A service that scales may not pin a container name or a host port.
    assert "container_name" not in worker and "ports" not in worker
    assert services["api"]["ports"] == ["8000:8000"]


def test_compose_commands_are_real_cli_commands_and_variables_real_settings(compose):
    parser = build_parser()
    fields = {f"BENCH_{name.upper()}" for name in Settings.model_fields}
    for name in ("api", "worker"):
        service = compose["services"][name]
        command = service["command"]
        assert command[0] == "bench"
        args = parser.parse_args(command[1:])  # exits (fails the test) on an unknown option
        assert args.command == {"api": "serve", "worker": "worker"}[name]
        if name == "api":
            assert args.no_workers and args.host == "0.0.0.0"
        environment = interpolate(service["environment"], {"BENCH_DB_PASSWORD": "s3cret"})
        assert set(environment) <= fields, set(environment) - fields
        url = environment["BENCH_DATABASE_URL"]
        assert url == "postgresql+psycopg://bench:s3cret@db:5432/bench"
        for key, value in environment.items():
            Settings(**{key[len("BENCH_"):].lower(): str(value)})  # each value is valid for its setting
    db_env = compose["services"]["db"]["environment"]
    assert db_env["POSTGRES_USER"] == "bench" and db_env["POSTGRES_DB"] == "bench"


def test_compose_requires_the_database_password_and_knows_none_of_its_own(compose):
    """A default password would be everyone's who read the file: compose must refuse to start
    without one, and the API and the database must get the same one."""
    text = (ROOT / "docker-compose.yml").read_text()
    references = re.findall(r"\$\{(\w*PASSWORD\w*)(:?[-?])?", text)
    assert references and all(operator == ":?" for _, operator in references), references
    for name in ("db", "api", "worker"):
        with pytest.raises(ValueError, match="BENCH_DB_PASSWORD"):
            interpolate(compose["services"][name]["environment"], {})
        with pytest.raises(ValueError, match="BENCH_DB_PASSWORD"):
            interpolate(compose["services"][name]["environment"], {"BENCH_DB_PASSWORD": ""})
    given = {"BENCH_DB_PASSWORD": "9f1c2e"}
    password = interpolate(compose["services"]["db"]["environment"], given)["POSTGRES_PASSWORD"]
    for name in ("api", "worker"):
        url = make_url(interpolate(compose["services"][name]["environment"], given)["BENCH_DATABASE_URL"])
        assert url.password == password == "9f1c2e" and url.username == "bench"


def test_the_image_installs_with_the_makefile_and_ships_the_migrations():
    instructions = dockerfile_instructions()
    assert instructions[0] == ("FROM", "python:3.11-slim")
    runs = [arg for op, arg in instructions if op == "RUN"]
    assert any(shlex.split(run)[:2] == ["make", "install"] for run in runs)
    makefile = (ROOT / "Makefile").read_text()
    assert "$(PY) -m pip install --quiet -e '$(SPEC)'" in makefile and "EXTRAS ?= test" in makefile
    copied = " ".join(arg for op, arg in instructions if op == "COPY")
    for needed in ("pyproject.toml", "README.md", "Makefile", "alembic.ini", "migrations", "app"):
        assert needed in copied.split(), needed
    env = " ".join(arg for op, arg in instructions if op == "ENV")
    assert "PATH=/srv/bench/.venv/bin" in env and "NUMBA_CACHE_DIR=" in env
    assert ("USER", "bench") in instructions
    cmd = [arg for op, arg in instructions if op == "CMD"][-1]
    assert build_parser().parse_args(json.loads(cmd)[1:]).command == "serve"  # the JSON form of CMD
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert ".venv" in ignored and "migrations" not in ignored and "app" not in ignored
