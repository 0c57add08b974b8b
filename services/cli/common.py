"""Helpers shared by CLI commands: JSON output, error reporting, defaults in help texts."""

from __future__ import annotations

import json
import sys
from typing import Annotated, Any

import typer
from rich.console import Console

console = Console(stderr=True)


def emit_json(data: Any) -> None:
    """Print ``data`` as JSON on stdout."""
    sys.stdout.write(json.dumps(data, indent=2, default=_default) + "\n")


def _default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if hasattr(obj, "model_dump"):
        return obj.model_dump(mode="json")
    return str(obj)


def default_note(value: Any) -> str:
    """`` [default: VALUE]`` for a help text, escaped so that rich markup does not take it for a tag.

    For options whose real default is None (given or taken from a config file), so typer cannot show it.
    """
    return rf" \[default: {value}]"


def fail(message: str, code: int = 2) -> None:
    """Print ``message`` as an error and exit with ``code`` (2 = bad input)."""
    console.print(f"[bold red]error:[/] {message}", highlight=False)
    raise typer.Exit(code)


#: ``--progress/--no-progress`` of the long commands (a bar on stderr)
ProgressOption = Annotated[bool, typer.Option("--progress/--no-progress", help="Show the progress bar.")]


def json_option(text: str = "Machine-readable output.") -> Any:
    """The ``--json`` option with help ``text``; its variable is ``as_json`` in every command."""
    return typer.Option("--json", help=text)
