"""Entry point of the ``depthgrasp`` console script.

Each command group lives in its own module, which exposes ``register(app)``.
Errors caused by input (:class:`shared.errors.DepthgraspError`) exit with code
2 and a one-line message; nothing else is swallowed.
"""

from __future__ import annotations

import importlib

import typer

from services.cli.common import console
from shared.errors import DepthgraspError

COMMAND_MODULES = (
    "objects",
    "hands",
    "plan",
    "store",
    "generate",
    "train",
    "models",
    "predict",
    "evaluate",
    "quality",
    "serve",
    "worker",
    "datasets",
    "demo",
)


def build_app() -> typer.Typer:
    app = typer.Typer(
        name="depthgrasp",
        help="Grasping unknown objects from a single depth image.",
        no_args_is_help=True,
        pretty_exceptions_enable=False,
        add_completion=False,
    )
    @app.command()
    def version() -> None:
        """Print the depthgrasp version."""
        import shared

        typer.echo(shared.__version__)

    for name in COMMAND_MODULES:
        module = importlib.import_module(f"services.cli.{name}")
        module.register(app)
    return app


def main() -> None:
    try:
        app = build_app()
        rc = app(standalone_mode=False)  # click returns (does not raise) typer.Exit codes in this mode
        if isinstance(rc, int) and rc != 0:
            raise SystemExit(rc)
    except DepthgraspError as exc:
        console.print(f"[bold red]error:[/] {exc.message}", highlight=False)
        raise SystemExit(2) from None
    except typer.Exit as exc:
        raise SystemExit(exc.exit_code) from None
    except typer.Abort:
        raise SystemExit(130) from None
    except Exception as exc:
        # Usage errors of typer's (vendored) click: bad option, missing argument, ...
        if hasattr(exc, "show") and hasattr(exc, "exit_code"):
            exc.show()
            raise SystemExit(2) from None
        raise


if __name__ == "__main__":
    main()
