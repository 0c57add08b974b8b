"""`depthgrasp serve`: the HTTP API under uvicorn (nothing else needed: an embedded broker by default)."""

from __future__ import annotations

import typer


def serve(
    host: str = typer.Option("127.0.0.1", "--host", help="Interface to bind."),
    port: int = typer.Option(8000, "--port", min=0, max=65535, help="TCP port."),
    log_level: str = typer.Option("info", "--log-level", help="uvicorn log level."),
    workers: int = typer.Option(1, "--workers", min=0, max=64, help="Embedded worker processes when no "
                                "broker is configured (0: none)."),
) -> None:
    """Serve POST /grasp, /datasets, /healthz, /readyz, /metrics (settings: DEPTHGRASP_API_* variables).

    With no DEPTHGRASP_BROKER_URL, generation runs on an embedded broker under DEPTHGRASP_HOME and a worker
    starts and stops with the server. Without DEPTHGRASP_API_KEY it binds to loopback only.
    """
    import contextlib

    import uvicorn

    from services.api.server import uvicorn_options
    from services.api.settings import ApiSettings
    from services.cli.worker import check_bind, embedded_worker

    check_bind(host, ApiSettings().key)
    # header timeout, connection cap, keep-alive (DEPTHGRASP_API_HEADER_TIMEOUT_S, _MAX_CONNECTIONS, ...)
    with embedded_worker(workers) if workers else contextlib.nullcontext():
        uvicorn.run("services.api.app:create_app", factory=True, host=host, port=port, log_level=log_level,
                    access_log=False, **uvicorn_options(ApiSettings()))


def register(app: typer.Typer) -> None:
    """Add ``serve`` to ``app``."""
    app.command("serve")(serve)
