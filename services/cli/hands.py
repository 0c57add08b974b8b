"""`depthgrasp hands`: list the known hand models and draw them."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from services.cli.common import emit_json, json_option

hands_app = typer.Typer(help="Hand models (end-effectors): list and draw them.", no_args_is_help=True)


@hands_app.command("list")
def list_cmd(
    as_json: Annotated[bool, json_option("machine-readable output")] = False,
) -> None:
    """List the known hands: fingers, closing joints and the GCP (position + quaternion x-y-z-w)."""
    from shared.hands import list_hands, load_hand

    rows = []
    for name in list_hands():
        s = load_hand(name).summary()
        rows.append(
            {
                "name": s["name"],
                "num_fingers": s["num_fingers"],
                "num_closing_joints": s["num_closing_joints"],
                "gcp": s["gcp"],
                "max_aperture": s["max_aperture"],
                "description": s["description"],
                "source": s["source"],
            }
        )
    if as_json:
        emit_json(rows)
        return
    from rich.console import Console
    from rich.table import Column, Table

    table = Table("fingers", "closing joints", "GCP xyz (m)", "GCP quat xyzw", "aperture (m)")
    table.columns.insert(0, Column("name", no_wrap=True))
    for r in rows:
        table.add_row(
            r["name"],
            str(r["num_fingers"]),
            str(r["num_closing_joints"]),
            " ".join(f"{v:.4g}" for v in r["gcp"]["position"]),
            " ".join(f"{v:.3g}" for v in r["gcp"]["quaternion_xyzw"]),
            f"{r['max_aperture']:.3f}",
        )
    Console().print(table)

@hands_app.command("show")
def show_cmd(
    name: Annotated[str, typer.Argument(help="hand name (see `hands list`) or path to a hand YAML file")],
    png: Annotated[Path | None, typer.Option(
        "--png", help="write a picture of the open and closed hand here")] = None,
    as_json: Annotated[bool, json_option("machine-readable output")] = False,
) -> None:
    """Describe one hand; with --png draw it open and closed with its GCP axes."""
    from shared.hands import load_hand

    hand = load_hand(name)
    summary = hand.summary()
    if png is not None:
        from shared.hands.render import draw_hand_png

        summary["png"] = str(draw_hand_png(hand, png))
    if as_json:
        emit_json(summary)
        return
    typer.echo(f"{summary['name']}: {summary['description']}")
    typer.echo(
        f"  fingers: {summary['num_fingers']}  closing joints: {', '.join(summary['closing_joints'])}"
    )
    if summary["preshape_joints"]:
        typer.echo(f"  preshape joints: {', '.join(summary['preshape_joints'])}")
    typer.echo(f"  contact links: {', '.join(summary['contact_links'])}")
    gcp = summary["gcp"]
    typer.echo(
        f"  GCP in {gcp['link']}: position {gcp['position']} quaternion xyzw {gcp['quaternion_xyzw']}"
    )
    typer.echo(f"  max aperture: {summary['max_aperture']:.4f} m")
    if png is not None:
        typer.echo(f"  picture: {summary['png']}")


def register(app: typer.Typer) -> None:
    """Add the ``hands`` command group to ``app``."""
    app.add_typer(hands_app, name="hands")
