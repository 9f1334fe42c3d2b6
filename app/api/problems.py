"""RFC 9457 problem details (application/problem+json) for every error the API returns."""

from __future__ import annotations

import logging

from fastapi import Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field, ValidationError
from sqlalchemy.exc import DataError, InterfaceError, OperationalError
from starlette.exceptions import HTTPException
from starlette.requests import ClientDisconnect

from app.scenario.errors import error_location, error_message, field_path

log = logging.getLogger("bench.api")
MEDIA_TYPE = "application/problem+json"
TITLES = {400: "Bad request", 401: "Unauthorized", 403: "Forbidden", 404: "Not found", 405: "Method not allowed",
          406: "Not acceptable", 408: "Request timeout", 409: "Conflict", 410: "Gone", 413: "Payload too large",
          415: "Unsupported media type", 422: "Unprocessable content", 429: "Too many requests",
          500: "Internal server error", 503: "Service unavailable"}


class FieldError(BaseModel):
    field: str = Field(description="the offending field, as the request wrote it: scenario.defects[0].width")
    message: str


class ProblemDocument(BaseModel):
    """The body of every error answer (RFC 9457)."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str = Field(description="what is wrong, in one line")
    instance: str = Field(description="the request path")
    errors: list[FieldError] | None = Field(None, description="one entry per invalid field (400, 422)")


CLIENT_CLOSED_REQUEST = 499  # what the request log says of a request whose client hung up before it was read


def documented(*statuses: int) -> dict:
    """The ``responses=`` of a route that may answer with these error statuses."""
    return {status: {"description": TITLES[status]} for status in statuses}


class Problem(Exception):
    """Raise to answer with a problem document."""

    def __init__(self, status: int, detail: str, errors: list[dict] | None = None, headers: dict | None = None):
        super().__init__(detail)
        self.status, self.detail, self.errors, self.headers = status, detail, errors, headers

    @classmethod
    def field(cls, field: str, message: str, status: int = 422, detail: str | None = None) -> Problem:
        """A problem with one field: ``detail`` (by default "field: message") and the one entry of
        ``errors`` that names it."""
        return cls(status, detail or f"{field}: {message}", [{"field": field, "message": message}])


def problem_response(status: int, detail: str, instance: str, errors: list[dict] | None = None,
                     headers: dict | None = None) -> JSONResponse:
    body = {"type": "about:blank", "title": TITLES.get(status, "Error"), "status": status, "detail": detail,
            "instance": instance}
    if errors:
        body["errors"] = errors
    return JSONResponse(body, status_code=status, media_type=MEDIA_TYPE, headers=headers)


def validation_errors(exc: ValidationError, prefix: tuple = ()) -> list[dict]:
    return [{"field": field_path(prefix + error_location(e)), "message": error_message(e)} for e in exc.errors()]


def validated(model, data, prefix: tuple = ()):
    """``model.model_validate(data)``, or a 422 problem naming each invalid field."""
    return checked(model.model_validate, data, prefix=prefix)


def checked(check, *args, prefix: tuple = ()):
    """``check(*args)``, or a 422 problem naming each field of the ValidationError it raised."""
    try:
        return check(*args)
    except ValidationError as exc:
        errors = validation_errors(exc, prefix)
        raise Problem(422, "; ".join(f"{e['field']}: {e['message']}" for e in errors), errors) from None


def _allowed_methods(app, request: Request) -> list[str]:
    from starlette.routing import Match

    methods = set()
    for route in app.router.routes:
        if getattr(route, "methods", None) and route.matches(request.scope)[0] != Match.NONE:
            methods |= route.methods
    return sorted(methods)


def install(app) -> None:
    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem):
        return problem_response(exc.status, exc.detail, request.url.path, exc.errors, exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _request_validation(request: Request, exc: RequestValidationError):
        errors = []
        for e in exc.errors():
            loc = tuple(x for x in e["loc"] if x not in ("body", "query"))  # the field as the user wrote it
            errors.append({"field": field_path(loc) if loc else "body", "message": error_message(e)})
        detail = "; ".join(f"{e['field']}: {e['message']}" for e in errors)
        return problem_response(422, detail, request.url.path, errors)

    @app.exception_handler(HTTPException)
    async def _http(request: Request, exc: HTTPException):
        headers = dict(exc.headers) if exc.headers else None
        if exc.status_code == 405:
            # Starlette names the methods of the first route on the path only; name them all.
            headers = {**(headers or {}), "Allow": ", ".join(_allowed_methods(app, request))}
        return problem_response(exc.status_code, str(exc.detail), request.url.path, headers=headers)

    @app.exception_handler(OperationalError)
    @app.exception_handler(InterfaceError)
    async def _database_unavailable(request: Request, exc: Exception):
        # A restarting or unreachable database: nothing was changed, and a retry will do.
        return problem_response(503, "the result database is unavailable; retry shortly", request.url.path,
                                headers={"Retry-After": "2"})

    @app.exception_handler(DataError)
    async def _unstorable(request: Request, exc: Exception):
        # A value the database refuses (a NUL character in a query parameter on PostgreSQL): the
        # request's fault, and nothing was changed.
        return problem_response(400, "a parameter holds a value the database cannot take (a NUL character?)",
                                request.url.path)

    @app.exception_handler(ClientDisconnect)
    async def _client_gone(request: Request, exc: ClientDisconnect):
        # The client hung up (or its connection was cut at a deadline, api/connections.py) before
        # its request was read: nobody is left to answer, and it is no error of the server's.  One
        # line, not a traceback; the request line says 499 (nginx's "client closed request").
        log.info("client disconnected before its request was read: %s %s", request.method, request.url.path,
                 extra={"client": request.client.host if request.client else None})
        return Response(status_code=CLIENT_CLOSED_REQUEST)

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception):
        return problem_response(500, "internal error", request.url.path)
