"""Issue 12: the container image runs as a non-root user and publishes neither Redis nor the S3 store."""

from __future__ import annotations

from pathlib import Path

DOCKERFILE = Path(__file__).resolve().parents[2] / "deploy" / "Dockerfile"
INTERNAL_PORTS = {"6379", "8333"}  # Redis, the S3 store (SeaweedFS)


def instructions(text: str) -> list[tuple[str, str]]:
    """``(INSTRUCTION, arguments)`` of a Dockerfile: comments dropped, continuation lines joined."""
    out, buf = [], ""
    for raw in text.splitlines():
        line = raw.strip()
        if not buf and (not line or line.startswith("#")):
            continue
        buf += " " + line[:-1] if line.endswith("\\") else " " + line
        if not line.endswith("\\"):
            word, _, args = buf.strip().partition(" ")
            out.append((word.upper(), args.strip()))
            buf = ""
    return out


def test_the_image_runs_as_a_non_root_user():
    steps = instructions(DOCKERFILE.read_text())
    users = [(i, args) for i, (word, args) in enumerate(steps) if word == "USER"]
    assert users, "no USER: the image would run as root"
    last, user = users[-1]
    name = user.split(":")[0]
    assert name not in ("root", "0") and (not name.isdigit() or int(name) > 0), user
    assert name.isdigit(), "a numeric USER lets Kubernetes' runAsNonRoot verify it"
    assert any(word == "RUN" and f"--uid {name}" in args for word, args in steps[:last]), \
        "the user is created in the image"
    assert any(word == "RUN" and "chown" in args and "/data/depthgrasp" in args
               for word, args in steps[:last]), "DEPTHGRASP_HOME is writable by the user"
    assert any(word in ("CMD", "ENTRYPOINT") for word, _ in steps[last:]), "the command runs after USER"


def test_the_image_exposes_only_the_api():
    steps = instructions(DOCKERFILE.read_text())
    exposed = {p.split("/")[0] for word, args in steps if word == "EXPOSE" for p in args.split()}
    assert exposed == {"8000"} and not exposed & INTERNAL_PORTS


def test_compose_never_publishes_redis_or_s3_on_every_interface():
    import yaml

    compose = yaml.safe_load((DOCKERFILE.parents[1] / "docker-compose.yml").read_text())
    for name, service in compose["services"].items():
        for port in service.get("ports", []):
            spec = str(port.get("published", "")) + ":" + str(port.get("target", "")) \
                if isinstance(port, dict) else str(port)
            host_ip = port.get("host_ip", "") if isinstance(port, dict) else \
                (spec.rsplit(":", 2)[0] if spec.count(":") == 2 else "")
            internal = any(spec.split("/")[0].endswith(p) for p in INTERNAL_PORTS) or \
                any(k in name for k in ("redis", "s3", "seaweed"))
            if internal:
                assert host_ip == "127.0.0.1", f"{name} publishes {port} on every interface"
