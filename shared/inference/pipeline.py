"""The grasp inference pipeline (paper section III-F): one implementation for the API and the CLI.

``decode -> intrinsics -> segmentation (support plane + object cluster) -> resample -> Z-compensation
-> predict -> un-resample -> AVPP (object points + support plane) -> checks``, each stage timed. The
model is any :class:`shared.inference.predictor.Predictor` (``model_id``, ``camera``, ``hand``,
``predict``); this module never imports torch. :func:`training.inference.predict_grasp` loads the
predictor and calls :func:`run_grasp_pipeline`.

A result is returned only when it is physically possible: the grasp centre in front of the camera,
near the observed object and above the support plane, and the open hand free of the object's depth
points and of the plane. Anything else is a :class:`shared.errors.InvalidInput` (422) with the reason;
borderline segmentations and grasps come back with ``warnings``.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from shared.avpp import AvppResult, avpp, avpp_on_table, depth_primitives
from shared.errors import InvalidInput, NotFound
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import pos_rpy_to_pose, pose_to_pos_quat, pose_to_pos_rpy
from shared.inference.checks import check_grasp
from shared.inference.depth_io import DepthLimits, decode_depth_upload
from shared.inference.options import GraspOptions
from shared.inference.plane import PlaneConfig
from shared.inference.predictor import Predictor, hand_name
from shared.inference.resample import Resampled, resample_to_network
from shared.inference.scene import ObjectPick, Segmentation, segment_scene
from shared.inference.segmentation import SegmentationConfig, TableSpec
from shared.inference.zcomp import Z_TARGET_M, z_compensate

RPY_CONVENTION_NAME = "extrinsic-xyz"
RPY_CONVENTION_TEXT = (
    "roll, pitch, yaw in radians about the fixed camera axes X, then Y, then Z: "
    "R = Rz(yaw) Ry(pitch) Rx(roll)"
)
STAGES = ("hand", "decode", "intrinsics", "segmentation", "resample", "zcomp", "predict", "unresample",
          "avpp")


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
    segmentation: Segmentation | None = None
    warnings: list[str] = field(default_factory=list)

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
            "segmentation": None if self.segmentation is None else self.segmentation.to_dict(),
            "warnings": list(self.warnings),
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
    """The hand a model was trained for, from its record's ``config["hand"]`` or its training stores'
    ``datasets[i]["hand"]`` (a ``training.registry.ModelRecord`` or a policy record), when recorded."""
    if record is None:
        return None
    if isinstance((record.config or {}).get("hand"), str):
        return record.config["hand"]
    for ds in record.datasets or []:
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
    (Z-compensated), ``shift`` (m, add back to a grasp's z in the network frame) and ``segmentation``."""

    object_depth: np.ndarray
    resampled: Resampled
    network_input: np.ndarray
    shift: float
    segmentation: Segmentation | None = None

    @property
    def camera(self) -> CameraIntrinsics:
        """The network's virtual camera (intrinsics of ``network_input``)."""
        return self.resampled.camera


def network_camera(size: int) -> CameraIntrinsics:
    """The paper's 45-degree virtual camera at ``size`` x ``size`` pixels (200: the training camera of
    every bundled model; models record their own camera, ``Predictor.camera``)."""
    return CameraIntrinsics() if size == 200 else CameraIntrinsics.from_fov(size, size, 45.0)


def prepare_network_input(depth: np.ndarray, camera: CameraIntrinsics, table: TableSpec | None,
                          segment: bool, network: CameraIntrinsics | int, timer: _Timer | None = None,
                          pick: ObjectPick = ObjectPick(),
                          plane_config: PlaneConfig = PlaneConfig()) -> NetworkInput:
    """Segmentation (:func:`shared.inference.scene.segment_scene`), resampling to the ``network``
    camera (intrinsics, or a size for :func:`network_camera`) and Z-compensation of ``depth`` (H, W) m."""
    timer = timer or _Timer()
    target = network if isinstance(network, CameraIntrinsics) else network_camera(int(network))
    with timer.stage("segmentation"):
        seg = segment_scene(depth, camera, table, SegmentationConfig(cluster=segment), plane_config, pick)
    with timer.stage("resample"):
        res = resample_to_network(seg.depth, camera, target, mode="soft")
    with timer.stage("zcomp"):
        net_in, shift = z_compensate(res.depth, Z_TARGET_M)
    return NetworkInput(seg.depth, res, net_in, float(shift), seg)


