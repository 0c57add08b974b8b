"""Prometheus metrics of one app instance (its own registry, so several apps can live in one process)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest

LATENCY_BUCKETS = (0.002, 0.005, 0.01, 0.02, 0.03, 0.05, 0.08, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)
HTTP_METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "DELETE", "OPTIONS", "PATCH"})
STAGE_BUCKETS = (0.0001, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.5, 1.0)


class ApiMetrics:
    """Request counts, request latency and per-stage pipeline latency histograms."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter("depthgrasp_http_requests_total", "HTTP requests by method, route and status",
                                ["method", "route", "status"], registry=self.registry)
        self.latency = Histogram("depthgrasp_http_request_duration_seconds", "HTTP request latency by route",
                                 ["route"], buckets=LATENCY_BUCKETS, registry=self.registry)
        self.stages = Histogram("depthgrasp_grasp_stage_duration_seconds", "grasp pipeline stage latency",
                                ["stage"], buckets=STAGE_BUCKETS, registry=self.registry)
        self.grasps = Counter("depthgrasp_grasps_total", "grasps computed, by AVPP outcome",
                              ["avpp_applied"], registry=self.registry)
        self.model_loaded = Gauge("depthgrasp_model_loaded", "1 when the default model is loaded",
                                  registry=self.registry)
        self.in_flight = Gauge("depthgrasp_http_requests_in_flight", "requests being read or computed "
                               "(those counted against max_in_flight)", registry=self.registry)
        self.shed = Counter("depthgrasp_http_requests_shed", "requests refused with 503 beyond max_in_flight",
                            registry=self.registry)

    def observe_request(self, method: str, route: str, status: int | str, seconds: float) -> None:
        """Count one request. Label values are bounded: an unknown method is ``other`` (and the route,
        which the caller takes from the matched route template, is ``unmatched`` for unknown paths);
        ``status`` 499 is a client that disconnected before any response."""
        method = method if method in HTTP_METHODS else "other"
        self.requests.labels(method, route, str(status)).inc()
        self.latency.labels(route).observe(seconds)

    def observe_stages(self, timings_ms: dict[str, float]) -> None:
        for stage, ms in timings_ms.items():
            self.stages.labels(stage).observe(ms / 1e3)

    def render(self) -> bytes:
        return generate_latest(self.registry)
