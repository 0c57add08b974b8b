"""Entry point of the ``depthgrasp`` console script.

Each command (or command group) lives in its own module, defined at module level; the module's
``register(app)`` only adds it (``app.command(NAME)(function)`` or ``app.add_typer(group, name=NAME)``).
Errors caused by input (:class:`shared.errors.DepthgraspError`) exit with code
2 and a one-line message; nothing else is swallowed.
"""

from __future__ import annotations

from typing import Annotated

import typer
from rich.table import Table
from rich.text import Text

from services.cli import (
    datasets,
    demo,
    evaluate,
    generate,
    hands,
    models,
    objects,
    plan,
    predict,
    quality,
    serve,
    store,
    train,
    worker,
)
from services.cli.common import console
from shared.errors import DepthgraspError

#: the command modules in the order of ``depthgrasp --help``; each adds its commands with ``register(app)``
COMMAND_MODULES = (objects, hands, plan, store, generate, train, models, predict, evaluate, quality, serve,
                   worker, datasets, demo)


class _HelpTable(Table):
    """typer's options table whose option-name columns never wrap, so only the type and help columns shrink.

    typer (rich) lets every column shrink evenly once the help text is narrowed to the width of the type
    column, which cut long option names at 80 columns ("--samples-per-o…"). Columns typer adds itself:
    [required], long names, short names, negative long, negative short, type, help.
    """

    def add_row(self, *renderables, **kwargs) -> None:
        for cell in renderables:  # the help cell is a Columns of Texts: fold their long words too
            for item in getattr(cell, "renderables", None) or []:
                if isinstance(item, Text):
                    item.overflow = "fold"
        super().add_row(*renderables, **kwargs)
        if len(self.columns) >= 6:  # the options table (the commands table has 2 columns, name no_wrap)
            for column in self.columns[:-2]:
                column.no_wrap = True
            for column in self.columns:
                column.overflow = "fold"  # a long word (a URL, a variable) is folded, not cut


def _keep_option_names_whole() -> None:
    import typer.rich_utils

    typer.rich_utils.Table = _HelpTable


def _version(value: bool) -> None:
    if value:
        import shared

        typer.echo(shared.__version__)
        raise typer.Exit()


def _root(
    show_version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True,
        help="Print the depthgrasp version and exit.")] = False,
) -> None:
    """Grasping unknown objects from a single depth image."""


def version() -> None:
    """Print the depthgrasp version."""
    import shared

    typer.echo(shared.__version__)


def build_app() -> typer.Typer:
    _keep_option_names_whole()
    app = typer.Typer(
        name="depthgrasp",
        help="Grasping unknown objects from a single depth image.",
        no_args_is_help=True,
        pretty_exceptions_enable=False,
        add_completion=False,
    )

    app.callback()(_root)
    app.command("version")(version)
    for module in COMMAND_MODULES:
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