def run_grasp_pipeline(
    data: bytes,
    filename: str | None,
    options: GraspOptions,
    predictor: Predictor,
    hand=None,
    limits: DepthLimits = DepthLimits(),
    camera_file: CameraIntrinsics | None = None,
) -> GraspResult:
    """Depth upload bytes -> :class:`GraspResult` with ``predictor`` (see the module doc).

    ``hand``: a Hand object (None: resolved from ``options.hand`` and the predictor's hand);
    ``camera_file``: intrinsics read from a camera file (:mod:`shared.inference.camera_file`).
    Raises :class:`shared.errors.DepthgraspError` subclasses on bad input.
    """
    t_start = time.perf_counter()
    timer = _Timer()
    with timer.stage("decode"):
        depth = decode_depth_upload(data, filename, options.depth_scale, None, limits)
    return grasp_from_depth(depth, options, predictor, hand, timer, t_start, camera_file)


def grasp_from_depth(
    depth: np.ndarray,
    options: GraspOptions,
    predictor: Predictor,
    hand=None,
    timer: _Timer | None = None,
    t_start: float | None = None,
    camera_file: CameraIntrinsics | None = None,
) -> GraspResult:
    """Decoded depth (H, W) float32 metres (0 = invalid) -> :class:`GraspResult`.

    ``camera_file``: the upload camera read from a camera file (instead of the numbers in ``options``).
    Every stage after decoding (intrinsics from ``options``, segmentation, resampling,
    Z-compensation, the network, AVPP, the checks): the evaluation harness and the demo call it on
    rendered images.
    """
    timer = timer or _Timer()
    t_start = time.perf_counter() if t_start is None else t_start
    with timer.stage("hand"):
        hand = _request_hand(options, predictor, hand)
    with timer.stage("intrinsics"):
        h, w = depth.shape
        camera = options.intrinsics(w, h, camera_file)
        table = options.table()
        avpp_cfg = options.avpp_config()
        pick = options.pick()
    plane_cfg = PlaneConfig(enabled=options.plane_removal)
    prepared = prepare_network_input(depth, camera, table, options.segment, predictor.camera, timer, pick,
                                     plane_cfg)
    seg = prepared.segmentation
    plane = None if seg is None or seg.plane is None else seg.plane
    with timer.stage("predict"):
        g = np.asarray(predictor.predict(prepared.network_input), dtype=float).reshape(-1)
    with timer.stage("unresample"):
        T_cam_net = _network_grasp_in_camera(g, prepared)
    with timer.stage("avpp"):
        points, result = _avpp_stage(hand, T_cam_net, prepared.object_depth, camera, avpp_cfg, plane)
    with timer.stage("checks"):
        warnings = list(seg.warnings) if seg is not None else []
        warnings += check_grasp(T_cam_net, result, points, plane)
    timer.timings["total"] = (time.perf_counter() - t_start) * 1e3
    return GraspResult(
        T_cam_gcp=result.T_cam_gcp,
        T_cam_gcp_network=T_cam_net,
        hand=hand.name,
        model=str(predictor.model_id),
        avpp=result,
        z_compensation_m=float(prepared.shift),
        camera=camera,
        depth=depth,
        object_depth=prepared.object_depth,
        network_input=prepared.network_input,
        resampled=prepared.resampled,
        timings_ms=timer.timings,
        segmentation=seg,
        warnings=warnings,
    )


def _avpp_stage(hand, T_cam_net: np.ndarray, object_depth: np.ndarray, camera, config, plane):
    """``(points, AvppResult)``: the object's depth primitives (n, 3) m in the camera frame and AVPP of
    ``T_cam_net`` (4, 4) against them, with the support ``plane`` as an obstacle when one was removed."""
    points, half = depth_primitives(object_depth, camera)
    if plane is None:
        return points, avpp(hand, T_cam_net, points, half_sizes=half, config=config)
    return points, avpp_on_table(hand, T_cam_net, points, half, config, (plane.normal, plane.offset))


def _request_hand(options: GraspOptions, predictor: Predictor, hand):
    """The hand of a request: ``hand`` when given (``options.hand`` must then name it), else the one
    ``options.hand`` names, defaulting to the predictor's."""
    if hand is None:
        return resolve_hand(options.hand, hand_name(predictor.hand))
    if options.hand and options.hand != hand.name:
        raise InvalidInput(f"the request names hand {options.hand!r} but the grasp is planned for "
                           f"{hand.name!r}")
    return hand


def _network_grasp_in_camera(g: np.ndarray, prepared) -> np.ndarray:
    """The predictor's ``(x, y, z, roll, pitch, yaw)`` ``g`` (6,) in the Z-compensated network frame ->
    GCP pose (4, 4) in the upload camera's frame (m); an unusable output is a 422 ``model_output``."""
    if g.shape != (6,) or not np.isfinite(g).all():
        raise InvalidInput(f"the network produced an unusable grasp {g.tolist()}", code="model_output")
    g = g.copy()
    g[2] += prepared.shift
    return prepared.resampled.to_camera(pos_rpy_to_pose(g))
