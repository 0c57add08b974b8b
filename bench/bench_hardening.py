"""Hardening probes of the HTTP API (issue 12, "Requests"): each starts a fresh ``depthgrasp serve``.

Probes (``--probe``, several allowed; default all):

* ``big``: one 4096 x 4096 16-bit PNG upload, then 8 at once: status, time, server peak RSS;
* ``max``: the largest image the server accepts by default, every pixel valid: time, peak RSS;
* ``load``: ``--clients`` (96) looping ``POST /grasp`` clients for ``--seconds`` while one prober times
  ``/healthz`` every 50 ms: /grasp status counts, p50 / p99 of the 200s, /healthz p50 / p99 / max;
* ``slowloris``: 1,000 connections that send half a request header and stop: server open files,
  RSS and how long until the server closes them; /healthz latency meanwhile;
* ``bodies``: 30 ``POST /grasp`` that declare 15 MiB and send 15 MiB - 64 KiB: peak RSS, open files,
  time until closed;
* ``errors``: 404 for an unknown model and /readyz with a missing default model (does a message name a
  filesystem path?), /readyz against a hung S3 endpoint (time, server threads before / after).

Usage (repo root): ``python -m bench.bench_hardening --label after [--probe load] [--json out.json]``.
Server-side figures are read from ``/proc/<pid>`` of the uvicorn process (Linux only).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import cast

import numpy as np

from tests.process_support import REPO, ServerProcess, free_port

MIB = 1024 * 1024


# ---------------------------------------------------------------- server and /proc
class Server(ServerProcess):
    """``python -m services.cli.main serve`` on a free port with its own DEPTHGRASP_HOME (removed by stop)."""

    name = "depthgrasp serve"
    stop_timeout = 15.0

    def __init__(self, env: dict | None = None):
        import httpx

        self.home = Path(tempfile.mkdtemp(prefix="dg-bench-home-"))
        full = dict(os.environ, DEPTHGRASP_HOME=str(self.home), **(env or {}))
        super().__init__(["services.cli.main", "serve", "--port", "{port}", "--log-level", "warning"], full,
                         self.home / "serve.log", cwd=REPO, ready="/healthz", timeout=90)
        httpx.get(self.url + "/readyz", timeout=10)  # loads the model (a 503 is an answer too)

    def status(self) -> dict:
        out = {}
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = int(value.split()[0]) / 1024  # MiB
            elif key == "Threads":
                out[key] = int(value)
        out["fds"] = len(os.listdir(f"/proc/{self.proc.pid}/fd"))
        return out

    def stop(self) -> None:
        super().stop()
        shutil.rmtree(self.home, ignore_errors=True)


class Nginx:
    """nginx with ``deploy/nginx/depthgrasp.conf`` in front of ``server`` (free port, temp prefix)."""

    def __init__(self, server: Server):
        exe = shutil.which("nginx") or "/usr/sbin/nginx"
        self.prefix = Path(tempfile.mkdtemp(prefix="dg-bench-nginx-"))
        self.prefix.chmod(0o755)  # nginx workers run as an unprivileged user: they write body temp files here
        self.port = free_port()
        conf = (REPO / "deploy" / "nginx" / "depthgrasp.conf").read_text()
        conf = conf.replace("listen 80;", f"listen 127.0.0.1:{self.port};")
        conf = conf.replace("server 127.0.0.1:8000", f"server 127.0.0.1:{server.port}")
        (self.prefix / "site.conf").write_text(conf)
        (self.prefix / "logs").mkdir()
        p = self.prefix
        (p / "nginx.conf").write_text(
            f"worker_processes 1; pid {p}/nginx.pid; error_log {p}/logs/error.log warn;\n"
            "events { worker_connections 4096; }\n"
            f"http {{ access_log off; client_body_temp_path {p}/body; proxy_temp_path {p}/proxy;\n"
            f"fastcgi_temp_path {p}/f; uwsgi_temp_path {p}/u; scgi_temp_path {p}/s;\n"
            f"include {p}/site.conf; }}\n")
        subprocess.run([exe, "-p", str(p), "-c", str(p / "nginx.conf")], check=True)
        self.exe = exe
        time.sleep(0.5)

    def stop(self) -> None:
        conf = str(self.prefix / "nginx.conf")
        subprocess.run([self.exe, "-p", str(self.prefix), "-c", conf, "-s", "stop"], check=False)
        time.sleep(0.5)
        shutil.rmtree(self.prefix, ignore_errors=True)


class PeakSampler:
    """Sample the server's RSS every 10 ms in a thread; ``peak`` MiB above ``base``."""

    def __init__(self, server: Server):
        self.server, self.peak, self.base = server, 0.0, server.status()["VmRSS"]
        self.peak_fds = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            try:
                st = self.server.status()
            except (FileNotFoundError, ProcessLookupError):
                return
            self.peak = max(self.peak, st["VmRSS"])
            self.peak_fds = max(self.peak_fds, st["fds"])
            time.sleep(0.01)

    def stop(self) -> dict:
        self._stop.set()
        self._thread.join()
        return {"rss_base_mib": round(self.base), "rss_peak_mib": round(self.peak),
                "rss_added_mib": round(self.peak - self.base), "fds_peak": self.peak_fds}


