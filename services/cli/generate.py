"""`depthgrasp generate`: render a training dataset on this machine with K processes.

Thin adapter over :func:`shared.generation.local.generate_local`; the same command after an interruption
resumes (only missing shards are generated).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

import typer

from services.cli.common import ProgressOption, console, emit_json, json_option

if TYPE_CHECKING:
    from shared.generation.spec import DatasetSpec


def generate(
    objects: Annotated[str, typer.Option(
        "--objects", help="Set name, glob, split, folder or comma list of ids.")],
    samples_per_object: Annotated[int, typer.Option(
        "--samples-per-object", min=1, help="Samples per object.")],
    out: Annotated[str, typer.Option("--out", help="Store URL: a local directory or s3://bucket/prefix.")],
    hand: Annotated[str, typer.Option("--hand", help="Hand name or hand YAML file.")] = "panda",
    workers: Annotated[int, typer.Option("--workers", min=1, max=256, help="Local worker processes.")] = 1,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Dataset seed (planning and sampling).")] = 0,
    shard_size: Annotated[int, typer.Option(
        "--shard-size", min=1, max=65536, help="Samples per shard.")] = 512,
    planner: Annotated[str, typer.Option("--planner", help="Grasp planner name.")] = "approach",
    grasps_per_object: Annotated[int, typer.Option(
        "--grasps-per-object", min=1, help="Planned grasps/object.")] = 250,
    renderer: Annotated[str, typer.Option("--renderer", help="pybullet (default) or raycast.")] = "pybullet",
    distance: Annotated[float, typer.Option("--distance", min=0.05, help="Mean object distance (m).")] = 0.42,
    distance_range: Annotated[float, typer.Option(
        "--distance-range", min=0.0, help="Distance +- range (m).")] = 0.05,
    k_best: Annotated[int, typer.Option("--k-best", min=1, max=64, help="Also store the k best grasps.")] = 1,
    noise: Annotated[bool, typer.Option(
        "--noise/--no-noise", help="Kinect-like axial noise, 1 mm steps, "
                              "1% dropout, 30% edge dropout.")] = False,
    table: Annotated[bool, typer.Option(
        "--table/--no-table", help="Render a table plane under the object.")] = False,
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="Replace a sample store made from another spec "
                       "(only a depthgrasp store: any other folder is refused).")] = False,
    as_json: Annotated[bool, json_option("Print the run summary as JSON.")] = False,
    progress: ProgressOption = True,
    enqueue: Annotated[bool, typer.Option(
        "--enqueue", help="Submit through the broker to `depthgrasp worker`s "
                     "(DEPTHGRASP_BROKER_URL, or the embedded one) instead of the local pool.")] = False,
) -> None:
    """Generate (or resume) a dataset: plan grasps once per object, render, label, write shards."""
    from shared.generation.spec import spec_from_options

    spec = spec_from_options(objects, samples_per_object, hand=hand, planner=planner,
                             grasps_per_object=grasps_per_object, seed=seed, shard_size=shard_size,
                             renderer=renderer, distance=distance, distance_range=distance_range,
                             k_best=k_best, noise=noise, table=table)
    if enqueue:
        _enqueue(spec, out, as_json)
    else:
        _generate_here(spec, out, workers, overwrite, as_json, progress)


def _enqueue(spec: DatasetSpec, out: str, as_json: bool) -> None:
    """``--enqueue``: the run goes through the broker to ``depthgrasp worker``s; exit 1 unless done."""
    from services.cli.datasets import enqueue_and_follow

    run = enqueue_and_follow(spec, out, as_json=as_json)
    if as_json:
        emit_json(run)
    if run["status"] != "done":
        raise typer.Exit(1)


def _generate_here(spec: DatasetSpec, out: str, workers: int, overwrite: bool, as_json: bool,
                   progress: bool) -> None:
    """Generate with a local pool of ``workers`` processes; print the summary (SIGTERM: exit 128 + signal)."""
    from services.cli.progress import GenerationProgress
    from shared.generation.local import GenerationInterrupted, generate_local

    try:
        with GenerationProgress(enabled=progress and not as_json) as bar:
            summary = generate_local(spec, out, workers=workers, progress=bar, overwrite=overwrite)
    except GenerationInterrupted as exc:  # SIGTERM / SIGHUP: workers are stopped; rerun to resume
        console.print(f"[bold red]stopped:[/] {exc}; rerun the same command to resume", highlight=False)
        raise typer.Exit(128 + exc.signum) from None
    if as_json:
        emit_json(summary)
    else:
        rate = summary["samples_per_s"]
        console.print(f"[green]done[/] {summary['url']}: {summary['num_samples']} samples in "
                      f"{summary['num_shards']} shards ({summary['generated']} generated now"
                      + (f", {rate:.0f} samples/s" if rate else "") + ")", highlight=False)
    if summary["repaired_shards"]:
        console.print(f"[yellow]regenerated damaged shards[/] {summary['repaired_shards']} (their data did "
                      "not match the digest written with it)", highlight=False)


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app``."""
    app.command("generate")(generate)
