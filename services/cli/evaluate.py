"""`depthgrasp evaluate`: the paper's Table I for a model on objects it never saw.

Thin adapter over :func:`training.evaluate.evaluate_objects`.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from services.cli.common import console, emit_json


def register(app: typer.Typer) -> None:
    """Add ``evaluate`` to ``app``."""

    @app.command("evaluate")
    def evaluate(
        objects: str = typer.Option(..., "--objects", help="Set, glob, split, folder of meshes or id list."),
        model: str | None = typer.Option(None, "--model", help="Model id (default: bundled, else newest)."),
        hand: str = typer.Option("panda", "--hand", help="Hand name."),
        samples_per_object: int = typer.Option(256, "--samples-per-object", help="Views per object."),
        robust_n: int = typer.Option(300, "--robust-n", help="Displaced copies per grasp (0: skip)."),
        seed: int = typer.Option(0, "--seed"),
        out: Path | None = typer.Option(None, "--out", help="Write the rows as JSON here."),
        as_json: bool = typer.Option(False, "--json", help="Print the rows as JSON."),
    ) -> None:
        """Render unseen objects, infer, AVPP, and score each grasp on the full object model."""
        from rich.progress import Progress

        from shared.hands import load_hand
        from shared.objects.catalogue import Catalogue
        from training.evaluate import evaluate_objects, format_table
        from training.predictor import load_predictor

        catalogue = Catalogue()
        entries = catalogue.select(objects)
        predictor = load_predictor(model)
        h = load_hand(hand)
        models = [catalogue.load(e) for e in entries]
        total = len(models) * samples_per_object
        with Progress(console=console, transient=True, disable=as_json) as bar:
            task = bar.add_task("evaluating", total=total)
            rows = evaluate_objects(models, h, predictor, samples_per_object, robust_n, seed,
                                    progress=lambda i, j: bar.advance(task))
        data = {"model": predictor.model_id, "hand": h.name, "rows": [r.to_dict() for r in rows]}
        if out is not None:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(data, indent=1))
        if as_json:
            emit_json(data)
        else:
            typer.echo(f"model {predictor.model_id}, hand {h.name}")
            typer.echo(format_table(rows))