# ---------------------------------------------------------------- images
def _png(depth_m: np.ndarray) -> bytes:
    from shared.inference.depth_io import encode_png16

    return encode_png16(depth_m)


def big_png(side: int = 4096) -> tuple[bytes, dict]:
    """A ``side`` x ``side`` depth PNG: a 0.6 m plane with a box in the middle (compresses to ~40 KiB)."""
    depth = np.full((side, side), 0.6, np.float32)
    q = side // 3
    depth[q:2 * q, q:2 * q] = 0.5
    f = 525.0 * side / 640
    return _png(depth), {"fx": str(f), "fy": str(f), "cx": str(side / 2 - 0.5), "cy": str(side / 2 - 0.5)}


def full_png(width: int, height: int) -> tuple[bytes, dict]:
    """Every pixel valid, nothing compresses: a noisy table 0.6 m away seen from above with a
    0.08 m box (300 x 180 px) in the middle. The pipeline's worst case at this size."""
    rng = np.random.default_rng(0)
    y = np.arange(height, dtype=np.float32)[:, None]
    depth = 0.6 + 0.00005 * y + rng.uniform(0, 0.001, (height, width)).astype(np.float32)
    cy, cx = height // 2, width // 2
    depth[cy - 150:cy + 150, cx - 90:cx + 90] = 0.52 + rng.uniform(0, 0.001, (300, 180))
    f = 525.0 * width / 640
    return _png(depth), {"fx": str(f), "fy": str(f), "cx": str(width / 2 - 0.5), "cy": str(height / 2 - 0.5)}


def scene_png() -> tuple[bytes, dict]:
    """A rendered 640 x 480 Kinect view of a capsule on nothing (the tests' upload)."""
    import trimesh

    from shared.geometry.camera import CameraIntrinsics
    from shared.geometry.pose import make_pose
    from shared.rendering.pybullet_renderer import PyBulletRenderer

    cam = CameraIntrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    mesh = trimesh.creation.capsule(height=0.07, radius=0.025)
    depth = PyBulletRenderer(cam).render(mesh, make_pose(np.eye(3), np.array([0.02, -0.01, 0.45])))
    return _png(depth), {"fx": "525", "fy": "525", "cx": "319.5", "cy": "239.5"}


def _post(url: str, png: bytes, form: dict, timeout: float = 120.0):
    import httpx

    t0 = time.perf_counter()
    try:
        r = httpx.post(url + "/grasp", files={"depth": ("d.png", png, "image/png")}, data=form,
                       timeout=timeout)
        return r.status_code, time.perf_counter() - t0, r.text[:200]
    except httpx.HTTPError as exc:
        return type(exc).__name__, time.perf_counter() - t0, str(exc)[:200]


def _pct(values, q) -> float | None:
    if not values:
        return None
    return float(np.percentile(np.asarray(values) * 1e3, q))


