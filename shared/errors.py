"""User-facing errors.

Every error a user can cause by bad input derives from :class:`DepthgraspError`.
The CLI maps it to exit code 2 with its message; the API maps it to a 4xx
JSON body ``{"error": {"code", "message"}}``.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pydantic import ValidationError


class DepthgraspError(Exception):
    """Base class of errors caused by input; ``code`` is a short machine-readable tag."""

    code = "invalid_input"
    http_status = 422

    def __init__(self, message: str, *, code: str | None = None):
        super().__init__(message)
        self.message = message
        if code is not None:
            self.code = code


class InvalidInput(DepthgraspError):
    """The input is malformed or violates a documented constraint."""


class NotFound(DepthgraspError):
    """A named thing (object, hand, model, store) does not exist."""

    code = "not_found"
    http_status = 404


class MeshError(InvalidInput):
    """A mesh cannot be imported (empty, unreadable, wrong units, no volume)."""

    code = "invalid_mesh"


class StoreError(DepthgraspError):
    """A sample store is missing, incomplete or inconsistent."""

    code = "store_error"
    http_status = 409


def describe_errors(errors: Iterable[Mapping[str, Any]], *, limit: int | None = None, where: str = "input",
                    skip: Collection[object] = ()) -> str:
    """``"loc: msg; loc: msg"`` of pydantic error dicts (``ValidationError.errors()``, FastAPI's
    ``RequestValidationError.errors()``): the first ``limit`` (None: all); a location left empty once
    the parts in ``skip`` are dropped reads ``where``."""
    parts = []
    for error in list(errors)[:limit]:
        loc = ".".join(str(p) for p in error.get("loc", ()) if p not in skip) or where
        parts.append(f"{loc}: {error.get('msg', 'invalid')}")
    return "; ".join(parts)


def invalid_input(exc: ValidationError, prefix: str = "", *, limit: int | None = None,
                  where: str = "input") -> InvalidInput:
    """The :class:`InvalidInput` (CLI exit 2, API 422) of a pydantic ``ValidationError``: ``prefix`` and
    :func:`describe_errors`. Raise it ``from None``: the pydantic traceback says nothing more to a user."""
    return InvalidInput(prefix + describe_errors(exc.errors(), limit=limit, where=where))
