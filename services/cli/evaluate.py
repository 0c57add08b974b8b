"""`depthgrasp evaluate`: the paper's Table I for models and baselines on objects they never saw.

Thin adapter over :func:`training.evaluate.run.run_evaluation` and
:func:`training.evaluate.outputs.write_outputs`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from services.cli.common import ProgressOption, emit_json, json_option


def evaluate(
    objects: Annotated[str, typer.Option("--objects", help="Set, glob, split, folder of meshes or id list.")],
    model: Annotated[list[str] | None, typer.Option(
        "--model", help="Model id(s), repeatable or comma list "
                   "('default': bundled, else newest). Default: the default model.")] = None,
    baseline: Annotated[list[str] | None, typer.Option(
        "--baseline", help="heuristic, oracle and/or mean; repeatable "
                      "or comma list.")] = None,
    mean_store: Annotated[str | None, typer.Option(
        "--mean-store", help="Training store of the mean "
                        "baseline (default: the default model's recorded label mean).")] = None,
    hand: Annotated[str, typer.Option("--hand", help="Hand name.")] = "panda",
    samples_per_object: Annotated[int, typer.Option("--samples-per-object", help="Views per object.")] = 256,
    robust_n: Annotated[int, typer.Option("--robust-n", help="Displaced copies per grasp (0: skip).")] = 300,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    workers: Annotated[int, typer.Option("--workers", min=1, help="Processes over objects.")] = 1,
    report_views: Annotated[int, typer.Option(
        "--report-views", min=0, help="Views per object in the report.")] = 4,
    out: Annotated[Path | None, typer.Option(
        "--out", help="Folder for tables, comparison, grasps, report.")] = None,
    as_json: Annotated[bool, json_option("Print the mean rows as JSON.")] = False,
    progress: ProgressOption = True,
) -> None:
    """Render unseen objects once, run every method on the same views, score on the full object model."""
    from services.cli.progress import CountProgress
    from shared.hands import load_hand
    from shared.objects.catalogue import Catalogue
    from training.evaluate import HarnessConfig, format_table
    from training.evaluate.outputs import comparison_records, write_outputs
    from training.evaluate.run import parse_methods, run_evaluation

    specs = parse_methods(model or [], baseline or [], mean_store)
    catalogue = Catalogue()
    models = [catalogue.load(e) for e in catalogue.select(objects)]
    config = HarnessConfig(samples_per_object, robust_n, seed, renderer="pybullet",
                           keep_views=report_views if out is not None else 0)
    label = f"evaluating {', '.join(s.label for s in specs)} on {len(models)} object(s)"
    with CountProgress(label, "views", enabled=not as_json and progress, transient=True) as bar:
        bar(0, len(models) * samples_per_object)  # shown while the methods load
        run = run_evaluation(models, load_hand(hand), specs, config, workers, progress=bar)
    paths = write_outputs(run, out) if out is not None else {}
    if as_json:
        emit_json({"hand": run.hand, "methods": comparison_records(run),
                   "files": {k: str(v) for k, v in paths.items()}})
        return
    for m in run.methods:
        typer.echo(f"\n{m} ({run.model_ids[m]}), hand {run.hand}, {run.seconds[m]:.1f} s")
        typer.echo(format_table(run.rows[m]))
    if paths:
        typer.echo(f"\nwrote {out} (report: {paths.get('report')})")


def register(app: typer.Typer) -> None:
    """Add ``evaluate`` to ``app``."""
    app.command("evaluate")(evaluate)
