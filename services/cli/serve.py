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

    uvicorn.run("services.api.app:create_app", factory=True, host=host, port=port, log_level=log_level,
                access_log=False)


def register(app: typer.Typer) -> None:
    """Add ``serve`` to ``app``."""
    app.command("serve")(serve)
