"""`depthgrasp serve`: the HTTP API under uvicorn (no queue, store or broker needed)."""

from __future__ import annotations

import typer


def serve(
    host: str = typer.Option("127.0.0.1", "--host", help="Interface to bind."),
    port: int = typer.Option(8000, "--port", min=0, max=65535, help="TCP port."),
    log_level: str = typer.Option("info", "--log-level", help="uvicorn log level."),
) -> None:
    """Serve POST /grasp, /healthz, /readyz and /metrics (settings from DEPTHGRASP_API_* variables)."""
    import uvicorn

    from services.api.server import uvicorn_options
    from services.api.settings import ApiSettings

    # header timeout, connection cap, keep-alive (DEPTHGRASP_API_HEADER_TIMEOUT_S, _MAX_CONNECTIONS, ...)
    uvicorn.run("services.api.app:create_app", factory=True, host=host, port=port, log_level=log_level,
                access_log=False, **uvicorn_options(ApiSettings()))


def register(app: typer.Typer) -> None:
    """Add ``serve`` to ``app``."""
    app.command("serve")(serve)
