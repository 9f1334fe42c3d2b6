"""Fixtures shared by the test modules."""

import pytest
from fastapi.testclient import TestClient

from tests.databases import DATABASES, throwaway_database


@pytest.fixture(params=DATABASES)
def database_url(request, tmp_path):
    """A new, empty database: a SQLite file, then the PostgreSQL server where one is reachable."""
    with throwaway_database(request.param, tmp_path) as url:
        yield url


@pytest.fixture
def factory(database_url):
    """A session factory over ``database_url``, migrated to the newest schema."""
    from app.store.db import make_engine, session_factory
    from app.store.migrate import upgrade

    upgrade(database_url)
    engine = make_engine(database_url)
    yield session_factory(engine)
    engine.dispose()


@pytest.fixture
def api(tmp_path):
    """The API in this process (FastAPI's TestClient) over a new SQLite file, without auth and
    without workers: for the request handling that needs no real server.  What needs real
    processes (workers, restarts, uvicorn) runs against ``tests.service.start_server``."""
    from app.api.main import create_app

    with TestClient(create_app(f"sqlite:///{tmp_path / 'api.db'}", auth=False)) as client:
        yield client
