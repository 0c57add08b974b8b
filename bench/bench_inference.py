"""Benchmark of the inference service (issue 6 targets).

    .venv/bin/python -m bench.bench_inference [--requests 300] [--concurrent 4] [--json out.json]
        [--ref-root DIR]                   # interleave a second server running the code in DIR (old code)

(``bench/bench_choices.py`` checks that another checkout's code picks the same grasps and times the stages
in process.)

Starts a real uvicorn (``services.api.app:create_app``) in a subprocess and talks to it with a real
HTTP client (httpx, keep-alive), as a robot would:

* ``POST /grasp`` with a 200 x 200 16-bit PNG and the default policy at 1 client: p50 (target <= 30 ms)
  and p99 (target <= 80 ms) of the client-side latency; the same with ``model=pretrained`` (the regression
  network alone) and ``model=heuristic``;
* throughput (requests/s) at ``--concurrent`` clients (4), each with its own connection;
* ``POST /grasp`` with a 640 x 480 PNG end to end (p50 / p99);
* AVPP alone, in-process, on the 200 x 200 image's depth points (target <= 5 ms), exact and iterative,
  for a grasp that needs no shift, one that needs a shift, and a worst case where all 40,000 pixels are
  valid and lie in front of the hand.

The model is the bundled one when ``training/pretrained/`` holds it, else an untrained LiteNet registered in
a temporary registry (the same network, so the same compute). Uses a temporary DEPTHGRASP_HOME.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from bench.common import emit
from tests.integration.test_api_support import LiveServer


def _percentiles(ms: list[float]) -> dict:
    a = np.asarray(ms)
    return {"n": int(a.size), "p50_ms": float(np.percentile(a, 50)), "p90_ms": float(np.percentile(a, 90)),
            "p99_ms": float(np.percentile(a, 99)), "mean_ms": float(a.mean()), "max_ms": float(a.max())}


def _scene_depths():
    """A pybullet_data object at a sampled pose, rendered by the training camera and a 640 x 480 one."""
    from shared.geometry.camera import CameraIntrinsics
    from shared.objects.catalogue import Catalogue
    from shared.rendering.poses import PoseSamplerConfig, sample_object_pose
    from shared.rendering.pybullet_renderer import PyBulletRenderer

    obj = Catalogue().load("rnd-000")
    train, kinect = CameraIntrinsics(), CameraIntrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    T = sample_object_pose(obj.mesh.convex_hull.vertices, obj.mass.center_of_mass, train, PoseSamplerConfig(),
                           np.random.default_rng(0))
    d_train = PyBulletRenderer(train).render(obj, T)
    d_kinect = PyBulletRenderer(kinect).render(obj, T)
    return obj, T, (train, d_train), (kinect, d_kinect)


def _model_setup(home: Path) -> str:
    from training.predictor import PRETRAINED_DIR

    if (PRETRAINED_DIR / "model.pt").is_file():
        return "bundled pretrained model (training/pretrained/)"
    import torch

    from training.nets import build_net
    from training.registry import ModelRecord, ModelRegistry, new_model_id, now_iso

    torch.manual_seed(0)
    reg = ModelRegistry(home / "models")
    rec = ModelRecord(id=new_model_id("lite"), arch="lite", status="complete", created=now_iso(),
                      config={"hand": "panda", "note": "untrained, benchmark only"})
    reg.save_model(rec, build_net("lite").state_dict())
    reg.save_record(rec)
    return f"untrained LiteNet {rec.id} (no bundled model yet; same network, same compute)"


def _form(camera) -> dict:
    return {"fx": str(camera.fx), "fy": str(camera.fy), "cx": str(camera.cx), "cy": str(camera.cy)}


def _run_sequential(url: str, png: bytes, form: dict, n: int, warmup: int = 20) -> tuple[dict, dict]:
    import httpx

    lat: list[float] = []
    stages: dict[str, list[float]] = {}
    with httpx.Client(base_url=url, timeout=30) as client:
        for i in range(warmup + n):
            t0 = time.perf_counter()
            r = client.post("/grasp", files={"depth": ("d.png", png, "image/png")}, data=form)
            dt = (time.perf_counter() - t0) * 1e3
            if r.status_code != 200:
                raise SystemExit(f"POST /grasp failed: {r.status_code} {r.text}")
            if i >= warmup:
                lat.append(dt)
                for k, v in r.json()["timings_ms"].items():
                    stages.setdefault(k, []).append(v)
    return _percentiles(lat), {k: float(np.median(v)) for k, v in stages.items()}


def _run_interleaved(servers: dict[str, LiveServer], png: bytes, form: dict, n: int, block: int = 10,
                     warmup: int = 20) -> dict:
    """``n`` sequential requests to each of ``servers`` (label -> server), in alternating blocks of
    ``block``, so that both see the same load; percentiles, the server's CPU per request (``cpu_ms``) and
    median stage times per label."""
    import httpx

    urls = {k: s.url for k, s in servers.items()}
    lat: dict[str, list[float]] = {k: [] for k in urls}
    cpu: dict[str, float] = {k: 0.0 for k in urls}
    stages: dict[str, dict[str, list[float]]] = {k: {} for k in urls}
    clients = {k: httpx.Client(base_url=u, timeout=30) for k, u in urls.items()}
    try:
        for client in clients.values():
            for _ in range(warmup):
                client.post("/grasp", files={"depth": ("d.png", png, "image/png")}, data=form)
        while any(len(v) < n for v in lat.values()):
            for label, client in clients.items():
                cpu0 = servers[label].cpu_s()
                for _ in range(min(block, n - len(lat[label]))):
                    t0 = time.perf_counter()
                    r = client.post("/grasp", files={"depth": ("d.png", png, "image/png")}, data=form)
                    dt = (time.perf_counter() - t0) * 1e3
                    if r.status_code != 200:
                        raise SystemExit(f"POST /grasp failed on {label}: {r.status_code} {r.text}")
                    lat[label].append(dt)
                    for k, v in r.json()["timings_ms"].items():
                        stages[label].setdefault(k, []).append(v)
                cpu[label] += servers[label].cpu_s() - cpu0
    finally:
        for client in clients.values():
            client.close()
    return {label: {**_percentiles(lat[label]), "cpu_ms": cpu[label] * 1e3 / max(1, len(lat[label])),
                    "stages_median_ms": {k: round(float(np.median(v)), 3) for k, v in stages[label].items()}}
            for label in urls}


def _run_concurrent(url: str, png: bytes, form: dict, clients: int, per_client: int) -> dict:
    import httpx

    lat: list[float] = []
    lock = threading.Lock()
    start = threading.Barrier(clients)

    def worker() -> None:
        with httpx.Client(base_url=url, timeout=60) as client:
            for _ in range(5):  # warm the connection
                client.post("/grasp", files={"depth": ("d.png", png, "image/png")}, data=form)
            start.wait()
            for _ in range(per_client):
                t0 = time.perf_counter()
                r = client.post("/grasp", files={"depth": ("d.png", png, "image/png")}, data=form)
                dt = (time.perf_counter() - t0) * 1e3
                assert r.status_code == 200, r.text
                with lock:
                    lat.append(dt)

    t0 = time.perf_counter()
    with concurrent.futures.ThreadPoolExecutor(clients) as pool:
        futures = [pool.submit(worker) for _ in range(clients)]
        for f in futures:
            f.result()
    wall = time.perf_counter() - t0
    out = _percentiles(lat)
    out["clients"] = clients
    out["throughput_rps"] = len(lat) / wall  # includes each client's 5 warm-up requests in the wall time
    return out


def _time(fn, n: int) -> tuple[list[float], list[float]]:
    """Wall and CPU (this thread) milliseconds of ``n`` calls of ``fn``. On a shared machine the CPU time
    is what the code costs; the wall time adds waiting for a core."""
    fn()
    wall, cpu = [], []
    for _ in range(n):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        cpu.append((time.thread_time() - c0) * 1e3)
        wall.append((time.perf_counter() - t0) * 1e3)
    return wall, cpu


def _timed_stats(fn, n: int) -> dict:
    wall, cpu = _time(fn, n)
    stats = _percentiles(wall)
    stats.update(cpu_p50_ms=float(np.percentile(cpu, 50)), cpu_p99_ms=float(np.percentile(cpu, 99)))
    return stats


def _avpp_bench(obj, T_cam_obj, camera, depth, n: int) -> dict:
    """AVPP alone on the 200 x 200 image (primitives from depth included in the time)."""
    from shared.avpp import AvppConfig, avpp, depth_primitives
    from shared.geometry.pose import make_pose
    from shared.hands import load_hand

    hand = load_hand("panda")
    com = T_cam_obj[:3, :3] @ obj.mass.center_of_mass + T_cam_obj[:3, 3]
    z = com / np.linalg.norm(com)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1)
    cases = {
        "free (GCP 25 cm before the object)": make_pose(R, com - 0.25 * z),
        "collides (GCP 5 cm beyond the COM)": make_pose(R, com + 0.05 * z),
    }
    full = np.where(depth > 0, depth, np.float32(com[2] + 0.15)).astype(np.float32)
    out = {}
    for label, T in cases.items():
        for method in ("exact", "iterative"):
            def run(T=T, method=method, d=depth):
                pts, half = depth_primitives(d, camera)
                return avpp(hand, T, pts, half_sizes=half, config=AvppConfig(method=method))

            res = run()
            stats = _timed_stats(run, n)
            stats.update(points=int((depth > 0).sum()), shift_m=res.shift_m, iterations=res.iterations)
            out[f"{label}, {method}"] = stats

    def run_full():
        pts, half = depth_primitives(full, camera)
        return avpp(hand, cases["collides (GCP 5 cm beyond the COM)"], pts, half_sizes=half,
                    config=AvppConfig(method="exact"))

    res = run_full()
    stats = _timed_stats(run_full, n)
    stats.update(points=int((full > 0).sum()), shift_m=res.shift_m, iterations=0)
    out["worst case: all 40,000 pixels valid (wall 15 cm behind), collides, exact"] = stats
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--requests", type=int, default=300)
    ap.add_argument("--concurrent", type=int, default=4)
    ap.add_argument("--avpp-repeats", type=int, default=300)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--ref-root", type=Path, default=None,
                    help="a checkout of older code (e.g. a git worktree): its server is timed interleaved "
                         "with this one's (200 x 200 and 640 x 480, default policy)")
    args = ap.parse_args(argv)

    home = Path(tempfile.mkdtemp(prefix="dg-bench-inference-"))
    os.environ["DEPTHGRASP_HOME"] = str(home)
    from shared.inference.depth_io import encode_png16

    model = _model_setup(home)
    obj, T_cam_obj, (cam200, d200), (cam640, d640) = _scene_depths()
    png200, png640 = encode_png16(d200), encode_png16(d640)
    results: dict = {"model": model, "machine": f"{os.cpu_count()} CPUs, load {os.getloadavg()}",
                     "object": obj.name, "object_pixels_200": int((d200 > 0).sum()),
                     "object_pixels_640": int((d640 > 0).sum())}
    if args.ref_root is not None:
        return _main_interleaved(args, home, results, (cam200, png200), (cam640, png640))
    server = LiveServer(home)
    try:
        results["grasp_200_1client"], results["stages_200_median_ms"] = _run_sequential(
            server.url, png200, _form(cam200), args.requests)
        for other in ("pretrained", "heuristic"):  # the regression network alone, the geometric baseline
            results[f"grasp_200_1client_model_{other}"], _ = _run_sequential(
                server.url, png200, {**_form(cam200), "model": other}, max(50, args.requests // 3))
        results["grasp_200_concurrent"] = _run_concurrent(
            server.url, png200, _form(cam200), args.concurrent, max(10, args.requests // args.concurrent))
        results["grasp_640x480_1client"], results["stages_640_median_ms"] = _run_sequential(
            server.url, png640, _form(cam640), max(50, args.requests // 3))
    finally:
        server.stop()
    results["avpp_alone_200"] = _avpp_bench(obj, T_cam_obj, cam200, d200, args.avpp_repeats)
    results["load_after"] = os.getloadavg()
    return emit(results, args.json)


def _main_interleaved(args, home: Path, results: dict, view200, view640) -> dict:
    """The default policy served by this checkout ("new") and by ``args.ref_root`` ("old"), timed in
    alternating blocks of requests (the same load for both)."""
    servers = {"new": LiveServer(home, log_name="uvicorn-new.log"),
               "old": LiveServer(home, root=args.ref_root.resolve(), log_name="uvicorn-old.log")}
    try:
        (cam200, png200), (cam640, png640) = view200, view640
        results["grasp_200_1client"] = _run_interleaved(servers, png200, _form(cam200), args.requests)
        results["grasp_640x480_1client"] = _run_interleaved(servers, png640, _form(cam640),
                                                            max(50, args.requests // 3))
    finally:
        for server in servers.values():
            server.stop()
    results["load_after"] = os.getloadavg()
    return emit(results, args.json)


if __name__ == "__main__":
    main()
