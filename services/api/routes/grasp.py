"""``POST /grasp``: one depth image in, one grasp out. A thin adapter over ``training.inference``."""

from __future__ import annotations

import base64
from typing import Annotated, Literal

from fastapi import APIRouter, File, Form, Query, UploadFile

from services.api.errors import error_response
from services.api.schemas import ErrorPublic, GraspPublic
from services.api.state import ApiState, State
from shared.errors import DepthgraspError
from shared.inference.depth_io import check_upload_header
from shared.inference.pipeline import GraspOptions
from shared.inference.visualize import grasp_overlay_png
from training.inference import predict_grasp

router = APIRouter(tags=["grasp"])

_ERRORS = {
    404: {"model": ErrorPublic, "description": "unknown model or hand"},
    408: {"model": ErrorPublic, "description": "the body did not arrive within the body timeout"},
    413: {"model": ErrorPublic, "description": "upload larger than the limit"},
    422: {"model": ErrorPublic, "description": "bad image, intrinsics or parameters"},
    503: {"model": ErrorPublic, "description": "no model loaded, or too many requests in flight"},
}

Num = Annotated[float | None, Form(allow_inf_nan=False)]


@router.post("/grasp", response_model=GraspPublic, responses=_ERRORS, summary="A grasp from one depth image")
async def grasp(
    state: State,
    depth: Annotated[UploadFile, File(description="16-bit single-channel PNG (depth_scale units per metre, "
                                                  "0 = invalid) or float32 .npy in metres")],
    fx: Num = None,
    fy: Num = None,
    cx: Num = None,
    cy: Num = None,
    K: Annotated[str | None, Form(max_length=1000, description="9 numbers, row-major (ROS camera_info K), "
                                                               "instead of fx, fy, cx, cy")] = None,
    depth_scale: Annotated[float, Form(gt=0, le=1e6, allow_inf_nan=False,
                                       description="PNG units per metre (1000 = mm; TUM 5000)")] = 1000.0,
    hand: Annotated[str | None, Form(max_length=64)] = None,
    model: Annotated[str | None, Form(max_length=128, description="model id (default: served model)")] = None,
    table_height: Annotated[float | None, Form(allow_inf_nan=False, ge=-100, le=100, description=(
        "table surface height in metres: along the camera's up axis (optical -y; a level camera 0.3 m above "
        "the table gives -0.3), or along Z of the table frame when table_transform is given (default 0); "
        "pixels up to 5 mm above it are removed"))] = None,
    table_transform: Annotated[str | None, Form(max_length=2000, description=(
        "16 numbers, row-major T_table_cam: camera-frame points into a frame whose +Z is up"))] = None,
    segment: Annotated[bool, Form(description="keep only the nearest depth cluster")] = True,
    avpp_method: Annotated[Literal["exact", "iterative"], Form()] = "exact",
    avpp_step: Annotated[float, Form(gt=0, le=0.1, allow_inf_nan=False)] = 0.005,
    visualize: Annotated[bool, Query(description="add a PNG of the grasp (base64)")] = False,
):
    options = GraspOptions(
        fx=fx, fy=fy, cx=cx, cy=cy, K=K, depth_scale=depth_scale, hand=hand or None, model=model or None,
        table_height=table_height, table_transform=table_transform, segment=segment,
        avpp_method=avpp_method, avpp_step=avpp_step,
    )
    data = await depth.read()
    check_upload_header(data, state.limits)  # a too-large image is refused from its header, before any work
    return await state.run(_grasp_work, state, data, depth.filename, options, visualize)


def _grasp_work(state: ApiState, data: bytes, filename: str | None, options: GraspOptions, visualize: bool):
    """The blocking part of ``POST /grasp``, run on the app's inference executor."""
    if state.cache.default is None and options.model is None:
        try:
            state.cache.load_default()
            state.metrics.model_loaded.set(1)
        except DepthgraspError as exc:
            return error_response(503, "model_unavailable", f"no model is loaded: {exc.message}")
    result = predict_grasp(data, filename, options, state.cache, state.limits)
    state.metrics.observe_stages(result.timings_ms)
    state.metrics.grasps.labels(str(result.avpp.applied).lower()).inc()
    body = result.to_dict()
    if visualize:
        from shared.inference.pipeline import resolve_hand

        png = grasp_overlay_png(result.depth, result.camera, result.T_cam_gcp, resolve_hand(result.hand))
        body["visualization_png_base64"] = base64.b64encode(png).decode("ascii")
    return body
