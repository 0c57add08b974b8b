"""Helpers for the API tests: a registered untrained LiteNet, rendered depth uploads, a live uvicorn."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import make_pose
from shared.inference.depth_io import encode_png16
from tests.process_support import REPO, ServerProcess, free_port  # noqa: F401 - free_port: re-exported

KINECT = CameraIntrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)


def register_lite(root: Path, seed: int = 0, label_mean=None) -> str:
    """Register an untrained LiteNet (real, randomly initialised) in the registry at ``root``; its id.

    With ``label_mean`` (6,) the last layer starts as training starts it (``set_output_bias``): the
    network then predicts about that grasp (x, y, z, roll, pitch, yaw; Z-compensated camera frame).
    """
    import torch

    from training.nets import build_net, grasp_to_target, set_output_bias
    from training.registry import ModelRecord, ModelRegistry, new_model_id, now_iso

    torch.manual_seed(seed)
    net = build_net("lite")
    if label_mean is not None:
        mean = torch.as_tensor(label_mean, dtype=torch.float32)
        set_output_bias(net, grasp_to_target(mean[None], "rpy")[0])
    registry = ModelRegistry(root)
    record = ModelRecord(id=new_model_id("lite"), arch="lite", status="complete", created=now_iso(),
                         config={"hand": "panda", "note": "untrained test model"})
    registry.save_record(record)  # the record first: the registry writes only into folders it owns
    registry.save_model(record, net.state_dict())
    registry.save_record(record)
    return record.id


def render_depth(camera: CameraIntrinsics = CameraIntrinsics(), position=(0.02, -0.01, 0.45)) -> np.ndarray:
    import trimesh

    from shared.rendering.pybullet_renderer import PyBulletRenderer

    mesh = trimesh.creation.capsule(height=0.07, radius=0.025)
    R = make_pose(np.eye(3), np.zeros(3))[:3, :3]
    return PyBulletRenderer(camera).render(mesh, make_pose(R, position))


def png_upload(camera: CameraIntrinsics = CameraIntrinsics()) -> bytes:
    return encode_png16(render_depth(camera))


def npy_bytes(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def intrinsics_form(camera: CameraIntrinsics = CameraIntrinsics()) -> dict:
    return {"fx": str(camera.fx), "fy": str(camera.fy), "cx": str(camera.cx), "cy": str(camera.cy)}


class LiveServer(ServerProcess):
    """``python -m uvicorn services.api.app:create_app --factory`` in a subprocess on a free port.

    ``root``: the checkout whose code it serves (another one, e.g. a worktree of older code, goes on
    ``PYTHONPATH``); the log is ``home / log_name``.
    """

    name = "uvicorn"

    def __init__(self, home: Path, env: dict | None = None, timeout: float = 60.0, root: Path = REPO,
                 log_name: str = "uvicorn.log"):
        full_env = dict(os.environ, DEPTHGRASP_HOME=str(home), **(env or {}))
        if root != REPO:
            full_env["PYTHONPATH"] = str(root)
        super().__init__(["uvicorn", "services.api.app:create_app", "--factory", "--host", "127.0.0.1",
                          "--port", "{port}", "--log-level", "warning", "--no-access-log"],
                         full_env, home / log_name, cwd=root, timeout=timeout)
