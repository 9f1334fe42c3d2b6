"""Throwaway databases for the storage, queue and service tests: a SQLite file, and a PostgreSQL
database on the server at 127.0.0.1:5432 where one is reachable (skipped with the reason otherwise),
plus a private PostgreSQL server of our own for the tests that stop and restart it."""

import os
import shutil
import subprocess
import tempfile
import time
import uuid
from contextlib import contextmanager
from pathlib import Path

import pytest

POSTGRES_ADMIN = os.environ.get("BENCH_TEST_POSTGRES", "postgresql://postgres@127.0.0.1:5432/postgres")
DATABASES = ["sqlite", "postgresql"]


def _admin_connection(admin_url: str = POSTGRES_ADMIN):
    import psycopg

    return psycopg.connect(admin_url, autocommit=True, connect_timeout=3)


@contextmanager
def throwaway_database(kind: str, folder: Path, admin_url: str = POSTGRES_ADMIN):
    """The URL of a new, empty database of ``kind``; a PostgreSQL one is dropped afterwards."""
    if kind == "sqlite":
        yield f"sqlite:///{folder / 'bench.db'}"
        return
    try:
        admin = _admin_connection(admin_url)
    except Exception as exc:  # no server here: say so
        pytest.skip(f"PostgreSQL not reachable at {admin_url}: {exc}")
    name = f"bench_test_{uuid.uuid4().hex[:12]}"
    with admin:
        admin.execute(f'CREATE DATABASE "{name}"')
    base = admin_url.rsplit("/", 1)[0].replace("postgresql://", "postgresql+psycopg://")
    try:
        yield f"{base}/{name}"
    finally:
        # A new connection: the test may have restarted the server meanwhile.
        with _admin_connection(admin_url) as admin:
            admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def _postgres_bin() -> Path | None:
    found = shutil.which("initdb")
    if found:
        return Path(found).parent
    versions = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"))
    return versions[-1].parent if versions else None


class PrivatePostgres:
    """A PostgreSQL server of the tests' own (initdb in a temporary folder, a free port), which a
    test may stop and start again without disturbing the machine's shared server."""

    def __init__(self, port: int):
        self.bin = _postgres_bin()
        self.port = port
        self.folder = Path(tempfile.mkdtemp(prefix="bench-pg-"))
        self.data = self.folder / "data"
        # The server refuses to run as root: as root, run it as the postgres user.
        self.run_as = ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []
        if self.run_as:
            shutil.chown(self.folder, "postgres")
        self._run("initdb", "-D", str(self.data), "-A", "trust", "-U", "postgres", "--no-sync")
        self.admin_url = f"postgresql://postgres@127.0.0.1:{port}/postgres"

    def _run(self, tool: str, *args: str) -> None:
        subprocess.run([*self.run_as, str(self.bin / tool), *args], check=True, capture_output=True, timeout=120)

    def start(self) -> None:
        self._run("pg_ctl", "-D", str(self.data), "-l", str(self.folder / "server.log"), "-w", "start", "-o",
                  f"-p {self.port} -k {self.folder} -c listen_addresses=127.0.0.1 -c fsync=off")

    def stop(self, mode: str = "fast") -> None:
        self._run("pg_ctl", "-D", str(self.data), "-m", mode, "-w", "stop")

    def remove(self) -> None:
        try:
            self.stop("immediate")
        except subprocess.CalledProcessError:
            pass  # not running
        shutil.rmtree(self.folder, ignore_errors=True)


@contextmanager
def private_postgres(port: int):
    """A started :class:`PrivatePostgres`; skipped with the reason where none can be made here."""
    if _postgres_bin() is None:
        pytest.skip("no PostgreSQL server binaries (initdb) on this machine")
    if os.geteuid() == 0 and shutil.which("runuser") is None:
        pytest.skip("running as root without runuser: cannot start a PostgreSQL server")
    try:
        server = PrivatePostgres(port)
        server.start()
    except (subprocess.CalledProcessError, KeyError, LookupError) as exc:
        pytest.skip(f"cannot start a private PostgreSQL server: {exc}")
    try:
        for _ in range(50):
            try:
                _admin_connection(server.admin_url).close()
                break
            except Exception:
                time.sleep(0.1)
        yield server
    finally:
        server.remove()
