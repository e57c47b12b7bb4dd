"""Dependencies of the routes, as ``Annotated`` aliases.

They are ``async`` because they only look things up: FastAPI runs a plain
``def`` dependency in a worker thread, a hop per dependency per request.

Everything a route needs comes from the app's :class:`Services` (in
``app.state.services``, built by :func:`api.main.create_app` for that app
alone); tests replace any of it with ``app.dependency_overrides``.
"""

from __future__ import annotations

import difflib
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request, Security
from fastapi.dependencies.models import Dependant
from fastapi.exceptions import RequestValidationError
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from api.auth import Principal, TokenRegistry
from api.errors import ProblemError
from api.executions import ExecutionService
from api.middleware.metrics import Metrics
from api.middleware.plan_cache import PlanSummaryCache
from api.planning.service import PlanningService
from api.poses import Reach
from api.settings import Scope, Settings
from api.store import ExecutionStore, PlanStore, StoreGuard
from planner.robot import Robot

__all__ = [
    "ExecuteAccess",
    "ExecutionServiceDep",
    "ExecutionStoreDep",
    "MetricsDep",
    "PlanAccess",
    "PlanCacheDep",
    "ReachDep",
    "ReadAccess",
    "RobotDep",
    "ServiceDep",
    "Services",
    "ServicesDep",
    "SettingsDep",
    "StopAccess",
    "StoreDep",
    "get_services",
    "get_settings",
    "single_valued_query",
]


@dataclass
class Services:
    """What one app instance runs on."""

    settings: Settings
    robot: Robot
    reach: Reach
    tokens: TokenRegistry
    metrics: Metrics
    plan_cache: PlanSummaryCache
    store: PlanStore | None = None
    store_guard: StoreGuard | None = None
    planning: PlanningService | None = None
    execution_store: ExecutionStore | None = None
    executions: ExecutionService | None = None


async def get_services(request: Request) -> Services:
    """The app's services."""
    return request.app.state.services


async def get_settings(services: Annotated[Services, Depends(get_services)]) -> Settings:
    """The app's settings (built once, in :func:`api.main.create_app`)."""
    return services.settings


async def get_store(services: Annotated[Services, Depends(get_services)]) -> PlanStore:
    """The plan store (503 before the app has started)."""
    if services.store is None:
        raise ProblemError(503, "not-ready", "the plan store is not open yet")
    return services.store


async def get_planning(services: Annotated[Services, Depends(get_services)]) -> PlanningService:
    """The planning service (503 before the app has started)."""
    if services.planning is None:
        raise ProblemError(503, "not-ready", "the planning service has not started yet")
    return services.planning


async def get_execution_store(
    services: Annotated[Services, Depends(get_services)],
) -> ExecutionStore:
    """The execution store (503 before the app has started)."""
    if services.execution_store is None:
        raise ProblemError(503, "not-ready", "the execution store is not open yet")
    return services.execution_store


async def get_executions(
    services: Annotated[Services, Depends(get_services)],
) -> ExecutionService:
    """The controller and its executions (503 before the app has started)."""
    if services.executions is None:
        raise ProblemError(503, "not-ready", "the controller is not connected yet")
    return services.executions


async def get_plan_cache(services: Annotated[Services, Depends(get_services)]) -> PlanSummaryCache:
    """The summaries of finished plans kept in memory."""
    return services.plan_cache


async def get_robot(services: Annotated[Services, Depends(get_services)]) -> Robot:
    """The robot the service plans for."""
    return services.robot


async def get_reach(services: Annotated[Services, Depends(get_services)]) -> Reach:
    """Where K* can be (to tell a position in millimetres from one in metres)."""
    return services.reach


async def get_metrics(services: Annotated[Services, Depends(get_services)]) -> Metrics:
    """The app's metrics."""
    return services.metrics


def _query_names(dependant: Dependant) -> set[str]:
    """The query parameters of a route's function and of its dependencies."""
    names = {str(p.alias) for p in dependant.query_params}
    for sub in dependant.dependencies:
        names |= _query_names(sub)
    return names


def _declared_query(request: Request) -> list[str] | None:
    """The query parameters the matched route declares (None outside a route)."""
    dependant = getattr(request.scope.get("route"), "dependant", None)
    return None if dependant is None else sorted(_query_names(dependant))


