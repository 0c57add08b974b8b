"""Thin adapters: the FastAPI app (``services.api``) and the Typer CLI (``services.cli``)."""
