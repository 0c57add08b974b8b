"""Subprocesses for the tests and the benchmarks (``bench/`` imports this too): a free port, a server
subprocess that is ready when an HTTP path answers 200, stopping a process, the processes of a session."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop_process(proc: subprocess.Popen, timeout: float = 10.0) -> None:
    """SIGTERM, then SIGKILL after ``timeout`` seconds; returns once ``proc`` has ended."""
    if proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


def session_processes(sid: int) -> list[tuple[int, int]]:
    """``(pid, resident kB)`` of the live (not zombie) processes in session ``sid`` (Linux ``/proc``)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == sid and fields[0] != "Z":
                out.append((int(entry.name), int(fields[21]) * os.sysconf("SC_PAGE_SIZE") // 1024))
    return out


class ServerProcess:
    """``python -m ARGS`` on a free port (``{port}`` in ``args`` is replaced), stdout and stderr in ``log``.

    Ready when ``GET ready`` answers 200; ``RuntimeError`` with the log's tail when the process exits first
    or after ``timeout`` seconds (the process is stopped then). ``name`` is what the messages call it.
    """

    name = "server"
    stop_timeout = 10.0

    def __init__(self, args: Sequence[str], env: Mapping[str, str], log: Path, cwd: Path = REPO,
                 ready: str = "/readyz", timeout: float = 60.0):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log = open(log, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen([sys.executable, "-m", *(a.format(port=self.port) for a in args)],
                                     cwd=cwd, env=dict(env), stdout=self.log, stderr=subprocess.STDOUT)
        self._wait(ready, timeout)

    def _wait(self, path: str, timeout: float) -> None:
        import httpx

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                self._fail(f"exited with {self.proc.returncode}")
            try:
                if httpx.get(self.url + path, timeout=1.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        self._fail(f"not ready after {timeout} s")

    def _fail(self, what: str) -> None:
        log = self.read_log()
        ServerProcess.stop(self)  # not a subclass's stop: its own attributes may not exist yet
        raise RuntimeError(f"{self.name} {what}: {log}")

    def read_log(self) -> str:
        """The last 3,000 characters of the log."""
        if not self.log.closed:
            self.log.flush()
        return Path(self.log.name).read_text(errors="replace")[-3000:]

    def alive(self) -> bool:
        return self.proc.poll() is None

    def cpu_s(self) -> float:
        """CPU seconds the server process has used so far, all its threads (Linux ``schedstat``, ns; nan
        elsewhere): per request it is what the code costs, less inflated by load than the wall time."""
        try:
            tasks = Path(f"/proc/{self.proc.pid}/task").iterdir()
            return sum(int((t / "schedstat").read_text().split()[0]) for t in tasks) * 1e-9
        except (OSError, ValueError):
            return float("nan")

    def stop(self) -> None:
        stop_process(self.proc, self.stop_timeout)
        self.log.close()
