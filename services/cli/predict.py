"""`depthgrasp predict DEPTH`: one grasp from a depth image file (same pipeline as ``POST /grasp``)."""

from __future__ import annotations

from pathlib import Path

import typer

from services.cli.common import console, emit_json
from shared.errors import InvalidInput, NotFound


def predict(
    depth: Path = typer.Argument(..., help="16-bit PNG (depth_scale units/m) or float32 .npy (m)."),
    fx: float = typer.Option(None, "--fx", help="Focal length x, pixels."),
    fy: float = typer.Option(None, "--fy", help="Focal length y, pixels."),
    cx: float = typer.Option(None, "--cx", help="Principal point x, pixels."),
    cy: float = typer.Option(None, "--cy", help="Principal point y, pixels."),
    K: str = typer.Option(None, "--K", help="9 numbers, row-major (ROS K), instead of --fx/--fy/--cx/--cy."),
    depth_scale: float = typer.Option(1000.0, "--depth-scale", help="PNG units per metre (1000 = mm)."),
    hand: str = typer.Option(None, "--hand", help="Hand name [default: the model's hand, else panda]."),
    model: str = typer.Option(None, "--model", help="Model id [default: bundled, else newest registered]."),
    table_height: float = typer.Option(None, "--table-height", help="Table surface height, metres."),
    table_transform: str = typer.Option(None, "--table-transform", help="16 numbers, row-major T_table_cam."),
    avpp_method: str = typer.Option("exact", "--avpp", help="AVPP method: exact or iterative."),
    avpp_step: float = typer.Option(0.005, "--avpp-step", help="Iterative AVPP step, metres."),
    no_segment: bool = typer.Option(False, "--no-segment", help="Keep every valid pixel (no clustering)."),
    png: Path = typer.Option(None, "--png", help="Write the depth image with the grasp drawn to this PNG."),
    as_json: bool = typer.Option(False, "--json", help="Print the full result as JSON."),
) -> None:
    """Infer a grasp for the object in DEPTH; prints the pose in the camera optical frame."""
    from shared.inference.pipeline import GraspOptions, resolve_hand
    from training.inference import predict_grasp, set_torch_threads

    if not depth.is_file():
        raise NotFound(f"depth file {depth} does not exist")
    if avpp_method not in ("exact", "iterative"):
        raise InvalidInput(f"--avpp must be exact or iterative, got {avpp_method!r}")
    options = GraspOptions(
        fx=fx, fy=fy, cx=cx, cy=cy, K=K, depth_scale=depth_scale, hand=hand, model=model,
        table_height=table_height, table_transform=table_transform, segment=not no_segment,
        avpp_method=avpp_method, avpp_step=avpp_step,
    )
    set_torch_threads(1)
    result = predict_grasp(depth.read_bytes(), depth.name, options)
    body = result.to_dict()
    if png is not None:
        from shared.inference.visualize import grasp_overlay_png

        png.parent.mkdir(parents=True, exist_ok=True)
        image = grasp_overlay_png(result.depth, result.camera, result.T_cam_gcp, resolve_hand(result.hand))
        png.write_bytes(image)
        body["png"] = str(png)
    if as_json:
        emit_json(body)
        return
    pose = body["pose"]
    fmt = ", ".join
    console.print(f"model {body['model']}  hand {body['hand']}  object pixels {body['object_pixels']}",
                  highlight=False)
    typer.echo(f"position (m)        {fmt(f'{v:+.4f}' for v in pose['position'])}")
    typer.echo(f"quaternion (xyzw)   {fmt(f'{v:+.4f}' for v in pose['quaternion_xyzw'])}")
    typer.echo(f"rpy (rad, {pose['rpy_convention']}) {fmt(f'{v:+.4f}' for v in pose['rpy'])}")
    a = body["avpp"]
    applied = "applied" if a["applied"] else "not needed"
    typer.echo(f"AVPP {a['method']}: {applied}, shift {a['shift_m'] * 1e3:.1f} mm")
    zc, total = body["z_compensation_m"] * 1e3, body["timings_ms"]["total"]
    typer.echo(f"Z-compensation {zc:+.1f} mm, total {total:.1f} ms")
    if png is not None:
        typer.echo(f"wrote {png}")


def register(app: typer.Typer) -> None:
    """Add ``predict`` to ``app``."""
    app.command("predict")(predict)
