"""docker-compose.yml and deploy/k8s name only commands and settings that exist (no Docker, no cluster)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from services.api.settings import ApiSettings
from services.cli.main import build_app
from shared.generation.settings import GenerationSettings
from shared.store.location import S3Settings

REPO = Path(__file__).resolve().parents[2]
KNOWN = ({"DEPTHGRASP_HOME", "DEPTHGRASP_PLAN_CACHE"}
         | {f"DEPTHGRASP_{f.upper()}" for f in GenerationSettings.model_fields}
         | {f"DEPTHGRASP_API_{f.upper()}" for f in ApiSettings.model_fields}
         | {f"DEPTHGRASP_S3_{f.upper()}" for f in S3Settings.model_fields})


def _check_command(cmd: list[str]) -> None:
    if cmd[0] == "depthgrasp":
        result = CliRunner().invoke(build_app(), [*cmd[1:], "--help"])
        assert result.exit_code == 0, (cmd, result.output)
        if "worker" in cmd and "--queues" in cmd:
            from services.cli.worker import parse_queues

            parse_queues(cmd[cmd.index("--queues") + 1])
    elif cmd[0] == "celery" or "celery -A" in " ".join(cmd):
        assert "workers.celery_app" in " ".join(cmd)


def _compose() -> dict:
    return yaml.safe_load((REPO / "docker-compose.yml").read_text())


def test_compose_commands_and_settings_exist():
    services = _compose()["services"]
    assert {"redis", "s3", "api", "worker", "trainer"} <= set(services)
    for name, svc in services.items():
        assert "healthcheck" in svc or name == "s3-bucket", name
        env = svc.get("environment", {})
        for key in env:
            assert not key.startswith("DEPTHGRASP_") or key in KNOWN, (name, key)
        if isinstance(svc.get("command"), list) and svc["command"][0] in ("depthgrasp", "celery"):
            _check_command(svc["command"])
    assert "ports" not in services["redis"] and "--appendonly" in services["redis"]["command"]
    assert ":latest" not in services["s3"]["image"]
    for svc in ("api", "worker", "trainer"):
        assert all(d["condition"] in ("service_healthy", "service_completed_successfully")
                   for d in services[svc]["depends_on"].values())


def test_k8s_commands_and_settings_exist():
    docs = [d for f in sorted((REPO / "deploy" / "k8s").glob("*.yaml"))
            for d in yaml.safe_load_all(f.read_text()) if d]
    kinds = {d["kind"] for d in docs}
    assert {"Deployment", "Service", "ConfigMap", "Secret"} <= kinds
    assert kinds & {"HorizontalPodAutoscaler", "ScaledObject"}
    for d in docs:
        if d["kind"] in ("ConfigMap", "Secret"):
            for key in d.get("data", {}) | d.get("stringData", {}):
                assert key in KNOWN, key
        if d["kind"] == "Deployment":
            for c in d["spec"]["template"]["spec"]["containers"]:
                _check_command(c["command"])


@pytest.mark.skipif(shutil.which("docker-compose") is None, reason="docker-compose (1.29, no engine) absent")
def test_compose_file_parses():
    env = {"S3_KEY": "k", "S3_SECRET": "s", "DEPTHGRASP_API_KEY": "x", "PATH": "/usr/bin:/bin"}
    out = subprocess.run(["docker-compose", "-f", str(REPO / "docker-compose.yml"), "config", "-q"], env=env,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
