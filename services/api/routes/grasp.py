"""``POST /grasp``: one depth image in, one grasp out. A thin adapter over ``training.inference``."""

from __future__ import annotations

import base64
from typing import Annotated

from fastapi import APIRouter, Depends, File, Form, Query, UploadFile

from services.api.schemas import ErrorPublic, GraspPublic
from services.api.state import ApiState, ModelUnavailable, State
from shared.errors import DepthgraspError
from shared.inference.camera_file import MAX_CAMERA_FILE_BYTES, parse_camera_file
from shared.inference.depth_io import check_upload_header
from shared.inference.options import GraspOptions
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

Options = Annotated[GraspOptions, Form()]


async def model_ready(state: State, options: Options) -> None:
    """Dependency: the default model is loaded when the request names none (on the inference executor,
    once); :class:`ModelUnavailable` (503) when it cannot be."""
    if options.model is None and state.cache.default is None:
        try:
            await state.run(state.cache.load_default)
        except DepthgraspError as exc:
            raise ModelUnavailable(f"no model is loaded: {exc.message}") from None
        state.metrics.model_loaded.set(1)


@router.post("/grasp", response_model=GraspPublic, responses=_ERRORS, summary="A grasp from one depth image",
             dependencies=[Depends(model_ready)])
async def grasp(
    state: State,
    depth: Annotated[UploadFile, File(description="16-bit single-channel PNG (depth_scale units per metre, "
                                                  "0 = invalid) or float32 .npy in metres")],
    options: Options,
    camera: Annotated[UploadFile | None, File(description=(
        "camera file instead of fx, fy, cx, cy / K: a ROS CameraInfo or calibration file (YAML or JSON), or "
        "a RealSense intrinsics JSON (width, height, fx, fy, ppx, ppy)"))] = None,
    visualize: Annotated[bool, Query(description="add a PNG of the grasp (base64)")] = False,
):
    data = await depth.read()
    check_upload_header(data, state.limits)  # a too-large image is refused from its header, before any work
    camera_text = None if camera is None else await camera.read(MAX_CAMERA_FILE_BYTES + 1)
    return await state.run(_grasp_work, state, data, depth.filename, options, camera_text, visualize)


def _grasp_work(state: ApiState, data: bytes, filename: str | None, options: GraspOptions,
                camera_text: bytes | None, visualize: bool):
    """The blocking part of ``POST /grasp``, run on the app's inference executor."""
    camera, camera_warnings = (None, []) if camera_text is None else parse_camera_file(camera_text)
    result = predict_grasp(data, filename, options, state.cache, state.limits, camera)
    state.metrics.observe_stages(result.timings_ms)
    state.metrics.grasps.labels(str(result.avpp.applied).lower()).inc()
    body = result.to_dict()
    body["warnings"] = camera_warnings + body["warnings"]
    if visualize:
        from shared.inference.pipeline import resolve_hand

        seg = result.segmentation
        png = grasp_overlay_png(result.depth, result.camera, result.T_cam_gcp, resolve_hand(result.hand),
                                plane=None if seg is None else seg.plane, object_depth=result.object_depth)
        body["visualization_png_base64"] = base64.b64encode(png).decode("ascii")
    return body
