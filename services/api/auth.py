"""``X-API-Key`` checks: mutating endpoints always need the key when one is configured
(``DEPTHGRASP_API_KEY``); read endpoints only with ``DEPTHGRASP_API_READ_REQUIRES_KEY``. Constant-time
comparison; 401 without or with a wrong key. With no key configured, ``depthgrasp serve`` binds only to a
loopback address (see ``services.cli.serve``)."""

from __future__ import annotations

import hmac

from fastapi import HTTPException, Request

HEADER = "X-API-Key"


def _check(request: Request) -> None:
    key = request.app.state.depthgrasp.settings.key
    if not key:
        return
    given = request.headers.get(HEADER, "")
    if not hmac.compare_digest(given.encode(), key.encode()):
        raise HTTPException(401, f"missing or wrong {HEADER} header", headers={"WWW-Authenticate": HEADER})


def require_key(request: Request) -> None:
    """Dependency of mutating endpoints."""
    _check(request)


def require_read_key(request: Request) -> None:
    """Dependency of read endpoints: checks the key only when reads are configured to need it."""
    if request.app.state.depthgrasp.settings.read_requires_key:
        _check(request)
