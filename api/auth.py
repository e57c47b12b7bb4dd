"""API tokens and their scopes.

Tokens are compared in constant time: the SHA-256 of the presented token is
compared with :func:`hmac.compare_digest` against every configured token's,
without stopping at the first match, so timing tells nothing about which
tokens exist or how much of one was right.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import secrets
from dataclasses import dataclass

from api.settings import Scope, Settings

__all__ = ["Principal", "TokenRegistry"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Principal:
    """Who sent a request, and what they may do."""

    name: str
    scopes: frozenset[Scope]


def _digest(token: str) -> bytes:
    return hashlib.sha256(token.encode()).digest()


class TokenRegistry:
    """The tokens the service accepts.

    Parameters
    ----------
    entries : list of (name, token, scopes)
    """

    def __init__(self, entries: list[tuple[str, str, frozenset[Scope]]]) -> None:
        if not entries:
            raise ValueError("at least one token is needed")
        self._entries = [(_digest(tok), Principal(name, scopes)) for name, tok, scopes in entries]

    @classmethod
    def from_settings(cls, settings: Settings) -> tuple[TokenRegistry, str | None]:
        """The registry of ``settings``, and a generated token when none is configured.

        ``PLANAR_API_TOKEN`` (``settings.api_token``) gets every scope; each of
        ``settings.tokens`` its own. With neither, a random token with every
        scope is made and returned so that the caller can show it.
        """
        every = frozenset(Scope)
        entries = [
            (t.name, t.token.get_secret_value(), frozenset(t.scopes)) for t in settings.tokens
        ]
        if settings.api_token is not None:
            entries.append(("api_token", settings.api_token.get_secret_value(), every))
        generated = None
        if not entries:
            generated = secrets.token_urlsafe(32)
            entries.append(("generated", generated, every))
        return cls(entries), generated

    def authenticate(self, token: str) -> Principal | None:
        """The holder of ``token``, or None."""
        presented = _digest(token)
        found = None
        for digest, principal in self._entries:
            if hmac.compare_digest(presented, digest) and found is None:
                found = principal
        return found
