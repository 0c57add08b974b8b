"""`depthgrasp plan OBJECT`: plan force-closure grasps of one object for one hand.

Thin adapter over :func:`shared.grasping.cache.planned_grasps` (cached under DEPTHGRASP_HOME) and
:func:`shared.grasping.plot.plot_grasps`.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer

from services.cli.common import ProgressOption, console


def load_object(spec: str):
    """An ``ObjectModel`` from a catalogue id / name or a mesh file path."""
    from shared.errors import InvalidInput
    from shared.objects.catalogue import Catalogue

    catalogue = Catalogue()
    entries = catalogue.select(spec)
    if len(entries) != 1:
        raise InvalidInput(f"{spec!r} selects {len(entries)} objects; plan takes exactly one")
    return catalogue.load(entries[0])


def plan_payload(obj, hand, grasps) -> dict:
    """The ``--out`` JSON: object, hand and the grasps (pose 4x4, quality, force_closure, contacts)."""
    return {
        "object": obj.id,
        "hand": hand.name,
        "grasps": [
            {
                "pose": g.to_dict()["pose"],
                "quality": g.quality,
                "quality_normalized": g.quality_normalized,
                "force_closure": g.force_closure,
                "contacts": g.contacts.to_list(),
                "meta": g.meta,
            }
            for g in grasps
        ],
    }


def plan(
    object_: Annotated[str, typer.Argument(metavar="OBJECT", help="Catalogue id or name, or a mesh file.")],
    hand: Annotated[str, typer.Option("--hand", help="Hand name or hand file.")] = "panda",
    planner: Annotated[str, typer.Option("--planner", help="approach | antipodal")] = "approach",
    count: Annotated[int, typer.Option("--count", help="Number of force-closure grasps wanted.")] = 250,
    seed: Annotated[int, typer.Option("--seed", help="Random seed.")] = 0,
    out: Annotated[Path | None, typer.Option("--out", help="Write the grasps as JSON here.")] = None,
    png: Annotated[Path | None, typer.Option(
        "--png", help="Write a picture of the grasps here (the hand "
                 "drawn at the best few, a dot and approach line at every grasp).")] = None,
    progress: ProgressOption = True,
) -> None:
    """Plan force-closure grasps of OBJECT (cached per object, hand, planner, count, seed)."""
    from services.cli.progress import CountProgress
    from shared.errors import InvalidInput
    from shared.grasping.cache import planned_grasps
    from shared.hands import load_hand

    if count <= 0:
        raise InvalidInput(f"--count must be positive, got {count}")
    t0 = time.perf_counter()
    h = load_hand(hand)
    obj = load_object(object_)
    with CountProgress(f"planning {obj.id}", "grasps", enabled=progress, transient=True) as bar:
        grasps = planned_grasps(obj, h, planner=planner, count=count, seed=seed, progress=bar)
    seconds = time.perf_counter() - t0
    payload = plan_payload(obj, h, grasps)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(payload, indent=1))
    if png is not None:
        from shared.grasping.plot import plot_grasps

        plot_grasps(obj, grasps, png, title=f"{obj.name}, {h.name}, {planner}: {len(grasps)} grasps",
                    hand=h)
    q = [g.quality_normalized for g in grasps]
    console.print(
        f"{obj.id}: {len(grasps)} force-closure grasps for {h.name} ({planner}) in {seconds:.1f} s"
        + (f", mean normalised quality {sum(q) / len(q):.3f}" if q else ""),
        highlight=False,
    )
    if out is None:
        typer.echo(json.dumps({"object": obj.id, "hand": h.name, "planner": planner,
                               "grasps": len(grasps), "seconds": round(seconds, 2)}))


def register(app: typer.Typer) -> None:
    """Add ``plan`` to ``app``."""
    app.command("plan")(plan)