def _unknown_parameter(name: str, known: list[str]) -> str:
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    if close:
        return f"unknown query parameter; did you mean {close[0]!r}?"
    shown = ", ".join(known) if known else "none"
    return f"unknown query parameter; this route takes: {shown}"


async def single_valued_query(request: Request) -> None:
    """Refuse a query parameter given more than once, or one the route does not take.

    Every query parameter of the API takes one value; FastAPI would use the
    last of several silently (``?plan_id=a&plan_id=b`` lists ``b``'s
    executions), and ignore a misspelt one (``?stauts=done`` listed every
    plan). Both are a 422 naming the parameter (and the close one it may mean).
    """
    query = request.query_params
    repeated = sorted({key for key in query if len(query.getlist(key)) > 1})
    errors: list[dict[str, object]] = [
        {
            "type": "repeated_parameter",
            "loc": ("query", key),
            "msg": f"given {len(query.getlist(key))} times; give it once",
            "input": query.getlist(key),
        }
        for key in repeated
    ]
    known = _declared_query(request)
    if known is not None:
        errors += [
            {
                "type": "unknown_parameter",
                "loc": ("query", key),
                "msg": _unknown_parameter(key, known),
                "input": query.get(key),
            }
            for key in sorted(set(query) - set(known))
        ]
    if errors:
        raise RequestValidationError(errors)


_bearer = HTTPBearer(
    auto_error=False,
    description="An API token: Authorization: Bearer <token>. Scopes: read, plan, execute.",
)


def authenticate(services: Services, credentials: HTTPAuthorizationCredentials | None) -> Principal:
    """Who sent the request (401 without a valid token)."""
    challenge = {"WWW-Authenticate": 'Bearer realm="planar-robot"'}
    if credentials is None:
        raise ProblemError(
            401,
            "unauthorized",
            "send an API token as Authorization: Bearer <token>",
            headers=challenge,
        )
    principal = services.tokens.authenticate(credentials.credentials)
    if principal is None:
        raise ProblemError(401, "unauthorized", "the API token is not valid", headers=challenge)
    return principal


def require(scope: Scope) -> Callable[..., Awaitable[Principal]]:
    """A dependency admitting holders of ``scope`` (401 without a token, 403 without the scope).

    One dependency with no layers below but the app's services and the bearer
    scheme: FastAPI solves each dependency on every request, and on the
    hottest route these layers were a third of its time.
    """

    async def _check(
        services: Annotated[Services, Depends(get_services)],
        credentials: Annotated[HTTPAuthorizationCredentials | None, Security(_bearer)],
    ) -> Principal:
        principal = authenticate(services, credentials)
        if scope not in principal.scopes:
            raise ProblemError(
                403,
                "forbidden",
                f"this token lacks the {scope.value!r} scope",
                required_scope=scope.value,
            )
        return principal

    _check.__name__ = f"require_{scope.value}"
    return _check


async def require_any_token(
    services: Annotated[Services, Depends(get_services)],
    credentials: Annotated[HTTPAuthorizationCredentials | None, Security(_bearer)],
) -> Principal:
    """A dependency admitting every valid token, whatever its scopes (401 without one).

    For stopping: an operator who can see the robot (a ``read`` token on the
    page) must be able to stop it. Starting, resetting and homing still need
    ``execute``.
    """
    return authenticate(services, credentials)


ServicesDep = Annotated[Services, Depends(get_services)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[PlanStore, Depends(get_store)]
ServiceDep = Annotated[PlanningService, Depends(get_planning)]
RobotDep = Annotated[Robot, Depends(get_robot)]
ReachDep = Annotated[Reach, Depends(get_reach)]
PlanCacheDep = Annotated[PlanSummaryCache, Depends(get_plan_cache)]
MetricsDep = Annotated[Metrics, Depends(get_metrics)]
ReadAccess = Annotated[Principal, Depends(require(Scope.READ))]
PlanAccess = Annotated[Principal, Depends(require(Scope.PLAN))]
ExecuteAccess = Annotated[Principal, Depends(require(Scope.EXECUTE))]
StopAccess = Annotated[Principal, Depends(require_any_token)]
ExecutionStoreDep = Annotated[ExecutionStore, Depends(get_execution_store)]
ExecutionServiceDep = Annotated[ExecutionService, Depends(get_executions)]
