"""uvicorn options of ``depthgrasp serve``: a request-header timeout and a cap on open connections.

What uvicorn (0.56, h11) offers by itself, and why it is not enough:

* ``timeout_keep_alive`` closes a connection idle *between* requests; it is armed only after a
  response, so a fresh connection that sends half a header, or drips one byte at a time, is never
  timed out;
* ``h11_max_incomplete_event_size`` bounds the header *size* (16 KiB), not the time to send it;
* ``limit_concurrency`` answers 503 once a request's headers are complete, so connections that never
  finish their headers are not counted against it and keep their file descriptors.

:class:`GuardedH11Protocol` adds the two missing bounds: request headers must be complete within
``header_timeout_s`` of the connection opening (or of the previous response), else the connection gets
408 and is closed; beyond ``max_connections`` open connections a new one gets 503 and is closed at once.
The body-read timeout is an ASGI middleware (:class:`services.api.middleware.UploadLimitMiddleware`).
"""

from __future__ import annotations

import json
import logging

from uvicorn.protocols.http.h11_impl import H11Protocol

from services.api.settings import ApiSettings

log = logging.getLogger("depthgrasp.api")


def _raw_response(status: str, code: str, message: str, extra: bytes = b"") -> bytes:
    body = json.dumps({"error": {"code": code, "message": message}}).encode()
    return (f"HTTP/1.1 {status}\r\ncontent-type: application/json\r\ncontent-length: {len(body)}\r\n"
            "connection: close\r\n").encode() + extra + b"\r\n" + body


class GuardedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a header deadline and a connection cap (see the module doc)."""

    header_timeout_s: float = 10.0
    max_connections: int = 256

    def connection_made(self, transport) -> None:  # type: ignore[override]
        self._header_timer = None
        self._waiting_cycle = None
        self._got_bytes = False
        super().connection_made(transport)
        if len(self.connections) > self.max_connections:
            log.debug("connection refused: %d connections open", len(self.connections) - 1)
            transport.write(_raw_response("503 Service Unavailable", "too_many_connections",
                                          f"the server has {self.max_connections} connections open",
                                          b"retry-after: 1\r\n"))
            transport.close()
            return
        self._arm_header_timer()

    def connection_lost(self, exc) -> None:
        self._disarm_header_timer()
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        self._got_bytes = self._got_bytes or bool(data)
        super().data_received(data)
        if self.cycle is not self._waiting_cycle:  # a new request's headers were parsed
            self._disarm_header_timer()

    def on_response_complete(self) -> None:
        # arm before super(): a pipelined request parsed inside it creates a new cycle and disarms below
        if not self.transport.is_closing():
            self._arm_header_timer()
        super().on_response_complete()
        if self.cycle is not self._waiting_cycle:
            self._disarm_header_timer()

    def _arm_header_timer(self) -> None:
        self._disarm_header_timer()
        self._waiting_cycle = self.cycle
        self._got_bytes = False
        self._header_timer = self.loop.call_later(self.header_timeout_s, self._header_timeout)

    def _disarm_header_timer(self) -> None:
        timer = getattr(self, "_header_timer", None)
        if timer is not None:
            timer.cancel()
            self._header_timer = None

    def _header_timeout(self) -> None:
        self._header_timer = None
        if self.transport.is_closing():
            return
        if self._got_bytes:  # a half-sent request: say why; an idle connection is just closed
            message = f"request headers not received within {self.header_timeout_s:g} s"
            self.transport.write(_raw_response("408 Request Timeout", "request_timeout", message))
        self.transport.close()


def guarded_protocol(header_timeout_s: float, max_connections: int) -> type[GuardedH11Protocol]:
    """A :class:`GuardedH11Protocol` subclass with these bounds (uvicorn makes one per connection)."""
    return type("GuardedH11Protocol", (GuardedH11Protocol,),
                {"header_timeout_s": float(header_timeout_s), "max_connections": int(max_connections)})


def uvicorn_options(settings: ApiSettings) -> dict:
    """Keyword arguments for ``uvicorn.run`` that enforce ``settings``' connection bounds."""
    return {
        "http": guarded_protocol(settings.header_timeout_s, settings.max_connections),
        "timeout_keep_alive": settings.keep_alive_s,
        # a backstop only: connections are capped by the protocol, requests in flight by the app
        "limit_concurrency": settings.max_connections + 1,
    }
