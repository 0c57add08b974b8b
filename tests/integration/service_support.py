"""Helpers for the generation-service tests: worker subprocesses, a live ``depthgrasp serve``, a tiny spec."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx

from tests.process_support import REPO, ServerProcess, free_port, stop_process  # noqa: F401 - free_port

TINY_CAMERA = {"width": 64, "height": 64, "fx": 150.0, "fy": 150.0, "cx": 31.5, "cy": 31.5}


def tiny_body(objects: str, samples: int, shard_size: int, **kw) -> dict:
    """A ``POST /datasets`` body that plans and renders in seconds (64 x 64 images, 12 antipodal grasps)."""
    body = {"objects": objects, "samples_per_object": samples, "shard_size": shard_size,
            "planner": "antipodal", "grasps_per_object": 12, "seed": 1, "camera": TINY_CAMERA}
    body.update(kw)
    return body


def service_env(home: Path, broker: str | None, **extra: str) -> dict:
    """The environment of every process of one test service (no inherited DEPTHGRASP_* settings)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("DEPTHGRASP_")}
    env.update({"DEPTHGRASP_HOME": str(home), "DEPTHGRASP_STALE_AFTER_S": "6", "DEPTHGRASP_LEASE_S": "4",
                "DEPTHGRASP_RECONCILE_INTERVAL_S": "1", "DEPTHGRASP_API_COORDINATOR_INTERVAL_S": "1",
                "DEPTHGRASP_VISIBILITY_TIMEOUT_S": "60", "DEPTHGRASP_API_LOAD_MODEL_ON_STARTUP": "false"})
    if broker:
        env["DEPTHGRASP_BROKER_URL"] = broker
    env.update(extra)
    return env


class Worker:
    """``depthgrasp worker`` in a subprocess, its log in a file."""

    def __init__(self, env: dict, log: Path, queues: str = "plan,generate"):
        self.log = log
        self.fh = open(log, "w")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen([sys.executable, "-m", "services.cli.main", "worker", "--queues", queues,
                                      "--log-level", "INFO"], env=env, cwd=REPO, stdout=self.fh,
                                     stderr=subprocess.STDOUT)

    def text(self) -> str:
        return self.log.read_text(errors="replace")

    def running_shard_task(self) -> bool:
        """A generate_shard task was received and has not finished."""
        text = self.text()
        received = set(re.findall(r"Task depthgrasp\.generate_shard\[([0-9a-f-]+)\] received", text))
        finished = set(re.findall(r"Task depthgrasp\.generate_shard\[([0-9a-f-]+)\] (?:succeeded|raised)",
                                  text))
        finished |= set(re.findall(r"Discarding revoked task: depthgrasp\.generate_shard\[([0-9a-f-]+)\]",
                                   text))
        return bool(received - finished)

    def received(self, task: str = "generate_shard") -> int:
        return len(re.findall(rf"Task depthgrasp\.{task}\[[0-9a-f-]+\] received", self.text()))

    def revoked(self) -> int:
        return len(re.findall(r"Discarding revoked task", self.text()))

    def skipped_cancelled(self) -> int:
        """Shard tasks that ran after their run was cancelled and returned without rendering."""
        return len(re.findall(r"succeeded in [0-9.e-]+s: \{'skipped': True, 'reason': 'cancelled'\}",
                              self.text()))

    def shards_done(self) -> int:
        return len(re.findall(r"Task depthgrasp\.generate_shard\[[0-9a-f-]+\] succeeded", self.text()))

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()

    def stop(self) -> None:
        stop_process(self.proc, 20)
        self.fh.close()


class Server(ServerProcess):
    """``depthgrasp serve`` on a free port (with its embedded worker when no broker is configured)."""

    name = "depthgrasp serve"
    stop_timeout = 30.0

    def __init__(self, env: dict, log: Path, workers: int = 1):
        super().__init__(["services.cli.main", "serve", "--port", "{port}", "--workers", str(workers),
                          "--log-level", "warning"], env, log, ready="/healthz")
        self.client = httpx.Client(base_url=self.url, timeout=30)

    def stop(self) -> None:
        self.client.close()
        super().stop()


def wait_for(get, until, timeout_s: float, what: str, step_s: float = 0.3):
    """Poll ``get()`` until ``until(value)``; AssertionError with the last value after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    value = get()
    while not until(value):
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}: {value}")
        time.sleep(step_s)
        value = get()
    return value
