"""User-facing errors.

Every error a user can cause by bad input derives from :class:`DepthgraspError`.
The CLI maps it to exit code 2 with its message; the API maps it to a 4xx
JSON body ``{"error": {"code", "message"}}``.
"""

from __future__ import annotations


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
