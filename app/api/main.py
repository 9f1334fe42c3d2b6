"""The FastAPI application."""

from __future__ import annotations

import logging
import time
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request

from app import __version__
from app.api import problems
from app.api.routes import catalog, jobs, operations
from app.store.db import make_engine, session_factory
from app.store.migrate import upgrade

request_log = logging.getLogger("bench.api")


def create_app(database_url: str, auth: bool = True, migrate: bool = True) -> FastAPI:
    """The API over the database at ``database_url`` (migrated on start unless ``migrate`` is False).

    ``auth=False`` serves a single local user without API keys (``bench serve --no-auth``, loopback only).
    """

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if migrate:
            upgrade(database_url)
        engine = make_engine(database_url)
        app.state.factory = session_factory(engine)
        yield
        engine.dispose()

    app = FastAPI(title="Virtual bearing test bench", version=__version__, lifespan=lifespan,
                  description="Submit bench scenarios, follow their jobs, download signals, results and reports.")
    app.state.auth = auth

    @app.middleware("http")
    async def log_request(request: Request, call_next):
        started = time.perf_counter()
        response = await call_next(request)
        request_log.info("request", extra={"method": request.method, "path": request.url.path, "status": response.status_code,
                                "ms": round(1000 * (time.perf_counter() - started), 1)})
        return response

    problems.install(app)
    problems.install_openapi(app)
    app.include_router(jobs.router)
    app.include_router(catalog.router)
    app.include_router(operations.router)
    return app
