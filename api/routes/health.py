"""Liveness, readiness and metrics."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TypeVar

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from api.deps import MetricsDep, ReadAccess, Services
from api.errors import problem_response
from api.routes import problems
from api.schemas import Health

__all__ = ["SERVE_RUN_ENV", "SERVE_RUN_HEADER", "router"]

SERVE_RUN_ENV = "PLANAR_SERVE_RUN"
"""Environment variable in which ``planar-robot serve`` hands its workers this run's id
(not a setting: set by ``serve`` for its own workers only)."""
SERVE_RUN_HEADER = "X-Planar-Serve-Run"
"""Header of a ``/readyz`` answer carrying :data:`SERVE_RUN_ENV` when it is set: how
``serve``'s ready banner knows that it is its own server answering on the port."""

router = APIRouter(tags=["health"])


@router.get("/healthz", operation_id="get_health", summary="The process answers (open).")
async def healthz() -> Health:
    """Always ``ok`` while the server answers; no token needed."""
    return Health(status="ok")


T = TypeVar("T")


def _opened(service: T | None) -> T:
    if service is None:
        raise RuntimeError("not open")
    return service


def _probe(check: Callable[[], object]) -> str:
    """``ok`` when ``check()`` returns, else what it raised."""
    try:
        check()
    except Exception as exc:
        return f"unavailable: {type(exc).__name__}"
    return "ok"


@router.get(
    "/readyz",
    operation_id="get_readiness",
    summary="The store and the planning workers are up (open).",
    response_model=Health,
    responses=problems(503),
)
def readyz(request: Request) -> Response:
    """``ok`` when the plan store answers and takes writes, and a planning worker runs.

    ``checks`` says how many of the planning workers run: one that died (even
    idle) is not counted until it is replaced; with none running, 503.
    ``checks.adapter`` also says whether the adapter process (the controllers)
    answers; planning does not need it, so it does not make the service unready.
    """
    services: Services = request.app.state.services
    checks: dict[str, str] = {}
    try:
        if services.store is None:
            raise RuntimeError("not open")
        services.store.ping()
        unready = None if services.store_guard is None else services.store_guard.unready()
        checks["store"] = "ok" if unready is None else f"unavailable: {unready}"
    except Exception as exc:
        checks["store"] = f"unavailable: {type(exc).__name__}: {' '.join(str(exc).split())}"
    planning = services.planning
    ready = 0 if planning is None else planning.pool.ready_workers
    total = 0 if planning is None else planning.pool.processes
    checks["workers"] = f"{ready} of {total} ready" + (
        "" if ready == total else " (the others are starting, or died and are being replaced)"
    )
    checks["adapter"] = _probe(lambda: _opened(services.executions).controller())
    run = os.environ.get(SERVE_RUN_ENV)
    headers = {SERVE_RUN_HEADER: run} if run else {}
    if checks["store"] != "ok" or not ready:
        problem = {
            "type": "urn:planar-robot:problem:not-ready",
            "title": "Service unavailable",
            "detail": "; ".join(f"{k}: {v}" for k, v in checks.items()),
            "checks": checks,
        }
        return problem_response(request, 503, problem, {"Retry-After": "1", **headers})
    return JSONResponse(Health(status="ok", checks=checks).model_dump(), headers=headers)


@router.get(
    "/metrics",
    operation_id="get_metrics",
    summary="Prometheus metrics (read scope).",
    response_class=Response,
    responses={
        200: {"content": {"text/plain": {"schema": {"type": "string"}}}, "description": "Metrics"},
        **problems(401, 403),
    },
)
def metrics(_: ReadAccess, m: MetricsDep) -> Response:
    """The Prometheus text exposition of this process's metrics."""
    return Response(generate_latest(m.registry), media_type=CONTENT_TYPE_LATEST)
