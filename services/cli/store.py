"""`depthgrasp store`: verify, info and preview a sample store (local directory or s3://bucket/prefix).

Thin adapter over ``shared.store``: :func:`shared.store.verify.verify_store`,
:class:`shared.store.reader.SampleStore` and :func:`shared.store.preview.render_preview`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from services.cli.common import console, emit_json, json_option

store_app = typer.Typer(help="Inspect sample stores: verify, info, preview.", no_args_is_help=True)


@store_app.command("verify")
def verify(
    url: Annotated[str, typer.Argument(help="Store URL: a local directory or s3://bucket/prefix.")],
    expect: Annotated[int | None, typer.Option(
        "--expect", help="Fail unless exactly this many samples verify.")] = None,
    as_json: Annotated[bool, json_option("Machine-readable report.")] = False,
    repair: Annotated[bool, typer.Option(
        "--repair", help="Regenerate damaged and missing shards (a store "
                    "made by depthgrasp generate), then verify again.")] = False,
    workers: Annotated[int, typer.Option("--workers", min=1, max=256, help="Processes for --repair.")] = 1,
) -> None:
    """Check every shard is complete, shapes, digests and labels; exit 1 on any problem."""
    from shared.store.verify import verify_store

    report = verify_store(url, expect_samples=expect)
    if repair and not report.ok:
        from services.cli.progress import GenerationProgress
        from shared.generation.local import repair_local

        with GenerationProgress(enabled=not as_json) as bar:
            done = repair_local(url, workers=workers, progress=bar)
        console.print(f"repaired: {len(done['repaired_shards'])} damaged shard(s) "
                      f"{done['repaired_shards']}, {done['generated']} samples regenerated", highlight=False)
        report = verify_store(url, expect_samples=expect)
    if as_json:
        emit_json(report.to_dict())
    else:
        for problem in report.problems[:50]:
            console.print(f"[red]problem:[/] {problem}", highlight=False)
        if len(report.problems) > 50:
            console.print(f"... and {len(report.problems) - 50} more problems")
        status = "[green]OK[/]" if report.ok else "[bold red]FAILED[/]"
        console.print(f"{status} {report.url}: {report.verified_samples}/{report.num_samples} samples "
                      f"verified, {report.complete_shards}/{report.num_shards} shards complete",
                      highlight=False)
    if not report.ok:
        raise typer.Exit(1)


@store_app.command("info")
def info(
    url: Annotated[str, typer.Argument(help="Store URL: a local directory or s3://bucket/prefix.")],
    as_json: Annotated[bool, json_option("Machine-readable summary.")] = False,
) -> None:
    """Print a summary: samples, shards, camera, hand, Phi, objects, arrays."""
    from shared.store.reader import SampleStore

    summary = SampleStore(url).summary()
    if as_json:
        emit_json(summary)
        return
    from rich.console import Console
    from rich.table import Table

    out = Console()
    cam = summary["camera"] or {}
    out.print(f"[bold]{summary['url']}[/]  schema v{summary['schema_version']}", highlight=False)
    out.print(f"samples {summary['complete_samples']}/{summary['num_samples']} complete, "
              f"shards {summary['complete_shards']}/{summary['num_shards']} of {summary['shard_size']}, "
              f"finalized: {summary['finalized']}", highlight=False)
    out.print(f"camera {cam.get('width')}x{cam.get('height')} fx={cam.get('fx', 0):.2f} "
              f"fy={cam.get('fy', 0):.2f} cx={cam.get('cx')} cy={cam.get('cy')}, "
              f"depth unit {summary['depth_unit']} m", highlight=False)
    out.print(f"hand {summary['hand']}, theta {summary['theta']} m, omega {summary['omega']:.4f} rad, "
              f"seed {summary['seed']}", highlight=False)
    table = Table(title=f"{summary['num_objects']} objects")
    for column in ("index", "id", "name", "source"):
        table.add_column(column)
    for o in summary["objects"][:40]:
        table.add_row(str(o["index"]), o["id"], o["name"], o["source"])
    out.print(table)
    if summary["num_objects"] > 40:
        out.print(f"... {summary['num_objects'] - 40} more objects")
    arrays = Table(title="arrays")
    for column in ("name", "shape", "dtype"):
        arrays.add_column(column)
    for name, a in summary["arrays"].items():
        arrays.add_row(name, " x ".join(map(str, a["shape"])), a["dtype"])
    out.print(arrays)


@store_app.command("preview")
def preview(
    url: Annotated[str, typer.Argument(help="Store URL: a local directory or s3://bucket/prefix.")],
    png: Annotated[Path, typer.Option("--png", help="Output PNG file.")],
    count: Annotated[int, typer.Option("--count", min=1, max=256, help="Number of samples drawn.")] = 16,
    seed: Annotated[int, typer.Option("--seed", help="Which random samples are drawn.")] = 0,
) -> None:
    """Write a grid of depth images with their label grasps drawn (like the paper's Fig. 3)."""
    from shared.store.preview import render_preview
    from shared.store.reader import SampleStore

    drawn = render_preview(SampleStore(url), png, count=count, seed=seed)
    console.print(f"wrote {png} ({len(drawn)} samples)", highlight=False)


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app``."""
    app.add_typer(store_app, name="store")
