"""Loading a trained network for inference, and ONNX export.

``load_predictor(model_id=None)``: ``None`` (or ``default``) means the default policy: the bundled
regression network of ``training/pretrained/`` re-scored by the bundled grasp-quality network
(:mod:`training.quality.policy`, id ``ranked:<network id>``) when both are present, else the bundled
network alone, else the newest complete model of the registry, else :class:`shared.errors.NotFound`.
Other ids: ``pretrained`` (the bundled regression network alone, the paper's single regression),
``heuristic`` (:class:`shared.policies.heuristic.HeuristicPredictor`), ``ranked`` (the ranked policy,
an error when the quality network is not bundled), ``ranked:<id>`` (the ranked policy seeded by registry
model ``<id>``) and any registry id (that network alone). The inference service calls exactly this.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import cast

import numpy as np
import torch

from shared.errors import InvalidInput, NotFound
from shared.fileio import atomic_path, atomic_write_bytes
from shared.geometry.camera import CameraIntrinsics
from shared.inference.anchor import position_offset
from shared.inference.pipeline import model_hand, network_camera
from training.nets import output_to_grasp
from training.registry import MODEL, RECORD, ModelRecord, ModelRegistry, module_from_state

PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
PRETRAINED_ID = "pretrained"
DEFAULT_ID = "default"
RANKED_ID = "ranked"


#: the hand of records that name none: ``depthgrasp generate``'s default, the hand of every store this project
#: made before ``training.data`` recorded each store's hand in the model record (the bundled model's)
LEGACY_HAND = "panda"


def recorded_camera(record: ModelRecord, image_size: int) -> CameraIntrinsics:
    """The camera of a model's training images: the ``camera`` attribute of its training stores, as
    recorded in ``record.datasets`` (all stores must agree). Records made before stores' cameras were
    recorded (the bundled model's) get the paper's 45-degree camera at the network's input size, the
    camera every store of this project used by default."""
    cams = [ds["camera"] for ds in record.datasets
            if isinstance(ds, dict) and isinstance(ds.get("camera"), dict)]
    if not cams:
        return network_camera(image_size)
    camera = CameraIntrinsics(**cams[0])
    if any(CameraIntrinsics(**c) != camera for c in cams[1:]):
        raise InvalidInput(f"model {record.id} was trained on stores with different cameras")
    if (camera.width, camera.height) != (image_size, image_size):
        raise InvalidInput(f"model {record.id} records a {camera.width} x {camera.height} camera but takes "
                           f"{image_size} x {image_size} images")
    return camera


class NetworkPredictor:
    """A regression network in eval mode with its :class:`ModelRecord`; thread-safe, CPU by default.

    A :class:`shared.inference.predictor.Predictor`: ``model_id`` (the record's id), ``camera``
    (:func:`recorded_camera`), ``hand`` (the record's hand, see :func:`shared.inference.pipeline.model_hand`;
    :data:`LEGACY_HAND` for records made before stores' hands were recorded, such as the bundled one) and
    ``predict``.
    """

    def __init__(self, net: torch.nn.Module, record: ModelRecord, device: str | torch.device = "cpu"):
        self.device = torch.device(device)
        self.net = net.to(self.device).eval()
        self.record = record
        self.rotation = net.rotation if hasattr(net, "rotation") else record.rotation
        self.image_size = net_image_size(net)
        self.camera = recorded_camera(record, self.image_size)
        self.hand = model_hand(record) or LEGACY_HAND
        self.position = str(record.config.get("position", "camera"))  # what the output is relative to
        self._lock = threading.Lock()

    @property
    def model_id(self) -> str:
        return self.record.id

    def _check(self, depth: np.ndarray) -> np.ndarray:
        depth = np.asarray(depth, dtype=np.float32)
        if depth.shape[-2:] != (self.image_size, self.image_size):
            raise InvalidInput(
                f"the network takes {self.image_size} x {self.image_size} depth images, got "
                f"{depth.shape[-1] if depth.ndim else 0} x {depth.shape[-2] if depth.ndim > 1 else 0}"
            )
        if not np.isfinite(depth).all():
            raise InvalidInput("depth image contains NaN or infinite values (use 0 for invalid pixels)")
        return depth

    def predict_batch(self, depth: np.ndarray) -> np.ndarray:
        """(B, H, W) float32 metres, Z-compensated -> (B, 6) ``(x, y, z, roll, pitch, yaw)`` camera frame."""
        depth = self._check(depth)
        if depth.ndim != 3:
            raise InvalidInput(f"predict_batch takes (B, H, W) depth, got shape {depth.shape}")
        with self._lock, torch.inference_mode():
            out = self.net(torch.from_numpy(np.ascontiguousarray(depth[:, None])).to(self.device))
            grasp = output_to_grasp(out, cast(str, self.rotation)).cpu().numpy().astype(np.float64)
        if self.position != "camera":
            grasp[:, :3] += np.stack([position_offset(d, self.camera, self.position) for d in depth])
        return grasp

    def predict(self, depth: np.ndarray) -> np.ndarray:
        """(H, W) float32 metres, Z-compensated -> (6,) ``(x, y, z, roll, pitch, yaw)``, camera frame."""
        depth = self._check(depth)
        if depth.ndim != 2:
            raise InvalidInput(f"predict takes one (H, W) depth image, got shape {depth.shape}")
        return self.predict_batch(depth[None])[0]


Predictor = NetworkPredictor  # the name other modules import


def net_image_size(net: torch.nn.Module) -> int:
    """The square input size (pixels) of a network module (every architecture here sets
    ``image_size``; 200, the paper's, for modules saved before it was an attribute)."""
    size = net.image_size if hasattr(net, "image_size") else 200
    return int(cast(int, size))


def load_pretrained(folder: Path | None = None) -> tuple[torch.nn.Module, ModelRecord] | None:
    """The bundled model (``folder/model.pt`` + ``folder/record.json``, default ``training/pretrained``),
    or None when none is bundled."""
    folder = PRETRAINED_DIR if folder is None else Path(folder)
    model, record = folder / MODEL, folder / RECORD
    if not (model.is_file() and record.is_file()):
        return None
    rec = ModelRecord.model_validate(json.loads(record.read_text()))
    data = torch.load(model, map_location="cpu", weights_only=True)
    return module_from_state(data["arch"], data.get("rotation", "rpy"), data.get("net_kwargs", {}),
                             data["state_dict"]), rec


def resolve_model(model_id: str | None = None, registry: ModelRegistry | None = None):
    """``(module, record)`` for ``model_id`` (see the module doc for ``None``)."""
    if model_id not in (None, PRETRAINED_ID):
        return (registry or ModelRegistry()).load(cast(str, model_id))
    bundled = load_pretrained()
    if bundled is not None:
        return bundled
    if model_id == PRETRAINED_ID:
        raise NotFound("no bundled pretrained model in training/pretrained/")
    registry = registry or ModelRegistry()
    newest = registry.newest("complete")
    if newest is None:
        raise NotFound(
            "no trained model: training/pretrained/ is empty and the registry at "
            f"{registry.root} has no complete model (train one with `depthgrasp train`)"
        )
    return registry.load(newest.id)


def load_predictor(model_id: str | None = None, registry: ModelRegistry | None = None,
                   device: str = "cpu"):
    """The predictor of ``model_id`` (see the module doc): a :class:`NetworkPredictor`, the heuristic or
    a ranked policy; each is a :class:`shared.inference.predictor.Predictor` (``model_id``, ``camera``,
    ``hand``, ``predict``)."""
    from shared.policies.heuristic import HEURISTIC_ID, HeuristicPredictor

    if model_id == HEURISTIC_ID:
        return HeuristicPredictor()
    if model_id in (None, DEFAULT_ID, RANKED_ID) or str(model_id).startswith(RANKED_ID + ":"):
        ranked = _ranked(model_id, registry, device)
        if ranked is not None:
            return ranked
        if model_id not in (None, DEFAULT_ID):
            raise NotFound("the ranked policy needs the grasp-quality network in training/pretrained/ "
                           "(quality.pt, quality.json)")
        model_id = None
    net, record = resolve_model(model_id, registry)
    return Predictor(net, record, device)


def _ranked(model_id: str | None, registry: ModelRegistry | None, device: str):
    """The ranked policy for None, ``default``, ``ranked`` or ``ranked:<id>``; None without a quality net."""
    from training.quality.policy import load_ranked_predictor
    from training.quality.train import QUALITY_MODEL

    if not (PRETRAINED_DIR / QUALITY_MODEL).is_file():
        return None
    from training.quality.policy import PolicySpec
    from training.quality.train import load_quality_record

    spec = PolicySpec.from_record(load_quality_record(PRETRAINED_DIR))
    if model_id and ":" in model_id:
        seeder = load_predictor(str(model_id).split(":", 1)[1], registry, device)
    else:
        seeder = load_predictor(PRETRAINED_ID, registry, device) if spec.network_seed else None
    hand = seeder.hand if seeder is not None else None
    return load_ranked_predictor(PRETRAINED_DIR, seeder, hand, spec)


def bundle_model(model_id: str, registry: ModelRegistry | None = None, folder: Path | None = None) -> Path:
    """Copy registered model ``model_id`` (weights + record) into ``folder`` (default
    ``training/pretrained``),
    the model :func:`load_predictor` uses by default. Returns the folder."""
    registry = registry or ModelRegistry()
    record = registry.get(model_id)
    if record.status != "complete" or not registry.exists(model_id, MODEL):
        raise InvalidInput(f"model {model_id!r} has not finished training; only complete models are bundled")
    folder = PRETRAINED_DIR if folder is None else Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    record_json = json.dumps(portable_record(json.loads(registry.read_bytes(model_id, RECORD))), indent=2)
    for name, data in ((MODEL, registry.read_bytes(model_id, MODEL)), (RECORD, record_json.encode())):
        atomic_write_bytes(folder / name, data)
    return folder


def portable_record(record: dict) -> dict:
    """``record`` with the local folders of the training machine reduced to their last component.

    A bundled model ships to other machines, where the absolute paths of its stores and registry mean
    nothing; URLs (``s3://...``) are kept.
    """

    def local(value):
        if isinstance(value, str) and Path(value).is_absolute():
            return Path(value).name
        return value

    record = json.loads(json.dumps(record))
    config = record.get("config") or {}
    if "data" in config:
        config["data"] = [local(u) for u in config["data"]]
    if "out" in config:
        config["out"] = None
    for ds in record.get("datasets") or []:
        if isinstance(ds, dict) and "url" in ds:
            ds["url"] = local(ds["url"])
    return record


def export_onnx(model_id: str | None, path: str | Path, registry: ModelRegistry | None = None,
                opset: int = 17) -> Path:
    """Write model ``model_id`` to ``path`` as ONNX: input ``depth`` (B, 1, H, W) float32 metres
    (Z-compensated), output ``output`` (B, 6) or (B, 9) as the network's raw output. Returns the path."""
    net, record = resolve_model(model_id, registry)
    path = Path(path)
    if path.suffix.lower() != ".onnx":
        raise InvalidInput(f"ONNX output path should end in .onnx, got {path.name!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    size = net_image_size(net)
    dummy = torch.full((1, 1, size, size), 0.42)
    with atomic_path(path) as tmp:
        torch.onnx.export(net, (dummy,), str(tmp), input_names=["depth"], output_names=["output"],
                          dynamic_axes={"depth": {0: "batch"}, "output": {0: "batch"}}, opset_version=opset,
                          dynamo=False)
    return path
