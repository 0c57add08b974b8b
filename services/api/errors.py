"""Error responses: every error is JSON ``{"error": {"code", "message"}}``."""

from __future__ import annotations

import logging
import re

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from shared.errors import DepthgraspError, describe_errors

log = logging.getLogger("depthgrasp.api")

_HTTP_CODES = {
    400: "bad_request",
    404: "not_found",
    405: "method_not_allowed",
    406: "not_acceptable",
    408: "request_timeout",
    413: "payload_too_large",
    415: "unsupported_media_type",
    422: "invalid_input",
    503: "unavailable",
}


# An absolute filesystem path: "/" or "~/" not inside a word, a URL ("s3://b/p") or a relative path,
# with at least two components ("/grasp" alone is a route, not a path).
_PATH = re.compile(r"(?<![\w.:/~-])~?/[^\s'\"()<>,;/]+(?:/[^\s'\"()<>,;/]*)+")
REDACTED = "<server path>"


def redact_paths(text: str) -> str:
    """``text`` with every absolute filesystem path replaced by ``<server path>``.

    Error messages of the library name paths (useful on the CLI); over HTTP they would tell a client
    the server's layout (home folder, registry, store), so every error body goes through this.
    """
    return _PATH.sub(REDACTED, text)


def _redact(value):
    if isinstance(value, str):
        return redact_paths(value)
    if isinstance(value, dict):
        return {k: _redact(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_redact(v) for v in value]
    return value


def error_body(code: str, message: str, **extra) -> dict:
    """``{"error": {"code", "message", **extra}}`` with filesystem paths redacted from every string."""
    body = {"error": {"code": code, "message": redact_paths(message)}}
    body["error"].update(_redact(extra))
    return body


def error_response(status: int, code: str, message: str, **extra) -> JSONResponse:
    return JSONResponse(error_body(code, message, **extra), status_code=status)


_REQUEST_PARTS = ("body", "query", "path", "header", "cookie")


async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
    message = describe_errors(exc.errors(), where="request", skip=_REQUEST_PARTS) or "invalid request"
    return error_response(422, "validation_error", message)


async def _depthgrasp(request: Request, exc: DepthgraspError) -> JSONResponse:
    status = exc.http_status if 400 <= exc.http_status < 500 else 422
    return error_response(status, exc.code, exc.message)


async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    code = _HTTP_CODES.get(exc.status_code, f"http_{exc.status_code}")
    message = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
    return JSONResponse(error_body(code, message), status_code=exc.status_code, headers=exc.headers)


async def _last_resort(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s %s", request.method, request.url.path)
    return error_response(500, "internal_error", f"internal error ({type(exc).__name__}); this is a bug")


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(DepthgraspError, _depthgrasp)
    app.add_exception_handler(StarletteHTTPException, _http)
    app.add_exception_handler(Exception, _last_resort)
