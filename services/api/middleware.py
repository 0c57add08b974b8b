"""Pure ASGI middlewares: requests in flight (503 beyond), the upload size limit and body-read timeout
(413 / 408 while streaming) and request metrics.

Order, outermost first: metrics, in-flight limit, upload limit, the app; so a shed request is counted
and refused before its body is read.
"""

from __future__ import annotations

import asyncio
import collections
import json
import math
import time

from services.api.metrics import ApiMetrics

UNLIMITED_PATHS = frozenset({"/healthz", "/readyz", "/metrics"})


async def _send_json(send, status: int, body: dict, headers: tuple = ()) -> None:
    data = json.dumps(body).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(data)).encode()), (b"connection", b"close"),
                            *headers]})
    await send({"type": "http.response.body", "body": data})


class RetryAfter:
    """The ``Retry-After`` of a shed request: long enough that the clients now waiting come back at
    about the rate the server completes requests.

    The clients waiting are about the requests shed within the last advice (each comes back once per
    advice); the server completes ``max_in_flight / mean duration`` requests a second (mean: an
    exponential average of the admitted requests' durations). The advice is their ratio, rounded up,
    between ``min_s`` and ``max_s``: one client retrying gets ``min_s``, a crowd is spread out instead
    of retrying in lockstep (a 1 s advice to 96 clients cost the 2-core server 40 % of its throughput).
    """

    def __init__(self, min_s: int, max_s: int, max_in_flight: int):
        self.min_s, self.max_s, self.max_in_flight = int(min_s), max(int(min_s), int(max_s)), max_in_flight
        self.mean_duration_s: float | None = None
        self.current_s = self.min_s
        self._shed: collections.deque[float] = collections.deque(maxlen=100_000)

    def observe(self, duration_s: float) -> None:
        """An admitted request took ``duration_s``."""
        m = self.mean_duration_s
        self.mean_duration_s = duration_s if m is None else 0.8 * m + 0.2 * duration_s

    def advise(self, now: float) -> int:
        """Record one shed request at ``now`` (monotonic s); the seconds to advise."""
        self._shed.append(now)
        window = max(1, self.current_s)
        while self._shed and self._shed[0] < now - window:
            self._shed.popleft()
        if self.mean_duration_s is not None:
            waiting = len(self._shed)
            spread = waiting * self.mean_duration_s / self.max_in_flight
            self.current_s = min(self.max_s, max(self.min_s, math.ceil(spread)))
        return self.current_s


class InFlightLimitMiddleware:
    """At most ``max_in_flight`` requests at once (all but ``UNLIMITED_PATHS``); beyond it 503 with
    ``Retry-After`` (:class:`RetryAfter`), before any work. One event loop: a plain counter is exact.

    A shed request's body is read and discarded first (at most ``max_drain_bytes`` within
    ``drain_timeout_s``, one chunk in memory at a time): closing the connection on an unread body makes
    the kernel reset it, and the client would see a broken connection instead of the 503.
    """

    def __init__(self, app, max_in_flight: int, retry_after_s: int, metrics: ApiMetrics,
                 max_drain_bytes: int = 16 * 1024 * 1024, drain_timeout_s: float = 10.0,
                 max_retry_after_s: int = 30):
        self.app = app
        self.max_in_flight = int(max_in_flight)
        self.retry_after = RetryAfter(retry_after_s, max_retry_after_s, self.max_in_flight)
        self.metrics = metrics
        self.max_drain_bytes = int(max_drain_bytes)
        self.drain_timeout_s = float(drain_timeout_s)
        self.in_flight = 0

    async def _drain(self, receive) -> None:
        total = 0
        while total <= self.max_drain_bytes:
            message = await receive()
            if message["type"] == "http.disconnect" or not message.get("more_body", False):
                return
            total += len(message.get("body", b""))

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope.get("path") in UNLIMITED_PATHS:
            await self.app(scope, receive, send)
            return
        if self.in_flight >= self.max_in_flight:
            self.metrics.shed.inc()
            advice = self.retry_after.advise(time.monotonic())
            try:
                await asyncio.wait_for(self._drain(receive), self.drain_timeout_s)
            except TimeoutError:
                pass
            await _send_json(send, 503, {"error": {
                "code": "overloaded",
                "message": f"the server is at its limit of {self.max_in_flight} requests in flight; "
                           f"retry after {advice} s"}},
                headers=((b"retry-after", str(advice).encode()),))
            return
        self.in_flight += 1
        self.metrics.in_flight.set(self.in_flight)
        t0 = time.monotonic()
        try:
            await self.app(scope, receive, send)
        finally:
            self.retry_after.observe(time.monotonic() - t0)
            self.in_flight -= 1
            self.metrics.in_flight.set(self.in_flight)


