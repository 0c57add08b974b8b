"""`depthgrasp objects`: list, add, show and remove catalogue objects.

Thin adapter over :class:`shared.objects.catalogue.Catalogue`; every command has ``--json``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from services.cli.common import emit_json, json_option

objects_app = typer.Typer(help="The object catalogue: built-in training objects and your own meshes.",
                          no_args_is_help=True)


def _catalogue():
    from shared.objects.catalogue import Catalogue

    return Catalogue()


def _entry_dict(entry) -> dict:
    return entry.model_dump(mode="json")


def _stdout():
    from rich.console import Console

    return Console()


@objects_app.command("list")
def list_objects(
    set_: Annotated[str, typer.Option(
        "--set", help="Selection: id, name, glob, split, folder or comma list.")] = "all",
    as_json: Annotated[bool, json_option("Machine-readable output (a JSON list of entries).")] = False,
) -> None:
    """List catalogue objects (no mesh is loaded)."""
    entries = _catalogue().select(set_)
    if as_json:
        emit_json([_entry_dict(e) for e in entries])
        return
    from rich import box
    from rich.table import Table

    table = Table(title=f"{len(entries)} objects ({set_})", box=box.SIMPLE_HEAD, pad_edge=False)
    for column in ("id", "name", "source", "split", "scale", "file"):  # ids never cut; name and file fold
        table.add_column(column, no_wrap=column not in ("name", "file"), overflow="fold")
    for e in entries:
        table.add_row(e.id, e.name, e.source, e.split, f"{e.scale:g}", e.path.name)
    _stdout().print(table)


def _model_dict(model, entry=None, seconds: float | None = None) -> dict:
    data = model.summary()
    if entry is not None:
        data["path"] = str(entry.path)
        data["scale"] = entry.scale
        if entry.origin:
            data["origin"] = entry.origin
    if seconds is not None:
        data["seconds"] = round(seconds, 4)
    return data


def _print_model(data: dict, title: str) -> None:
    from rich.table import Table

    mass = data["mass"]
    table = Table(title=title, show_header=False)
    table.add_column("field")
    table.add_column("value")
    rows = [
        ("id", data["id"]),
        ("name", data["name"]),
        ("source / split", f"{data['source']} / {data['split']}"),
        ("file", data.get("path", "")),
        ("extents (m)", " x ".join(f"{v:.4f}" for v in data["extents"])),
        ("faces / vertices", f"{data['faces']} / {data['vertices']}"),
        ("watertight", "yes" if data["watertight"] else "NO (mass properties of the convex hull)"),
        ("volume", f"{mass['volume'] * 1e6:.2f} cm^3"),
        ("centre of mass (m)", " ".join(f"{v:+.4f}" for v in mass["center_of_mass"])),
        ("max radius (m)", f"{mass['max_radius']:.4f}"),
        ("principal moments", " ".join(f"{v:.3e}" for v in mass["principal_moments"]) + " (density 1)"),
        ("principal axes", "\n".join(
            "[" + " ".join(f"{mass['principal_axes'][r][c]:+.3f}" for r in range(3)) + "]" for c in range(3)
        )),
    ]
    report = data.get("report", {})
    cleaning = {k: report[k] for k in (
        "vertices_merged", "degenerate_faces_removed", "duplicate_faces_removed", "fragments_removed",
        "bodies", "bodies_unioned", "bodies_with_holes_filled") if report.get(k)}
    if cleaning:
        rows.append(("import cleaning", ", ".join(f"{k}={v}" for k, v in cleaning.items())))
    if "seconds" in data:
        rows.append(("time", f"{data['seconds'] * 1000:.0f} ms"))
    for key, value in rows:
        table.add_row(key, str(value))
    _stdout().print(table)


@objects_app.command("add")
def add_object(
    path: Annotated[Path, typer.Argument(help="Mesh file: OBJ, STL, PLY or a single-body URDF.")],
    name: Annotated[str | None, typer.Option("--name", help="Object name (default: the file name).")] = None,
    scale: Annotated[float, typer.Option(
        "--scale", help="Factor to metres, e.g. 0.001 for a millimetre mesh.")] = 1.0,
    split: Annotated[str, typer.Option("--split", help="Split label: train, test or your own.")] = "user",
    as_json: Annotated[bool, json_option("Machine-readable output.")] = False,
) -> None:
    """Import a mesh into the catalogue (nothing is added when the import fails)."""
    import shared.objects.mesh_import  # noqa: F401  (imports trimesh outside the timed import)

    catalogue = _catalogue()
    start = time.perf_counter()
    entry = catalogue.add(path, name=name, scale=scale, split=split)
    seconds = time.perf_counter() - start
    data = _model_dict(catalogue.load(entry), entry, seconds)
    if as_json:
        emit_json(data)
    else:
        _print_model(data, f"added {entry.id}")


@objects_app.command("show")
def show_object(
    object_id: Annotated[str, typer.Argument(metavar="ID", help="Object id or name.")],
    as_json: Annotated[bool, json_option("Machine-readable output.")] = False,
) -> None:
    """Mass properties, extents, faces and watertightness of one object."""
    import shared.objects.mesh_import  # noqa: F401  (imports trimesh outside the timed load)

    catalogue = _catalogue()
    entry = catalogue.get(object_id)
    start = time.perf_counter()
    model = catalogue.load(entry)
    data = _model_dict(model, entry, time.perf_counter() - start)
    if as_json:
        emit_json(data)
    else:
        _print_model(data, entry.id)


@objects_app.command("remove")
def remove_object(
    object_id: Annotated[str, typer.Argument(metavar="ID", help="Id or name of a user-added object.")],
    as_json: Annotated[bool, json_option("Machine-readable output.")] = False,
) -> None:
    """Remove a user-added object (built-ins cannot be removed)."""
    entry = _catalogue().remove(object_id)
    if as_json:
        emit_json({"removed": _entry_dict(entry)})
    else:
        _stdout().print(f"removed {entry.id}")


def register(app: typer.Typer) -> None:
    """Add the ``objects`` command group to ``app``."""
    app.add_typer(objects_app, name="objects")
