"""Run the real ``depthgrasp`` console entry point in-process (for CLI tests)."""

from __future__ import annotations

import sys

from services.cli.main import main


def run_cli(monkeypatch, capsys, *args: str, columns: int | None = None) -> tuple[int, str, str]:
    """``depthgrasp ARGS`` through :func:`services.cli.main.main`: (exit code, stdout, stderr).
    ``columns`` sets the terminal width rich formats for."""
    monkeypatch.setattr(sys, "argv", ["depthgrasp", *args])
    if columns is not None:
        monkeypatch.setenv("COLUMNS", str(columns))
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err