def _at_once(srv: Server, png: bytes, form: dict, n: int = 8) -> dict:
    """``n`` uploads at once, one thread each: statuses, wall and slowest milliseconds, server peaks."""
    sampler = PeakSampler(srv)
    results: list = [None] * n

    def run(i):
        results[i] = _post(srv.url, png, form)

    t0 = time.perf_counter()
    threads = [threading.Thread(target=run, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    return {"statuses": sorted(str(r[0]) for r in results), "wall_ms": round(wall * 1e3),
            "max_ms": round(max(r[1] for r in results) * 1e3), **sampler.stop()}


# ---------------------------------------------------------------- probes
def probe_big(env) -> dict:
    png, form = big_png()
    srv = Server(env)
    try:
        sampler = PeakSampler(srv)
        code, dt, text = _post(srv.url, png, form)
        one = {"status": code, "ms": round(dt * 1e3, 1), **sampler.stop(), "png_kib": round(len(png) / 1024)}
        time.sleep(0.5)
        eight = _at_once(srv, png, form)
        seq = _sequential(srv.url, png, form, 20)
        return {"one": one, "message": text[:160], "eight": eight, "keepalive_x20": seq}
    finally:
        srv.stop()


def _server_seconds(url: str, route: str = "/grasp") -> tuple[float, int]:
    """(sum of seconds, count) of the server's own request-duration histogram for ``route``."""
    import httpx

    total, count = 0.0, 0
    for line in httpx.get(url + "/metrics", timeout=10).text.splitlines():
        if f'route="{route}"' in line and line.startswith("depthgrasp_http_request_duration_seconds_sum"):
            total = float(line.split()[-1])
        if f'route="{route}"' in line and line.startswith("depthgrasp_http_request_duration_seconds_count"):
            count = int(float(line.split()[-1]))
    return total, count


def _sequential(url: str, png: bytes, form: dict, n: int) -> dict:
    """``n`` requests one after another on one keep-alive connection: client and server-side times."""
    import httpx

    s0, c0 = _server_seconds(url)
    times: list[float] = []
    codes: dict[str, int] = {}
    with httpx.Client(base_url=url, timeout=120) as client:
        for _ in range(n):
            t0 = time.perf_counter()
            r = client.post("/grasp", files={"depth": ("d.png", png, "image/png")}, data=form)
            times.append(time.perf_counter() - t0)
            codes[str(r.status_code)] = codes.get(str(r.status_code), 0) + 1
    s1, c1 = _server_seconds(url)
    return {"codes": codes, "client_p50_ms": _pct(times, 50), "client_max_ms": _pct(times, 100),
            "server_mean_ms": round((s1 - s0) / max(1, c1 - c0) * 1e3, 2)}


def probe_max(env, width: int, height: int) -> dict:
    png, form = full_png(width, height)
    srv = Server(env)
    try:
        _post(srv.url, *scene_png())  # warm up
        sampler = PeakSampler(srv)
        code, dt, text = _post(srv.url, png, form)
        one = {"size": f"{width}x{height}", "png_kib": round(len(png) / 1024), "status": code,
               "ms": round(dt * 1e3, 1), **sampler.stop(), "message": text[:160]}
        time.sleep(0.5)
        one["eight"] = _at_once(srv, png, form)
        return one
    finally:
        srv.stop()


async def _load(url: str, png: bytes, form: dict, clients: int, seconds: float) -> dict:
    import httpx

    grasp_ms: list[float] = []
    codes: dict[str, int] = {}
    stop_at = time.perf_counter() + seconds
    limits = httpx.Limits(max_connections=clients + 8, max_keepalive_connections=clients + 8)
    async with httpx.AsyncClient(base_url=url, timeout=30.0, limits=limits) as client:

        async def worker():
            while time.perf_counter() < stop_at:
                t0 = time.perf_counter()
                try:
                    r = await client.post("/grasp", files={"depth": ("d.png", png, "image/png")}, data=form)
                    key = str(r.status_code)
                    if r.status_code == 200:
                        grasp_ms.append(time.perf_counter() - t0)
                    elif r.status_code == 503:  # as told, but not past the end of the run
                        wait = float(r.headers.get("retry-after", "1"))
                        await asyncio.sleep(max(0.0, min(wait, stop_at - time.perf_counter())))
                except httpx.HTTPError as exc:
                    key = type(exc).__name__
                codes[key] = codes.get(key, 0) + 1

        # /healthz is timed from its own process: the 96 clients' event loop would delay its replies
        prober = subprocess.Popen([sys.executable, "-m", "bench.bench_hardening", "--healthz-prober", url,
                                   str(seconds)], cwd=REPO, stdout=subprocess.PIPE, text=True)
        t0 = time.perf_counter()
        await asyncio.gather(*[worker() for _ in range(clients)])
        wall = time.perf_counter() - t0
        probed = json.loads(prober.communicate(timeout=120)[0])
        health, health_fail = probed["ok_s"], probed["fail"]
    return {"clients": clients, "seconds": round(wall, 1), "codes": codes,
            "grasp_ok_per_s": round(len(grasp_ms) / wall, 1),
            "grasp_p50_ms": _pct(grasp_ms, 50), "grasp_p99_ms": _pct(grasp_ms, 99),
            "healthz_n": len(health), "healthz_fail": health_fail, "healthz_p50_ms": _pct(health, 50),
            "healthz_p99_ms": _pct(health, 99), "healthz_max_ms": _pct(health, 100)}


def healthz_prober(url: str, seconds: float) -> None:
    """Time GET /healthz every 50 ms on one keep-alive connection; print {"ok_s": [...], "fail": n}."""
    import httpx

    ok, fail = [], 0
    stop_at = time.perf_counter() + seconds
    with httpx.Client(base_url=url, timeout=30.0) as client:
        while time.perf_counter() < stop_at:
            t0 = time.perf_counter()
            try:
                if client.get("/healthz").status_code == 200:
                    ok.append(time.perf_counter() - t0)
                else:
                    fail += 1
            except httpx.HTTPError:
                fail += 1
            time.sleep(0.05)
    print(json.dumps({"ok_s": ok, "fail": fail}))


def probe_load(env, clients: int, seconds: float) -> dict:
    png, form = scene_png()
    srv = Server(env)
    try:
        _post(srv.url, png, form)
        single = _sequential(srv.url, png, form, 10)
        health_idle = [_healthz_ms(srv.url) for _ in range(10)]
        sampler = PeakSampler(srv)
        out = asyncio.run(_load(srv.url, png, form, clients, seconds))
        out.update(sampler.stop())
        out["one_client"] = single
        out["healthz_idle_p50_ms"] = float(np.median([h for h in health_idle if isinstance(h, float)]))
        return out
    finally:
        srv.stop()


def _healthz_ms(url: str) -> float | str:
    import httpx

    t0 = time.perf_counter()
    try:
        httpx.get(url + "/healthz", timeout=10)
        return round((time.perf_counter() - t0) * 1e3, 1)
    except httpx.HTTPError as exc:
        return type(exc).__name__


def _watch_close(srv: Server, socks: list[socket.socket], limit_s: float) -> dict:
    """Wait until the server closed every socket (or ``limit_s``): when, and peak server figures."""
    import selectors

    sel = selectors.DefaultSelector()
    for s in socks:
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
    open_n, t0 = len(socks), time.perf_counter()
    first_close = None
    health_mid = _healthz_ms(srv.url)
    answers: dict[str, int] = {}
    while time.perf_counter() - t0 < 2.0:  # let the server settle (accept, refuse beyond its cap)
        time.sleep(0.1)
    status_mid = srv.status()
    while open_n and time.perf_counter() - t0 < limit_s:
        for key, _ in sel.select(timeout=0.5):
            try:
                data = cast(socket.socket, key.fileobj).recv(65536)
            except OSError:
                data = b""
            if data:
                line = data.split(b"\r\n", 1)[0].decode(errors="replace")[:40]
                answers[line] = answers.get(line, 0) + 1
                continue
            sel.unregister(key.fileobj)
            open_n -= 1
            first_close = first_close or time.perf_counter() - t0
    closed_after = time.perf_counter() - t0 if not open_n else None
    for s in socks:
        s.close()
    closed = round(closed_after, 1) if closed_after else f"> {limit_s:g} (still open)"
    return {"server_closed_all_after_s": closed,
            "first_close_s": round(first_close, 1) if first_close else None, "still_open": open_n,
            "answers": answers, "server_fds_at_2s": status_mid["fds"],
            "server_rss_at_2s_mib": round(status_mid["VmRSS"]), "healthz_ms_while_open": health_mid}


@contextlib.contextmanager
def _served(env, nginx: bool):
    """A fresh server, behind nginx when ``nginx``: ``(server, the port to connect to)``; stopped after."""
    srv = Server(env)
    proxy = Nginx(srv) if nginx else None
    try:
        yield srv, proxy.port if proxy else srv.port
    finally:
        if proxy:
            proxy.stop()
        srv.stop()


def _closing(out: dict, srv: Server, socks: list[socket.socket], limit_s: float, sampler: PeakSampler,
             nginx: bool) -> dict:
    """``out`` with how the server closed ``socks`` (:func:`_watch_close`), its peaks and its fds after."""
    out.update(_watch_close(srv, socks, limit_s))
    out.update(sampler.stop())
    time.sleep(0.5)
    after = srv.status()
    out["server_fds_after"], out["server_rss_after_mib"] = after["fds"], round(after["VmRSS"])
    out["through_nginx"] = nginx
    return out


def probe_slowloris(env, n: int, limit_s: float, nginx: bool = False) -> dict:
    with _served(env, nginx) as (srv, port):
        base = srv.status()
        sampler = PeakSampler(srv)
        socks, refused = [], 0
        t0 = time.perf_counter()
        for _ in range(n):
            s = socket.socket()
            try:
                s.connect(("127.0.0.1", port))
                s.sendall(b"POST /grasp HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: multipart/form-data")
                socks.append(s)
            except OSError:
                refused += 1
                s.close()
        out = {"connections": n, "connect_refused": refused, "open_s": round(time.perf_counter() - t0, 1),
               "server_fds_before": base["fds"]}
        return _closing(out, srv, socks, limit_s, sampler, nginx)


def probe_bodies(env, n: int, limit_s: float, nginx: bool = False) -> dict:
    with _served(env, nginx) as (srv, port):
        base = srv.status()
        sampler = PeakSampler(srv)
        declared = 15 * MIB
        head = (b"POST /grasp HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                b"Content-Type: multipart/form-data; boundary=b\r\n"
                b"Content-Length: " + str(declared).encode() + b"\r\n\r\n")
        chunk = b"\0" * MIB
        socks, send_err = [], 0

        def fill(s):
            nonlocal send_err
            try:
                s.sendall(head)
                for _ in range(14):
                    s.sendall(chunk)
                s.sendall(chunk[: MIB - 64 * 1024])
            except OSError:
                send_err += 1

        t0 = time.perf_counter()
        threads = []
        for _ in range(n):
            s = socket.socket()
            s.connect(("127.0.0.1", port))
            socks.append(s)
            threads.append(threading.Thread(target=fill, args=(s,), daemon=True))
            threads[-1].start()
        for t in threads:
            t.join(30)
        out = {"bodies": n, "declared_mib": 15, "send_errors": send_err,
               "sent_s": round(time.perf_counter() - t0, 1), "server_fds_before": base["fds"]}
        return _closing(out, srv, socks, limit_s, sampler, nginx)


def _hung_listener() -> tuple[socket.socket, int]:
    """A TCP listener that accepts connections (kernel backlog) and never answers: a hung S3 endpoint."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(64)
    return s, s.getsockname()[1]


def probe_errors(env) -> dict:
    import httpx

    out: dict = {}
    srv = Server(env)
    try:
        png, form = scene_png()
        r = httpx.post(srv.url + "/grasp", files={"depth": ("d.png", png, "image/png")},
                       data={**form, "model": "lite-missing"}, timeout=30)
        out["unknown_model"] = {"status": r.status_code, "message": r.json()["error"]["message"]}
    finally:
        srv.stop()
    srv = Server({**env, "DEPTHGRASP_API_DEFAULT_MODEL": "lite-missing"})
    try:
        r = httpx.get(srv.url + "/readyz", timeout=30)
        out["readyz_missing_model"] = {"status": r.status_code, "message": r.json()["error"]["message"][:200]}
    finally:
        srv.stop()
    hung, port = _hung_listener()
    s3env = {**env, "DEPTHGRASP_API_STORE_URL": "s3://bucket/store", "DEPTHGRASP_S3_ENDPOINT": f"http://127.0.0.1:{port}",
             "DEPTHGRASP_S3_KEY": "k", "DEPTHGRASP_S3_SECRET": "s", "AWS_EC2_METADATA_DISABLED": "true"}
    srv = Server(s3env)
    try:
        before = srv.status()["Threads"]
        times: list[float] = []
        codes: list[int | str] = []
        for _ in range(3):
            t0 = time.perf_counter()
            try:
                r = httpx.get(srv.url + "/readyz", timeout=120)
                codes.append(r.status_code)
                msg = r.json().get("error", {}).get("message", "")[:200]
            except httpx.HTTPError as exc:
                codes.append(type(exc).__name__)
                msg = ""
            times.append(round(time.perf_counter() - t0, 2))
        right_after = srv.status()["Threads"]
        time.sleep(5)
        out["readyz_hung_s3"] = {"statuses": codes, "seconds": times, "threads_before": before,
                                 "threads_right_after": right_after,
                                 "threads_5s_later": srv.status()["Threads"],
                                 "message": msg}
    finally:
        srv.stop()
        hung.close()
    return out


def probe_metrics(env, methods: int = 3000, disconnects: int = 30) -> dict:
    """``methods`` requests with made-up methods and ``disconnects`` uploads abandoned mid-body:
    the size of /metrics and its count of 500s afterwards."""
    import httpx

    srv = Server(env)
    try:
        before = len(httpx.get(srv.url + "/metrics", timeout=10).content)
        with httpx.Client(base_url=srv.url, timeout=10) as client:
            for i in range(methods):
                client.request(f"X{i:05d}", "/grasp")
        for _ in range(disconnects):
            s = socket.create_connection(("127.0.0.1", srv.port))
            s.sendall(b"POST /grasp HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
                      b"Content-Length: 100000\r\n\r\n--b\r\n")
            time.sleep(0.02)
            s.close()
        time.sleep(1.0)
        text = httpx.get(srv.url + "/metrics", timeout=10).text
        counted_500 = sum(float(line.split()[-1]) for line in text.splitlines()
                          if line.startswith("depthgrasp_http_requests_total") and 'status="500"' in line)
        return {"metrics_kib_before": round(before / 1024, 1),
                "metrics_kib_after": round(len(text) / 1024, 1), "status_500_counted": counted_500,
                "methods": methods, "disconnects": disconnects}
    finally:
        srv.stop()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--label", default="run")
    ap.add_argument("--probe", action="append",
                    choices=["big", "max", "load", "slowloris", "bodies", "errors", "metrics"])
    ap.add_argument("--clients", type=int, default=96)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--max-size", default="1944x1200", help="WxH of the 'max' probe's image")
    ap.add_argument("--close-limit", type=float, default=60.0, help="seconds to wait for the server to close")
    ap.add_argument("--json", help="append the results as one JSON line to this file")
    ap.add_argument("--nginx", action="store_true",
                    help="slowloris / bodies through nginx and deploy/nginx/depthgrasp.conf")
    ap.add_argument("--healthz-prober", nargs=2, metavar=("URL", "SECONDS"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.healthz_prober:
        healthz_prober(args.healthz_prober[0], float(args.healthz_prober[1]))
        return
    env = {"OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    probes = args.probe or ["big", "max", "load", "slowloris", "bodies", "errors", "metrics"]
    results = {"label": args.label, "load_avg": os.getloadavg()[0], "cpus": os.cpu_count()}
    for name in probes:
        t0 = time.perf_counter()
        if name == "big":
            results[name] = probe_big(env)
        elif name == "max":
            w, h = (int(v) for v in args.max_size.split("x"))
            results[name] = probe_max(env, w, h)
        elif name == "load":
            results[name] = probe_load(env, args.clients, args.seconds)
        elif name == "slowloris":
            results[name] = probe_slowloris(env, 1000, args.close_limit, args.nginx)
        elif name == "bodies":
            results[name] = probe_bodies(env, 30, args.close_limit, args.nginx)
        elif name == "metrics":
            results[name] = probe_metrics(env)
        else:
            results[name] = probe_errors(env)
        print(json.dumps({name: results[name], "probe_s": round(time.perf_counter() - t0, 1),
                          "load_avg": os.getloadavg()[0]}, default=str), flush=True)
    results["load_avg_end"] = os.getloadavg()[0]
    if args.json:
        with open(args.json, "a") as fh:
            fh.write(json.dumps(results, default=str) + "\n")


if __name__ == "__main__":
    main()
