"""`depthgrasp models list|show|export`: the model registry (thin adapter over ``training.registry``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from services.cli.common import console, default_note, emit_json, json_option

models_app = typer.Typer(help="Trained models: list, show, export.", no_args_is_help=True)

_ROOT_HELP = "Registry root (folder or s3:// URL)." + default_note("DEPTHGRASP_HOME/models")


@models_app.command("list")
def list_models(
    root: Annotated[str | None, typer.Option("--root", help=_ROOT_HELP)] = None,
    as_json: Annotated[bool, json_option("Print the registered records as JSON (a list).")] = False,
    served: Annotated[bool, typer.Option(
        "--served/--no-served", help="Also load the model `depthgrasp serve` "
                                "would use to name it (a few seconds: it loads torch).")] = True,
) -> None:
    """List the bundled models, the model `serve` uses by default, and the registered models, oldest first."""
    from training.registry import ModelRegistry

    registry = ModelRegistry(root or _served_registry_root())
    records = registry.list()
    if as_json:
        emit_json([r.model_dump(mode="json") for r in records])
        return
    if served:
        for line in _served_lines(registry, root):
            typer.echo(line)
    for line in _bundled_lines():
        typer.echo(line)
    typer.echo(f"registry {registry.root}: {len(records)} model(s)"
               + ("; id, arch, status, epochs, validation error, created:" if records else ""))
    for line in _record_lines(records) if records else []:
        typer.echo(line)


def _served_registry_root() -> str | None:
    from services.api.settings import ApiSettings

    return ApiSettings().registry_root


def _bundled_lines() -> list[str]:
    """The bundled models of training/pretrained/: the regression network and the grasp-quality network."""
    import json

    from training.predictor import PRETRAINED_DIR

    lines = []
    record = PRETRAINED_DIR / "record.json"
    if record.is_file() and (PRETRAINED_DIR / "model.pt").is_file():
        r = json.loads(record.read_text())
        lines.append(f"  {r.get('id')}: regression network ({r.get('arch')}), model.pt; --model pretrained")
    quality = PRETRAINED_DIR / "quality.json"
    if quality.is_file() and (PRETRAINED_DIR / "quality.pt").is_file():
        q = json.loads(quality.read_text())
        lines.append(f"  {q.get('id')}: grasp-quality network ({q.get('hand')}), quality.pt; --model ranked")
    return ["bundled (training/pretrained/):", *lines] if lines else ["bundled: none (training/pretrained/ "
                                                                      "holds no model)"]


def _served_lines(registry, root: str | None) -> list[str]:
    """The model ``depthgrasp serve`` answers ``POST /grasp`` with when a request names none (loaded by the
    same function the service calls, :func:`training.predictor.load_predictor`)."""
    from services.api.settings import ApiSettings
    from shared.errors import DepthgraspError
    from training.predictor import load_predictor

    default_id = ApiSettings().default_model
    source = f"DEPTHGRASP_API_DEFAULT_MODEL={default_id}" if default_id else "no model named"
    if root is not None:
        source += f", registry {registry.root}"
    try:
        predictor = load_predictor(default_id, registry)
    except DepthgraspError as exc:
        return [f"served by default ({source}): none; POST /grasp answers 503 ({exc.message})"]
    hand = getattr(predictor.hand, "name", predictor.hand)
    quality = getattr(predictor, "quality_record", None)
    what = (f"ranked policy, grasp-quality network {quality.get('id')}"
            if isinstance(quality, dict) else f"{type(predictor).__name__}")
    return [f"served by default ({source}): {predictor.model_id}", f"  {what}; hand {hand}"]


def _record_lines(records) -> list[str]:
    """One plain line per registered model (no table: a table cuts ids at 80 columns); ids aligned."""
    width = max(len(r.id) for r in records)
    lines = []
    for r in records:
        m = r.metrics
        val = (f"{m['val_pos_mm']:5.1f} mm {m['val_rot_deg']:4.1f} deg"
               if "val_pos_mm" in m and "val_rot_deg" in m else "not validated")
        lines.append(f"  {r.id:<{width}}  {r.arch:<5} {r.status:<8} {r.epochs_done:>3} ep  {val}  "
                     f"{r.created[:10]}")
    return lines


@models_app.command("show")
def show_model(
    model_id: Annotated[str, typer.Argument(help="Model id.")],
    root: Annotated[str | None, typer.Option("--root", help=_ROOT_HELP)] = None,
) -> None:
    """Print one model's record as JSON."""
    from training.registry import ModelRegistry

    emit_json(ModelRegistry(root).get(model_id).model_dump(mode="json"))


@models_app.command("export")
def export_model(
    model_id: Annotated[str, typer.Argument(help="Model id ('pretrained' = the bundled model).")],
    onnx: Annotated[Path, typer.Option("--onnx", help="Output .onnx file.")],
    root: Annotated[str | None, typer.Option("--root", help=_ROOT_HELP)] = None,
) -> None:
    """Export a model to ONNX (input 'depth' (B, 1, H, W) metres Z-compensated, output 'output')."""
    from training.predictor import export_onnx
    from training.registry import ModelRegistry

    path = export_onnx(model_id, onnx, ModelRegistry(root))
    console.print(f"[green]wrote[/] {path}", highlight=False)


@models_app.command("bundle")
def bundle(
    model_id: Annotated[str, typer.Argument(help="Id of a complete model.")],
    root: Annotated[str | None, typer.Option("--root", help=_ROOT_HELP)] = None,
    folder: Annotated[Path | None, typer.Option(
        "--folder", help="Target folder." + default_note("training/pretrained"))] = None,
) -> None:
    """Make a registered model the bundled default (copies model.pt and record.json)."""
    from training.predictor import bundle_model
    from training.registry import ModelRegistry

    out = bundle_model(model_id, ModelRegistry(root), folder)
    console.print(f"[green]bundled[/] {model_id} into {out}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app``."""
    app.add_typer(models_app, name="models")
