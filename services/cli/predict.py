"""`depthgrasp predict DEPTH`: one grasp from a depth image file (same pipeline as ``POST /grasp``).

The option help comes from :class:`shared.inference.options.GraspOptions`, the one definition of a
request's fields (the API's form reads the same model).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape

from services.cli.common import console, emit_json, json_option
from shared.errors import InvalidInput, NotFound
from shared.inference.options import GraspOptions


def _help(name: str) -> str:
    text = GraspOptions.model_fields[name].description or ""
    first = text.split(" ", 1)[0].rstrip(",")
    return (text[:1].upper() + text[1:] if len(first) > 2 else text) + "."


def predict(
    depth: Annotated[Path, typer.Argument(help="16-bit PNG (depth_scale units/m) or float32 .npy (m).")],
    fx: Annotated[float | None, typer.Option("--fx", help=_help("fx"))] = None,
    fy: Annotated[float | None, typer.Option("--fy", help=_help("fy"))] = None,
    cx: Annotated[float | None, typer.Option("--cx", help=_help("cx"))] = None,
    cy: Annotated[float | None, typer.Option("--cy", help=_help("cy"))] = None,
    K: Annotated[str | None, typer.Option("--K", help=_help("K"))] = None,
    camera: Annotated[Path | None, typer.Option(
        "--camera", help="Camera file instead of --fx/--fy/--cx/--cy or --K: ROS CameraInfo or calibration "
        "YAML/JSON, or a RealSense intrinsics JSON.")] = None,
    depth_scale: Annotated[float, typer.Option("--depth-scale", help=_help("depth_scale"))] = 1000.0,
    hand: Annotated[str | None, typer.Option("--hand", help=_help("hand"))] = None,
    model: Annotated[str | None, typer.Option("--model", help=_help("model"))] = None,
    table_height: Annotated[float | None, typer.Option("--table-height", help=_help("table_height"))] = None,
    table_transform: Annotated[str | None, typer.Option(
        "--table-transform", help=_help("table_transform"))] = None,
    roi: Annotated[str | None, typer.Option("--roi", help=_help("roi"))] = None,
    seed_pixel: Annotated[str | None, typer.Option("--seed-pixel", help=_help("seed_pixel"))] = None,
    no_plane: Annotated[bool, typer.Option(
        "--no-plane-removal", help="Do not fit and remove a support plane.")] = False,
    avpp_method: Annotated[str, typer.Option("--avpp", help="AVPP method: exact or iterative.")] = "exact",
    avpp_step: Annotated[float, typer.Option("--avpp-step", help=_help("avpp_step"))] = 0.005,
    no_segment: Annotated[bool, typer.Option(
        "--no-segment", help="Keep every valid pixel (no segmentation).")] = False,
    png: Annotated[Path | None, typer.Option(
        "--png",
        help="Write the depth image with the grasp drawn to this PNG (colour-mapped, 8-bit).")] = None,
    as_json: Annotated[bool, json_option("Print the full result as JSON.")] = False,
) -> None:
    """Infer a grasp for the object in DEPTH; prints the pose in the camera optical frame."""
    from shared.inference.camera_file import parse_camera_file
    from training.inference import predict_grasp, set_torch_threads

    if not depth.is_file():
        raise NotFound(f"depth file {depth} does not exist")
    if camera is not None and not camera.is_file():
        raise NotFound(f"camera file {camera} does not exist")
    if avpp_method not in ("exact", "iterative"):
        raise InvalidInput(f"--avpp must be exact or iterative, got {avpp_method!r}")
    options = GraspOptions.build(
        fx=fx, fy=fy, cx=cx, cy=cy, K=K, depth_scale=depth_scale, hand=hand, model=model,
        table_height=table_height, table_transform=table_transform, segment=not no_segment,
        plane_removal=not no_plane, roi=roi, seed_pixel=seed_pixel, avpp_method=avpp_method,
        avpp_step=avpp_step,
    )
    cam, warnings = (None, []) if camera is None else parse_camera_file(camera.read_bytes())
    set_torch_threads(1)
    result = predict_grasp(depth.read_bytes(), depth.name, options, camera_file=cam)
    body = result.to_dict()
    body["warnings"] = warnings + body["warnings"]
    if png is not None:
        body["png"] = str(_write_overlay(result, png))
    if as_json:
        emit_json(body)
        return
    _print(body, png)


def _write_overlay(result: Any, png: Path) -> Path:
    """``--png``: the depth image colour-mapped with the grasp (and the support plane) drawn."""
    from shared.inference.pipeline import resolve_hand
    from shared.inference.visualize import grasp_overlay_png

    png.parent.mkdir(parents=True, exist_ok=True)
    image = grasp_overlay_png(result.depth, result.camera, result.T_cam_gcp, resolve_hand(result.hand),
                              plane=None if result.segmentation is None else result.segmentation.plane,
                              object_depth=result.object_depth)
    png.write_bytes(image)
    return png


def _print(body: dict, png: Path | None) -> None:
    pose, cam = body["pose"], body["camera"]
    fmt = ", ".join
    console.print(f"model {body['model']}  hand {body['hand']}  object pixels {body['object_pixels']}",
                  highlight=False)
    typer.echo(f"camera {cam['width']} x {cam['height']}  fx {cam['fx']:.2f}  fy {cam['fy']:.2f}  "
               f"cx {cam['cx']:.2f}  cy {cam['cy']:.2f}")
    plane = (body.get("segmentation") or {}).get("plane")
    if plane:
        typer.echo(f"support plane ({plane['source']}): tilt {plane['tilt_deg']:.1f} deg, camera "
                   f"{plane['offset_m']:.3f} m above it")
    typer.echo(f"position (m)        {fmt(f'{v:+.4f}' for v in pose['position'])}")
    typer.echo(f"quaternion (xyzw)   {fmt(f'{v:+.4f}' for v in pose['quaternion_xyzw'])}")
    typer.echo(f"rpy (rad, {pose['rpy_convention']}) {fmt(f'{v:+.4f}' for v in pose['rpy'])}")
    a = body["avpp"]
    applied = "applied" if a["applied"] else "not needed"
    by = f" (set by the {a['limited_by']})" if a.get("limited_by") else ""
    typer.echo(f"AVPP {a['method']}: {applied}, shift {a['shift_m'] * 1e3:.1f} mm{by}; free of "
               f"{' and '.join(a.get('obstacles') or [])}")
    zc, total = body["z_compensation_m"] * 1e3, body["timings_ms"]["total"]
    typer.echo(f"Z-compensation {zc:+.1f} mm, total {total:.1f} ms")
    for w in body.get("warnings") or []:
        console.print("[yellow]warning:[/] " + escape(w), highlight=False)
    if png is not None:
        typer.echo(f"wrote {png}")


def register(app: typer.Typer) -> None:
    """Add ``predict`` to ``app``."""
    app.command("predict")(predict)
