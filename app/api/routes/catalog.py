"""/v1/bearings and /healthz."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import text

from app.api.deps import FactoryDep
from app.api.problems import Problem, documented
from app.engine.frequencies import fault_frequencies
from app.scenario.catalog import BEARING_CATALOG, lookup_bearing

router = APIRouter()


def _bearing(entry) -> dict:
    orders = fault_frequencies(entry.n_balls, entry.ball_diameter, entry.pitch_diameter, 1.0,
                               entry.contact_angle_deg)
    return {"designation": entry.designation, "description": entry.description, "n_balls": entry.n_balls,
            "ball_diameter": entry.ball_diameter, "pitch_diameter": entry.pitch_diameter,
            "contact_angle_deg": entry.contact_angle_deg, "orders": orders.as_dict()}


@router.get("/v1/bearings", tags=["catalog"], summary="The bearing catalog with fault-frequency orders")
def list_bearings() -> list[dict]:
    return [_bearing(entry) for entry in BEARING_CATALOG.values()]


@router.get("/v1/bearings/{designation}", tags=["catalog"], summary="One catalog bearing",
            responses=documented(404))
def get_bearing(designation: str) -> dict:
    try:
        return _bearing(lookup_bearing(designation))
    except KeyError as exc:
        raise Problem(404, exc.args[0]) from None


@router.get("/healthz", tags=["health"], summary="Liveness and database reachability",
            responses=documented(503))
def health(factory: FactoryDep) -> dict:
    try:
        with factory() as session:
            session.execute(text("SELECT 1"))
    except Exception as exc:
        raise Problem(503, f"database unreachable: {exc.__class__.__name__}") from None
    return {"status": "ok", "database": "ok"}