class UploadLimitMiddleware:
    """Reject request bodies larger than ``max_bytes`` with 413, or slower than ``timeout_s`` with 408.

    A declared ``Content-Length`` above the limit is refused before reading. Otherwise
    (including chunked bodies without ``Content-Length``) the body is read chunk by
    chunk, counting bytes, and refused as soon as the count passes the limit; a body
    within the limit is replayed to the application unchanged. The whole body must arrive
    within ``timeout_s`` of the first read (a total deadline, so a drip of one byte at a
    time is cut too); both refusals close the connection.
    """

    def __init__(self, app, max_bytes: int, timeout_s: float = 10.0):
        self.app = app
        self.max_bytes = int(max_bytes)
        self.timeout_s = float(timeout_s)

    def _too_large(self) -> dict:
        mib = self.max_bytes / (1024 * 1024)
        return {"error": {"code": "payload_too_large",
                          "message": f"request body exceeds the upload limit of {self.max_bytes} bytes "
                                     f"({mib:g} MiB)"}}

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope.get("method") in ("GET", "HEAD", "OPTIONS"):
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    await _send_json(send, 400, {"error": {"code": "bad_request",
                                                           "message": "Content-Length is not a number"}})
                    return
                if declared > self.max_bytes:
                    await _send_json(send, 413, self._too_large())
                    return
        try:
            chunks = await asyncio.wait_for(self._read_body(receive), self.timeout_s)
        except TimeoutError:
            await _send_json(send, 408, {"error": {
                "code": "request_timeout",
                "message": f"the request body was not received within {self.timeout_s:g} s"}})
            return
        if chunks is None:  # the client went away
            return
        if chunks is False:
            await _send_json(send, 413, self._too_large())
            return
        replay = [{"type": "http.request", "body": b"".join(chunks), "more_body": False}]

        async def replay_receive():
            if replay:
                return replay.pop()
            return await receive()

        await self.app(scope, replay_receive, send)


    async def _read_body(self, receive) -> list[bytes] | None | bool:
        """The body's chunks; None when the client disconnected, False when it passed ``max_bytes``."""
        chunks: list[bytes] = []
        total = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None
            body = message.get("body", b"")
            total += len(body)
            if total > self.max_bytes:
                return False
            chunks.append(body)
            if not message.get("more_body", False):
                return chunks


class MetricsMiddleware:
    """Count requests by route template and status, and time them (Prometheus)."""

    def __init__(self, app, metrics: ApiMetrics):
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        status = {"code": None, "disconnected": False}

        async def receive_wrapper():
            message = await receive()
            if message["type"] == "http.disconnect":
                status["disconnected"] = True
            return message

        async def send_wrapper(message):
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
            await send(message)

        t0 = time.perf_counter()
        try:
            await self.app(scope, receive_wrapper, send_wrapper)
        finally:
            route = scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            elapsed = time.perf_counter() - t0
            code = status["code"]
            if code is None:  # no response: the client left first (499, as nginx logs it), else a failure
                code = 499 if status["disconnected"] else 500
            self.metrics.observe_request(scope.get("method", "?"), path, code, elapsed)
