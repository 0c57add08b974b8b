"""The grasp inference pipeline (paper section III-F): one implementation for the API and the CLI.

``decode -> intrinsics -> segmentation -> resample -> Z-compensation -> predict ->
un-resample -> AVPP``, each stage timed. The network is any object with
``predict(depth (h, w) float32 metres, Z-compensated) -> (6,)`` ``(x, y, z, roll,
pitch, yaw)`` in its camera frame and an ``image_size`` (``training.predictor.Predictor``);
this module never imports torch. :func:`training.inference.predict_grasp` loads
the predictor and calls :func:`run_grasp_pipeline`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from shared.avpp import AvppConfig, AvppResult, avpp, depth_primitives
from shared.errors import InvalidInput, NotFound
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import pos_rpy_to_pose, pose_to_pos_quat, pose_to_pos_rpy
from shared.inference.depth_io import DEFAULT_DEPTH_SCALE, DepthLimits, decode_depth_upload
from shared.inference.intrinsics import intrinsics_for_image, parse_numbers
from shared.inference.resample import Resampled, resample_to_network
from shared.inference.segmentation import SegmentationConfig, TableSpec, segment_object
from shared.inference.zcomp import Z_TARGET_M, z_compensate

RPY_CONVENTION_NAME = "extrinsic-xyz"
RPY_CONVENTION_TEXT = (
    "roll, pitch, yaw in radians about the fixed camera axes X, then Y, then Z: "
    "R = Rz(yaw) Ry(pitch) Rx(roll)"
)
STAGES = ("hand", "decode", "intrinsics", "segmentation", "resample", "zcomp", "predict", "unresample",
          "avpp")


@dataclass(frozen=True)
class GraspOptions:
    """Everything about a grasp request except the depth bytes.

    Intrinsics: ``fx, fy, cx, cy`` (pixels) or ``K`` (9 numbers, row-major). ``depth_scale``:
    PNG units per metre. ``hand``: a hand name (None: the model's hand, else ``panda``).
    ``model``: a registry id (None: the default model). Table: ``table_height`` (metres) and
    / or ``table_transform`` (16 numbers, row-major ``T_table_cam``), see
    :mod:`shared.inference.segmentation`. ``segment``: keep only the nearest depth cluster.
    """

    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    K: str | Sequence[float] | None = None
    depth_scale: float = DEFAULT_DEPTH_SCALE
    hand: str | None = None
    model: str | None = None
    table_height: float | None = None
    table_transform: str | Sequence[float] | None = None
    segment: bool = True
    avpp_method: Literal["exact", "iterative"] = "exact"
    avpp_step: float = 0.005
    avpp_primitive: Literal["cube", "sphere"] = "cube"

    def table(self) -> TableSpec | None:
        T = parse_numbers(self.table_transform, 16, "table_transform")
        if T is None and self.table_height is None:
            return None
        height = 0.0 if self.table_height is None else float(self.table_height)
        return TableSpec(height=height, T_table_cam=None if T is None else T.reshape(4, 4))

    def avpp_config(self) -> AvppConfig:
        return AvppConfig(method=self.avpp_method, step=self.avpp_step, primitive=self.avpp_primitive)


@dataclass
class GraspResult:
    """A grasp in the upload camera's optical frame.

    ``T_cam_gcp`` (4, 4) metres after AVPP; ``T_cam_gcp_network`` before it; ``avpp``;
    ``z_compensation_m`` (the shift added back to z); ``timings_ms`` per stage; the decoded
    ``depth`` (H, W) and segmented ``object_depth`` (H, W) metres; ``network_input`` (h, w)
    (Z-compensated); ``resampled`` (virtual camera); ``camera``; ``hand`` and ``model`` ids.
    """

    T_cam_gcp: np.ndarray
    T_cam_gcp_network: np.ndarray
    hand: str
    model: str
    avpp: AvppResult
    z_compensation_m: float
    camera: CameraIntrinsics
    depth: np.ndarray
    object_depth: np.ndarray
    network_input: np.ndarray
    resampled: Resampled
    timings_ms: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready dict (the API's ``GraspPublic`` and ``depthgrasp predict --json``)."""
        return {
            "pose": pose_dict(self.T_cam_gcp),
            "network_pose": pose_dict(self.T_cam_gcp_network),
            "hand": self.hand,
            "model": self.model,
            "avpp": self.avpp.to_dict(),
            "z_compensation_m": float(self.z_compensation_m),
            "camera": self.camera.to_dict(),
            "object_pixels": int((self.object_depth > 0).sum()),
            "timings_ms": {k: round(float(v), 3) for k, v in self.timings_ms.items()},
        }


def pose_dict(T: np.ndarray) -> dict:
    """``T`` (4, 4) -> position (3,) m, quaternion x-y-z-w, rpy (radians) with its convention, matrix."""
    pos, quat = pose_to_pos_quat(T)
    rpy = pose_to_pos_rpy(T)[3:]
    return {
        "frame": "camera optical frame (x right, y down, z forward)",
        "position": [float(x) for x in pos],
        "quaternion_xyzw": [float(x) for x in quat],
        "rpy": [float(x) for x in rpy],
        "rpy_convention": RPY_CONVENTION_NAME,
        "matrix": [[float(x) for x in row] for row in np.asarray(T, dtype=float)],
    }


def resolve_hand(name: str | None, model_hand: str | None = None):
    """The :class:`shared.hands.Hand` named ``name`` (or the model's hand, else ``panda``).

    Only names of installed hands are accepted (never a file path from a request).
    """
    from shared.hands import list_hands, load_hand

    chosen = name or model_hand or "panda"
    if not isinstance(chosen, str) or not chosen or "/" in chosen or "\\" in chosen or chosen.startswith("."):
        raise InvalidInput(f"hand must be the name of an installed hand, got {chosen!r}")
    known = list_hands()
    if chosen not in known:
        raise NotFound(f"unknown hand {chosen!r}; installed hands: {', '.join(sorted(known))}")
    if name and model_hand and name != model_hand:
        raise InvalidInput(f"the model was trained for the {model_hand!r} hand, not {name!r}")
    return load_hand(chosen)


def model_hand(record) -> str | None:
    """The hand a model was trained for, from its record (config or datasets), when recorded."""
    config = getattr(record, "config", None) or {}
    for key in ("hand",):
        if isinstance(config.get(key), str):
            return config[key]
    for ds in getattr(record, "datasets", None) or []:
        if isinstance(ds, dict) and isinstance(ds.get("hand"), str):
            return ds["hand"]
    return None


class _Timer:
    def __init__(self) -> None:
        self.timings: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[name] = (time.perf_counter() - t0) * 1e3


@dataclass(frozen=True)
class NetworkInput:
    """The stages before the network: ``object_depth`` (H, W) m (segmented, upload camera),
    ``resampled`` (the network's virtual camera, :class:`Resampled`), ``network_input`` (h, w) float32 m
    (Z-compensated) and ``shift`` (m, add back to a grasp's z in the network frame)."""

    object_depth: np.ndarray
    resampled: Resampled
    network_input: np.ndarray
    shift: float

    @property
    def camera(self) -> CameraIntrinsics:
        """The network's virtual camera (intrinsics of ``network_input``)."""
        return self.resampled.camera


def network_size(predictor) -> int:
    """The square input size (pixels) a predictor takes (200 for the paper's network)."""
    return int(getattr(predictor, "image_size", 200))


def network_camera(size: int) -> CameraIntrinsics:
    """The virtual camera of a ``size`` x ``size`` network: the paper's 45-degree camera."""
    return CameraIntrinsics() if size == 200 else CameraIntrinsics.from_fov(size, size, 45.0)


def prepare_network_input(depth: np.ndarray, camera: CameraIntrinsics, table: TableSpec | None,
                          segment: bool, size: int, timer: _Timer | None = None) -> NetworkInput:
    """Segmentation, resampling to the ``size`` px network camera and Z-compensation of ``depth`` (H, W) m."""
    timer = timer or _Timer()
    with timer.stage("segmentation"):
        obj = segment_object(depth, camera, table, SegmentationConfig(cluster=segment))
    with timer.stage("resample"):
        res = resample_to_network(obj, camera, network_camera(size))
    with timer.stage("zcomp"):
        net_in, shift = z_compensate(res.depth, Z_TARGET_M)
    return NetworkInput(obj, res, net_in, float(shift))


def run_grasp_pipeline(
    data: bytes,
    filename: str | None,
    options: GraspOptions,
    predictor,
    hand=None,
    limits: DepthLimits = DepthLimits(),
) -> GraspResult:
    """Depth upload bytes -> :class:`GraspResult` with ``predictor`` (see the module doc).

    ``hand``: a Hand object (None: resolved from ``options.hand`` and the model's record).
    Raises :class:`shared.errors.DepthgraspError` subclasses on bad input.
    """
    t_start = time.perf_counter()
    timer = _Timer()
    with timer.stage("decode"):
        depth = decode_depth_upload(data, filename, options.depth_scale, None, limits)
    return grasp_from_depth(depth, options, predictor, hand, timer, t_start)


def grasp_from_depth(
    depth: np.ndarray,
    options: GraspOptions,
    predictor,
    hand=None,
    timer: _Timer | None = None,
    t_start: float | None = None,
) -> GraspResult:
    """Decoded depth (H, W) float32 metres (0 = invalid) -> :class:`GraspResult`.

    Every stage after decoding (intrinsics from ``options``, segmentation, resampling,
    Z-compensation, the network, AVPP): the evaluation harness and the demo call it on rendered images.
    """
    timer = timer or _Timer()
    t_start = time.perf_counter() if t_start is None else t_start
    record = getattr(predictor, "record", None)
    with timer.stage("hand"):
        if hand is None:
            hand = resolve_hand(options.hand, model_hand(record))
    with timer.stage("intrinsics"):
        h, w = depth.shape
        camera = intrinsics_for_image(w, h, options.fx, options.fy, options.cx, options.cy, options.K)
        table = options.table()
        avpp_cfg = options.avpp_config()
    prepared = prepare_network_input(depth, camera, table, options.segment, network_size(predictor), timer)
    obj, res, net_in = prepared.object_depth, prepared.resampled, prepared.network_input
    shift = prepared.shift
    with timer.stage("predict"):
        g = np.asarray(predictor.predict(net_in), dtype=float).reshape(-1)
    with timer.stage("unresample"):
        if g.shape != (6,) or not np.isfinite(g).all():
            raise InvalidInput(f"the network produced an unusable grasp {g.tolist()}", code="model_output")
        g = g.copy()
        g[2] += shift
        T_cam_net = res.to_camera(pos_rpy_to_pose(g))
    with timer.stage("avpp"):
        points, half = depth_primitives(obj, camera)
        result = avpp(hand, T_cam_net, points, half_sizes=half, config=avpp_cfg)
    timer.timings["total"] = (time.perf_counter() - t_start) * 1e3
    return GraspResult(
        T_cam_gcp=result.T_cam_gcp,
        T_cam_gcp_network=T_cam_net,
        hand=hand.name,
        model=str(getattr(predictor, "model_id", getattr(record, "id", "unknown"))),
        avpp=result,
        z_compensation_m=float(shift),
        camera=camera,
        depth=depth,
        object_depth=obj,
        network_input=net_in,
        resampled=res,
        timings_ms=timer.timings,
    )

