"""`depthgrasp datasets create|list|show|cancel|delete`: a client of the API's ``/datasets``.

``--api`` (``DEPTHGRASP_API_URL``, default http://127.0.0.1:8000) and ``--api-key`` (``DEPTHGRASP_API_KEY``).
``show --follow`` draws a live progress bar until the run ends. :func:`follow` is also used by
``depthgrasp generate --enqueue``.
"""

from __future__ import annotations

import time

import typer

from services.cli.common import console, emit_json, fail

datasets_app = typer.Typer(help="Generation runs on the service (POST /datasets).", no_args_is_help=True)

API = typer.Option("http://127.0.0.1:8000", "--api", envvar="DEPTHGRASP_API_URL", help="API base URL.")
KEY = typer.Option(None, "--api-key", envvar="DEPTHGRASP_API_KEY", help="X-API-Key for mutating calls.")
TERMINAL = ("done", "failed", "cancelled")


def _client(api: str, key: str | None):
    import httpx

    return httpx.Client(base_url=api.rstrip("/"), headers={"X-API-Key": key} if key else {}, timeout=30)


def _call(client, method: str, path: str, **kw) -> dict:
    import httpx

    try:
        r = client.request(method, path, **kw)
    except httpx.HTTPError as exc:
        fail(f"cannot reach the API at {client.base_url}: {exc}")
    if r.status_code >= 400:
        try:
            err = r.json()["error"]
            message = f"{err['message']} ({err['code']}, HTTP {r.status_code})"
        except (ValueError, KeyError, TypeError):
            message = f"HTTP {r.status_code}: {r.text[:300]}"
        fail(message, code=2 if r.status_code < 500 else 1)
    return r.json()


def _line(run: dict) -> str:
    p = run["progress"]
    rate = f", {p['samples_per_s']:.0f} samples/s" if p.get("samples_per_s") else ""
    return (f"{run['id']}  {run['status']:<10} objects {p['objects_planned']}/{p['objects_total']}  "
            f"shards {p['shards_done']}/{p['shards_total']}  samples {p['samples_written']}/"
            f"{p['samples_total']}{rate}  {run['store']}")


