"""Helpers for the API tests: a registered untrained LiteNet, rendered depth uploads, a live uvicorn."""

from __future__ import annotations

import io
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import make_pose
from shared.inference.depth_io import encode_png16

REPO = Path(__file__).resolve().parents[2]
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


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class LiveServer:
    """``python -m uvicorn services.api.app:create_app --factory`` in a subprocess on a free port."""

    def __init__(self, home: Path, env: dict | None = None, timeout: float = 60.0):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        full_env = dict(os.environ, DEPTHGRASP_HOME=str(home), **(env or {}))
        self.log = open(home / "uvicorn.log", "wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "uvicorn", "services.api.app:create_app", "--factory",
             "--host", "127.0.0.1", "--port", str(self.port), "--log-level", "warning", "--no-access-log"],
            cwd=REPO, env=full_env, stdout=self.log, stderr=subprocess.STDOUT,
        )
        self._wait(timeout)

    def _wait(self, timeout: float) -> None:
        import httpx

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"uvicorn exited with {self.proc.returncode}: {self.read_log()}")
            try:
                if httpx.get(self.url + "/readyz", timeout=1.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"uvicorn not ready after {timeout} s: {self.read_log()}")

    def read_log(self) -> str:
        self.log.flush()
        return Path(self.log.name).read_text(errors="replace")[-3000:]

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.log.close()
