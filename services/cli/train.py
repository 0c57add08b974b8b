"""`depthgrasp train`: train a grasp network on sample stores (thin adapter over ``training.train.train``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from services.cli.common import ProgressOption, console, default_note, emit_json, json_option
from training.config import TrainConfig


def _load_config_file(path: Path) -> dict:
    from shared.errors import InvalidInput, NotFound

    if not path.is_file():
        raise NotFound(f"config file {path} does not exist")
    text = path.read_text()
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except (ValueError, ImportError) as exc:
        raise InvalidInput(f"cannot parse config file {path}: {exc}") from None
    if not isinstance(data, dict):
        raise InvalidInput(f"config file {path} must hold a mapping of TrainConfig fields")
    return data


def _default(name: str) -> str:
    """The help text's default of TrainConfig field ``name`` (the one place the defaults live)."""
    return default_note(TrainConfig.model_fields[name].default)


def _field(flag: str, text: str, field: str | None = None) -> Any:
    """The option ``flag`` of a TrainConfig field: ``text`` and the field's default (given here as None,
    so that a --config file's value stands unless the option is given)."""
    return typer.Option(flag, help=text + (_default(field) if field else ""))


_WRAP_DEFAULT = TrainConfig.model_fields["wrap_angles"].default


def train(
    data: Annotated[str | None, _field(
        "--data", "Sample store URL(s), comma separated (local or s3://); "
        "required here or in --config.")] = None,
    arch: Annotated[str | None, _field("--arch", "Network: paper or lite.", "arch")] = None,
    epochs: Annotated[int | None, _field("--epochs", "Number of epochs.", "epochs")] = None,
    batch_size: Annotated[int | None, _field("--batch-size", "Batch size.", "batch_size")] = None,
    out: Annotated[str | None, _field(
        "--out", "Model registry root (folder or s3:// URL)."
        + default_note("DEPTHGRASP_HOME/models"))] = None,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue --model-id (or the newest unfinished run).")] = False,
    model_id: Annotated[str | None, _field(
        "--model-id", "Id of the new run, or of the run to resume." + default_note("a generated id"))] = None,
    device: Annotated[str | None, _field("--device", "auto, cpu or cuda.", "device")] = None,
    seed: Annotated[int | None, _field(
        "--seed", "Seed of initialisation, shuffle and noise.", "seed")] = None,
    workers: Annotated[int | None, _field("--workers", "DataLoader worker processes.", "workers")] = None,
    threads: Annotated[int | None, _field(
        "--threads", "torch CPU threads." + default_note("torch's choice"))] = None,
    lr: Annotated[float | None, _field("--lr", "Adam learning rate.", "lr")] = None,
    rotation: Annotated[str | None, _field(
        "--rotation", "rpy (paper) or 6d (Zhou et al. 2019, geodesic).", "rotation")] = None,
    wrap_angles: Annotated[bool | None, _field(
        "--wrap-angles/--no-wrap-angles",
        "Wrap rpy differences." + default_note("wrap-angles" if _WRAP_DEFAULT else "no-wrap-angles"))] = None,
    val_fraction: Annotated[float | None, _field(
        "--val-fraction", "Share of objects held out.", "val_fraction")] = None,
    position: Annotated[str | None, _field(
        "--position", "Position target: camera (paper) or centroid (relative to the object points).",
        "position")] = None,
    jaw_symmetric: Annotated[bool | None, _field(
        "--jaw-symmetric/--no-jaw-symmetric",
        "Rotation loss to the nearer jaw flip of the label (needs --rotation 6d)."
        + default_note("no-jaw-symmetric"))] = None,
    noise: Annotated[bool | None, _field(
        "--noise/--no-noise", "Sensor-noise augmentation of training." + default_note("no-noise"))] = None,
    config: Annotated[Path | None, typer.Option(
        "--config", help="JSON or YAML file of TrainConfig fields (options given here override it).")] = None,
    as_json: Annotated[bool, json_option("Print the result as JSON.")] = False,
    progress: ProgressOption = True,
) -> None:
    """Train a network, validate every epoch, checkpoint every epoch, register the model."""
    from training.train import train as run_train

    given = {"data": data, "arch": arch, "epochs": epochs, "batch_size": batch_size, "out": out,
             "model_id": model_id, "device": device, "seed": seed, "workers": workers, "threads": threads,
             "lr": lr, "rotation": rotation, "wrap_angles": wrap_angles, "val_fraction": val_fraction,
             "position": position, "jaw_symmetric": jaw_symmetric}
    cfg = _train_config(config, given, resume, noise)
    with _ProgressView(progress and not as_json) as view:
        result = run_train(cfg, progress=view)
    _report(result, as_json)


