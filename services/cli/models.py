"""`depthgrasp models list|show|export`: the model registry (thin adapter over ``training.registry``)."""

from __future__ import annotations

from pathlib import Path

import typer

from services.cli.common import console, emit_json

models_app = typer.Typer(help="Trained models: list, show, export.", no_args_is_help=True)

_ROOT_HELP = "Registry root (folder or s3:// URL) [default: DEPTHGRASP_HOME/models]."


@models_app.command("list")
def list_models(
    root: str = typer.Option(None, "--root", help=_ROOT_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print the records as JSON."),
) -> None:
    """List registered models, oldest first."""
    from training.registry import ModelRegistry

    records = ModelRegistry(root).list()
    if as_json:
        emit_json([r.model_dump(mode="json") for r in records])
        return
    if not records:
        console.print("no models registered", highlight=False)
        return
    from rich.table import Table

    table = Table("id", "arch", "status", "epochs", "val pos mm", "val rot deg", "created")
    for r in records:
        m = r.metrics
        table.add_row(
            r.id,
            r.arch,
            r.status,
            str(r.epochs_done),
            f"{m['val_pos_mm']:.1f}" if "val_pos_mm" in m else "-",
            f"{m['val_rot_deg']:.1f}" if "val_rot_deg" in m else "-",
            r.created,
        )
    console.print(table)


@models_app.command("show")
def show_model(
    model_id: str = typer.Argument(..., help="Model id."),
    root: str = typer.Option(None, "--root", help=_ROOT_HELP),
) -> None:
    """Print one model's record as JSON."""
    from training.registry import ModelRegistry

    emit_json(ModelRegistry(root).get(model_id).model_dump(mode="json"))


@models_app.command("export")
def export_model(
    model_id: str = typer.Argument(..., help="Model id ('pretrained' = the bundled model)."),
    onnx: Path = typer.Option(..., "--onnx", help="Output .onnx file."),
    root: str = typer.Option(None, "--root", help=_ROOT_HELP),
) -> None:
    """Export a model to ONNX (input 'depth' (B, 1, H, W) metres Z-compensated, output 'output')."""
    from training.predictor import export_onnx
    from training.registry import ModelRegistry

    path = export_onnx(model_id, onnx, ModelRegistry(root))
    console.print(f"[green]wrote[/] {path}", highlight=False)


@models_app.command("bundle")
def bundle(
    model_id: str = typer.Argument(..., help="Id of a complete model."),
    root: str = typer.Option(None, "--root", help=_ROOT_HELP),
    folder: Path = typer.Option(None, "--folder", help="Target folder [default: training/pretrained]."),
) -> None:
    """Make a registered model the bundled default (copies model.pt and record.json)."""
    from training.predictor import bundle_model
    from training.registry import ModelRegistry

    out = bundle_model(model_id, ModelRegistry(root), folder)
    console.print(f"[green]bundled[/] {model_id} into {out}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app``."""
    app.add_typer(models_app, name="models")