def follow(get, interval_s: float = 1.0, quiet: bool = False) -> dict:
    """Poll ``get()`` (a run as ``GET /datasets/{id}`` returns it) until it ends, with a progress bar."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    run = get()
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("samples"),
                  TextColumn("{task.fields[rate]}"), TimeElapsedColumn(), console=console,
                  disable=quiet) as bar:
        task = bar.add_task(run["status"], total=run["progress"]["samples_total"] or None, rate="")
        while True:
            p = run["progress"]
            rate = f"{p['samples_per_s']:.0f}/s ETA {p['eta_s']:.0f} s" if p.get("samples_per_s") and \
                p.get("eta_s") is not None else ""
            bar.update(task, description=f"{run['status']} (objects {p['objects_planned']}/"
                       f"{p['objects_total']})", total=p["samples_total"] or None,
                       completed=p["samples_written"], rate=rate)
            if run["status"] in TERMINAL:
                return run
            time.sleep(interval_s)
            run = get()


@datasets_app.command("create")
def create(
    objects: str = typer.Option(..., "--objects", help="Set name, glob, split or comma list of ids/names."),
    samples_per_object: int = typer.Option(..., "--samples-per-object", min=1),
    hand: str = typer.Option("panda", "--hand", help="Hand name."),
    planner: str = typer.Option("approach", "--planner"),
    grasps_per_object: int = typer.Option(250, "--grasps-per-object", min=1),
    seed: int = typer.Option(0, "--seed", min=0),
    shard_size: int = typer.Option(512, "--shard-size", min=1, max=65536),
    renderer: str = typer.Option("pybullet", "--renderer"),
    k_best: int = typer.Option(1, "--k-best", min=1, max=64),
    noise: bool = typer.Option(False, "--noise/--no-noise"),
    table: bool = typer.Option(False, "--table/--no-table"),
    store: str = typer.Option(None, "--store", help="Store URL (default: a new store under the store root)."),
    follow_run: bool = typer.Option(False, "--follow", help="Follow the run until it ends."),
    as_json: bool = typer.Option(False, "--json"),
    api: str = API,
    api_key: str = KEY,
) -> None:
    """Launch a generation run (POST /datasets)."""
    body = {"objects": objects, "samples_per_object": samples_per_object, "hand": hand, "planner": planner,
            "grasps_per_object": grasps_per_object, "seed": seed, "shard_size": shard_size,
            "renderer": renderer, "k_best": k_best, "noise": noise, "table": table}
    if store:
        body["store"] = store
    with _client(api, api_key) as client:
        created = _call(client, "POST", "/datasets", json=body)
        if follow_run:
            created = follow(lambda: _call(client, "GET", f"/datasets/{created['id']}"), quiet=as_json)
    if as_json:
        emit_json(created)
    else:
        console.print(_line(created) if "progress" in created else
                      f"queued {created['id']} -> {created['store']}", highlight=False)
    if follow_run and created["status"] != "done":
        raise typer.Exit(1)


@datasets_app.command("list")
def list_(offset: int = typer.Option(0, "--offset", min=0),
          limit: int = typer.Option(20, "--limit", min=1, max=200),
          as_json: bool = typer.Option(False, "--json"), api: str = API, api_key: str = KEY) -> None:
    """Runs, newest first (GET /datasets)."""
    with _client(api, api_key) as client:
        page = _call(client, "GET", "/datasets", params={"offset": offset, "limit": limit})
    if as_json:
        emit_json(page)
        return
    for run in page["items"]:
        typer.echo(_line(run))
    console.print(f"{len(page['items'])} of {page['total']} runs", highlight=False)


@datasets_app.command("show")
def show(run_id: str = typer.Argument(...), follow_run: bool = typer.Option(False, "--follow", "-f",
         help="Live progress bar until the run ends."), as_json: bool = typer.Option(False, "--json"),
         api: str = API, api_key: str = KEY) -> None:
    """Status, progress and errors of one run (GET /datasets/ID)."""
    with _client(api, api_key) as client:
        get = lambda: _call(client, "GET", f"/datasets/{run_id}")  # noqa: E731
        run = follow(get, quiet=as_json) if follow_run else get()
    if as_json:
        emit_json(run)
    else:
        typer.echo(_line(run))
        for err in run["errors"]:
            console.print(f"[red]error[/] in {err['task']} (item {err['item']}): {err['message']}",
                          highlight=False)
    if follow_run and run["status"] != "done":
        raise typer.Exit(1)


@datasets_app.command("cancel")
def cancel(run_id: str = typer.Argument(...), api: str = API, api_key: str = KEY) -> None:
    """Stop a run (POST /datasets/ID/cancel); its store is kept."""
    with _client(api, api_key) as client:
        typer.echo(_line(_call(client, "POST", f"/datasets/{run_id}/cancel")))


@datasets_app.command("delete")
def delete(run_id: str = typer.Argument(...), yes: bool = typer.Option(False, "--yes", help="Confirm."),
           api: str = API, api_key: str = KEY) -> None:
    """Delete an ended run's store (DELETE /datasets/ID; only a store the run created)."""
    if not yes:
        fail(f"deleting the store of {run_id} needs --yes")
    with _client(api, api_key) as client:
        out = _call(client, "DELETE", f"/datasets/{run_id}", json={"confirm": run_id})
    console.print(f"deleted {out['store']}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add the ``datasets`` group to ``app``."""
    app.add_typer(datasets_app, name="datasets")


def enqueue_and_follow(spec, store: str, as_json: bool = False, wait: bool = True) -> dict:
    """``depthgrasp generate --enqueue``: submit ``spec`` through the broker (no API needed) and follow it.

    While it waits, this process is the run's coordinator (it sends lost tasks again); workers
    (``depthgrasp worker``) do the planning and rendering.
    """
    from services.api.runs_backend import build_backend
    from shared.generation.runs_control import run_view, submit_run
    from shared.generation.runs_reconcile import reconcile_run

    backend = build_backend()
    record = submit_run(backend.runs, spec, backend.settings.stores(), store=store, send=backend.send)
    if not as_json:
        console.print(f"queued {record.id} -> {record.store} (workers: depthgrasp worker)", highlight=False)
    if not wait:
        return run_view(backend.runs, record.id).model_dump(mode="json")
    last = [time.monotonic()]

    def get() -> dict:
        if time.monotonic() - last[0] > backend.settings.reconcile_interval_s:
            reconcile_run(backend.runs, record.id, backend.send, backend.settings.stale_after_s,
                          lease_s=backend.settings.lease_s)
            last[0] = time.monotonic()
        return run_view(backend.runs, record.id).model_dump(mode="json")

    return follow(get, quiet=as_json)
