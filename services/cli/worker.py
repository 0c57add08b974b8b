"""`depthgrasp worker`: a Celery worker for planning, rendering and training tasks; the embedded worker.

``--queues`` names queues of ``shared.contract`` (``render`` is an alias of ``generate``). The broker comes
from ``DEPTHGRASP_BROKER_URL`` (none: the embedded filesystem transport under ``DEPTHGRASP_HOME``; see
``shared.generation.settings``). :func:`embedded_worker` is the worker ``depthgrasp serve`` starts and stops
with itself when no broker is configured.
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import socket
import subprocess
import sys

import typer

from services.cli.common import console, fail

QUEUE_ALIASES = {"render": "generate"}


def parse_queues(text: str) -> list[str]:
    from shared.contract import TASK_QUEUES

    known = sorted(set(TASK_QUEUES.values()))
    queues = [QUEUE_ALIASES.get(q.strip(), q.strip()) for q in text.split(",") if q.strip()]
    bad = [q for q in queues if q not in known]
    if not queues or bad:
        fail(f"unknown queue(s) {bad or text!r}; known: {', '.join(known)} (render = generate)")
    return list(dict.fromkeys(queues))


def worker(
    queues: str = typer.Option("plan,generate", "--queues", "-Q", help="Comma list: plan, render "
                               "(= generate), train."),
    concurrency: int = typer.Option(1, "--concurrency", "-c", min=1, max=256, help="Worker processes."),
    log_level: str = typer.Option("INFO", "--log-level", help="Celery log level."),
    name: str = typer.Option("", "--name", help="Worker node name (default: dg-PID@host)."),
) -> None:
    """Start a worker on the configured broker (Redis, or the embedded default under DEPTHGRASP_HOME)."""
    qs = parse_queues(queues)
    pool = ["--pool", "solo"] if qs == ["train"] or concurrency == 1 else ["--pool", "prefork"]
    # the Celery app is named, not imported: services never import workers (they share shared.contract)
    argv = [sys.executable, "-m", "celery", "-A", "workers.celery_app", "worker", "-Q", ",".join(qs),
            "--concurrency", str(concurrency), "--prefetch-multiplier", "1", "--loglevel", log_level,
            "-n", name or f"dg-{os.getpid()}@%h", "--without-gossip", "--without-mingle", *pool]
    sys.stdout.flush()
    os.execv(sys.executable, argv)


def is_loopback(host: str) -> bool:
    """True for localhost / 127.x / ::1 (a name is resolved)."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        try:
            return all(ipaddress.ip_address(info[4][0]).is_loopback
                       for info in socket.getaddrinfo(host, None))
        except OSError:
            return False


def check_bind(host: str, api_key: str | None) -> None:
    """Refuse (exit 2) to bind ``host`` beyond loopback without an API key; say so when loopback-only."""
    if api_key:
        return
    if not is_loopback(host):
        fail(f"refusing to serve on {host} without an API key: set DEPTHGRASP_API_KEY (clients send it as "
             "X-API-Key), or bind to 127.0.0.1")
    console.print(f"no DEPTHGRASP_API_KEY set: serving on {host} only (loopback)", highlight=False)


@contextlib.contextmanager
def embedded_worker(concurrency: int = 1, queues: str = "plan,generate"):
    """A ``depthgrasp worker`` subprocess when no broker is configured (embedded default), else nothing."""
    from shared.generation.settings import GenerationSettings

    if not GenerationSettings().embedded:
        yield None
        return
    cmd = [sys.executable, "-m", "services.cli.main", "worker", "--queues", queues, "--concurrency",
           str(concurrency), "--log-level", "WARNING"]
    proc = subprocess.Popen(cmd, preexec_fn=_die_with_parent)
    console.print(f"embedded broker under DEPTHGRASP_HOME: started worker pid {proc.pid}", highlight=False)
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the server exits, however it exits (uvicorn re-raises SIGTERM)."""
    import ctypes
    import signal

    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:  # not Linux: the finally below still stops it on a normal exit
        pass


def register(app: typer.Typer) -> None:
    """Add ``worker`` to ``app``."""
    app.command("worker")(worker)