def _train_config(config_file: Path | None, given: dict[str, Any], resume: bool,
                  noise: bool | None) -> TrainConfig:
    """The run's config: the fields of ``config_file`` (if any), overridden by the options given."""
    from shared.errors import InvalidInput
    from training.config import AugmentConfig

    fields = _load_config_file(config_file) if config_file is not None else {}
    fields.update({k: v for k, v in given.items() if v is not None})
    if resume:
        fields["resume"] = True
    if noise is not None:
        fields["noise"] = AugmentConfig().model_dump() if noise else None
    if "data" not in fields:
        raise InvalidInput("--data is required (one or more sample store URLs, comma separated)")
    return TrainConfig.build(**fields)


def _report(result: Any, as_json: bool) -> None:
    """Print the registered model (JSON: id, root, metrics, record; else a line and the validation)."""
    if as_json:
        emit_json({"model_id": result.model_id, "root": result.root, "metrics": result.metrics,
                   "record": result.record.model_dump(mode="json")})
        return
    m = result.metrics
    console.print(f"[green]done[/] model {result.model_id} in {result.root}", highlight=False)
    if "val_pos_mm" in m:
        console.print(
            f"validation: position {m['val_pos_mm']:.1f} mm (mean grasp: "
            f"{m.get('baseline_pos_mm', float('nan')):.1f} mm), rotation {m['val_rot_deg']:.1f} deg "
            f"(mean grasp: {m.get('baseline_rot_deg', float('nan')):.1f} deg)",
            highlight=False,
        )


class _ProgressView:
    """A rich progress bar over the reports of ``training.train.train`` (a :class:`shared.progress.Progress`:
    epoch, step, loss, samples/s)."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.bar = None
        self.task = None

    def __enter__(self):
        if self.enabled:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[info]}"),
                TimeRemainingColumn(),
                console=console,
            )
            self.bar.__enter__()
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)
        return False

    def __call__(self, done: int, total: int, /, **event: Any) -> None:
        if self.bar is None:
            return
        kind = event.get("stage")
        if kind == "start":
            self.epochs = event["epochs"]
            self.steps = event["steps"]
            self.bar.console.print(
                f"training {event['model_id']} on {event['device']}: "
                f"{event['train_samples']} train / {event['val_samples']} val samples"
                + (f", resuming after epoch {event['start_epoch']}" if event["start_epoch"] else ""),
                highlight=False,
            )
            self.task = self.bar.add_task(
                f"epoch {event['start_epoch'] + 1}/{self.epochs}", total=self.steps, info=""
            )
        elif kind == "step":
            self.bar.update(
                self.task,
                completed=event["step"],
                description=f"epoch {event['epoch']}/{self.epochs}",
                info=f"loss {event['loss']:.3f}  {event['samples_per_s']:.0f} samples/s",
            )
        elif kind == "epoch":
            e = int(event["epoch"])
            msg = f"epoch {e}/{self.epochs}: train loss {event['train_loss']:.3f}"
            if "val_pos_mm" in event:
                msg += (
                    f", val loss {event['val_loss']:.3f}, position {event['val_pos_mm']:.1f} mm, "
                    f"rotation {event['val_rot_deg']:.1f} deg"
                )
            self.bar.console.print(msg, highlight=False)
            self.bar.reset(
                self.task, total=self.steps, description=f"epoch {min(e + 1, self.epochs)}/{self.epochs}"
            )


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app``."""
    app.command("train")(train)
