"""Answer ``GET /v1/plans/{plan_id}`` of a finished plan from memory, before FastAPI.

Cell software polls plan summaries; a finished plan's summary is kept in
:class:`api.middleware.plan_cache.PlanSummaryCache`. Routing and dependency solving in
FastAPI cost about 150 us a request, ten times serving the kept bytes, and
at 64 concurrent connections that overhead alone made the p99 latency
exceed 20 ms. This middleware answers a request only when all of these
hold: it is a ``GET`` of exactly ``/v1/plans/{plan_id}`` with no query
string (the route takes no query parameter and refuses any), it carries a
bearer token (parsed as :class:`fastapi.security.HTTPBearer` parses it) that
holds the ``read`` scope, and the summary is kept. Everything else, every
error included, goes on to the app, so the answers cannot differ from the
route's (``tests/api/test_cache.py`` compares them).
"""

from __future__ import annotations

from fastapi.security.utils import get_authorization_scheme_param
from starlette.datastructures import Headers
from starlette.types import ASGIApp, Receive, Scope, Send

from api.auth import TokenRegistry
from api.middleware.plan_cache import PlanSummaryCache
from api.schemas import PLAN_ID_MAX_LENGTH
from api.settings import Scope as TokenScope

__all__ = ["ROUTE", "CachedPlanMiddleware"]

ROUTE = "/v1/plans/{plan_id}"
_PREFIX = "/v1/plans/"


def _bearer_token(scope: Scope) -> str | None:
    """The bearer token, read as :class:`fastapi.security.HTTPBearer` reads it, or None."""
    scheme, token = get_authorization_scheme_param(Headers(scope=scope).get("authorization"))
    return token if scheme.lower() == "bearer" and token else None


class CachedPlanMiddleware:
    """Serve kept plan summaries to readers; pass every other request on.

    Parameters
    ----------
    app : ASGI app
    cache : PlanSummaryCache
        The app's summary cache.
    tokens : TokenRegistry
        The app's API tokens.
    """

    def __init__(self, app: ASGIApp, cache: PlanSummaryCache, tokens: TokenRegistry) -> None:
        self.app = app
        self.cache = cache
        self.tokens = tokens

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """ASGI entry point."""
        body = self._kept(scope)
        if body is None:
            await self.app(scope, receive, send)
            return
        scope["planar.route"] = ROUTE  # for the metrics middleware
        await send(
            {
                "type": "http.response.start",
                "status": 200,
                "headers": [
                    (b"content-length", str(len(body)).encode()),
                    (b"content-type", b"application/json"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body})

    def _kept(self, scope: Scope) -> bytes | None:
        if scope["type"] != "http" or scope["method"] != "GET" or scope.get("query_string"):
            return None
        path: str = scope["path"]
        if not path.startswith(_PREFIX):
            return None
        plan_id = path[len(_PREFIX) :]
        if not plan_id or "/" in plan_id or len(plan_id) > PLAN_ID_MAX_LENGTH:
            return None
        cache = self.cache
        if not cache.enabled:
            return None
        token = _bearer_token(scope)
        if token is None:
            return None
        principal = self.tokens.authenticate(token)
        if principal is None or TokenScope.READ not in principal.scopes:
            return None
        return cache.get(plan_id)
