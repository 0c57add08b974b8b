"""`depthgrasp quality generate|train`: data and training of the grasp-quality network (thin adapter)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from services.cli.common import console, emit_json, fail, json_option

quality_app = typer.Typer(help="The grasp-quality network that ranks candidate grasps.", no_args_is_help=True)


@quality_app.command("generate")
def generate(
    objects: Annotated[str, typer.Option("--objects", help="Training objects: set, glob or id list (never "
                                         "evaluation objects).")],
    out: Annotated[Path, typer.Option("--out", help="Dataset folder (complete parts are kept on rerun).")],
    views_per_object: Annotated[int, typer.Option("--views-per-object", min=1, max=10_000)] = 16,
    candidates_per_view: Annotated[int, typer.Option("--candidates-per-view", min=1, max=1024)] = 32,
    hand: Annotated[str, typer.Option("--hand")] = "panda",
    seed: Annotated[int, typer.Option("--seed")] = 0,
    workers: Annotated[int, typer.Option("--workers", min=1, max=64)] = 1,
    objects_per_part: Annotated[int, typer.Option("--objects-per-part", min=1, max=1000)] = 8,
    candidates: Annotated[str, typer.Option("--candidates", help="grid (cells of the inference grid) or "
                                            "random (random variations).")] = "grid",
    robust_n: Annotated[int, typer.Option("--robust-n", min=0, max=1000, help="Displaced copies per "
                                          "force-closure candidate for its robustness label (0: none).")] = 0,
    source_parts: Annotated[int, typer.Option("--source-parts", min=0, max=64, help="Also label the "
                                              "policy's other grasp sources per view: every face grasp and "
                                              "this many part grasps (0: none).")] = 0,
    as_json: Annotated[bool, json_option("Print the part summaries as JSON.")] = False,
) -> None:
    """Render built-in objects, vary seed grasps and label each candidate on the full mesh."""
    from shared.errors import InvalidInput
    from shared.objects.catalogue import Catalogue
    from training.quality.data import QualityDataConfig, generate_dataset

    if candidates not in ("grid", "random"):
        raise InvalidInput(f"--candidates must be grid or random, got {candidates!r}")
    ids = tuple(e.id for e in Catalogue().select(objects))
    config = QualityDataConfig(objects=ids, views_per_object=views_per_object,
                               candidates_per_view=candidates_per_view, hand=hand, seed=seed,
                               candidates=candidates, robust_n=robust_n, source_parts=source_parts)
    parts = generate_dataset(config, out, workers=workers, objects_per_part=objects_per_part,
                             progress=None if as_json else info_lines)
    if as_json:
        emit_json(parts)


@quality_app.command("primitives")
def primitives(
    count: Annotated[int, typer.Option("--count", min=1, max=100_000, help="Objects to generate.")],
    out: Annotated[Path, typer.Option("--out", help="Folder for the STL files.")],
    seed: Annotated[int, typer.Option("--seed")] = 0,
    prefix: Annotated[str, typer.Option("--prefix", help="Name prefix in the catalogue.")] = "prim",
    kinds: Annotated[str, typer.Option("--kinds", help="Comma-separated shape kinds, drawn in turn: box, "
                                       "cylinder, capsule, ellipsoid (they fit the jaws; the default) or "
                                       "cup, bowl, mug, tool (held by a part) or plate, arc "
                                       "(thin or bent) or slab (packaging-sized box).")
                     ] = "box,cylinder,capsule,ellipsoid",
) -> None:
    """Generate shapes (by default boxes, cylinders, capsules and ellipsoids that fit the jaws); add them as
    training objects."""
    import numpy as np

    from training.quality.primitives import ALL_KINDS, add_primitives

    chosen = tuple(k.strip() for k in kinds.split(",") if k.strip())
    unknown = [k for k in chosen if k not in ALL_KINDS]
    if not chosen or unknown:
        fail(f"--kinds takes some of {', '.join(ALL_KINDS)}; got {kinds!r}")
    ids = add_primitives(count, out, np.random.default_rng(seed), prefix, chosen)
    console.print(f"added {len(ids)} training objects ({ids[0]} ... {ids[-1]})", highlight=False)


@quality_app.command("train")
def train(
    data: Annotated[list[Path], typer.Option("--data", help="Dataset folder(s) from `quality generate`.")],
    out: Annotated[Path, typer.Option("--out", help="Folder for quality.pt and quality.json.")],
    epochs: Annotated[int, typer.Option("--epochs", min=1, max=1000)] = 6,
    batch_size: Annotated[int, typer.Option("--batch-size", min=1, max=8192)] = 256,
    lr: Annotated[float, typer.Option("--lr", min=1e-6, max=1.0)] = 1e-3,
    threads: Annotated[int, typer.Option("--threads", min=1, max=256)] = 2,
    seed: Annotated[int, typer.Option("--seed")] = 0,
    width: Annotated[int, typer.Option("--width", min=4, max=256, help="Channels of the first layer.")] = 16,
    robust_weight: Annotated[float, typer.Option("--robust-weight", min=0.0, max=1.0, help="Target = force "
                                                 "closure x (1 - w + w x robustness label).")] = 0.0,
    init: Annotated[Path | None, typer.Option("--init", help="A quality.pt to fine-tune (same crop and "
                                              "width).")] = None,
    as_json: Annotated[bool, json_option("Print the record as JSON.")] = False,
) -> None:
    """Train the quality network; the split is by object."""
    from training.quality.train import QualityTrainConfig, train_quality

    config = QualityTrainConfig(data=tuple(str(d) for d in data), epochs=epochs, batch_size=batch_size,
                                lr=lr, threads=threads, seed=seed, width=width, robust_weight=robust_weight,
                                init=None if init is None else str(init))
    record = train_quality(config, out, progress=None if as_json else info_lines)
    if as_json:
        emit_json(record)
    else:
        console.print(f"wrote {out} (validation: {record['metrics']})", highlight=False)


def info_lines(done: int, total: int, /, **info: Any) -> None:
    """The :class:`shared.progress.Progress` of ``quality generate`` and ``quality train``: each report's info
    (a part's summary, an epoch's metrics) as one JSON line on stderr."""
    console.print(json.dumps(info), highlight=False)


def register(app: typer.Typer) -> None:
    """Add the ``quality`` command group to ``app``."""
    app.add_typer(quality_app, name="quality")
