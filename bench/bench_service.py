"""Benchmark and must-show runs of the generation service (issue 9).

    .venv/bin/python -m bench.bench_service kill      [--broker redis|embedded] [--objects rnd-900,rnd-901]
    .venv/bin/python -m bench.bench_service embedded  [--objects ...] [--samples-per-object 512]
    .venv/bin/python -m bench.bench_service scale     [--objects rnd-900,...] [--samples-per-object 1000]
    .venv/bin/python -m bench.bench_service latency   [--requests 2000]

* ``kill``: a live ``depthgrasp serve`` and two ``depthgrasp worker`` processes on the real Redis
  (127.0.0.1:6379, database 10) or the embedded broker, default settings (600 s stale timeout, 30 s lease),
  ``POST /datasets``; one worker is SIGKILLed while it is inside a render task; reports the run's end state,
  its sample count, when the dead task was sent again (its lease expired) and ``store verify``.
* ``embedded``: the same run on ``depthgrasp serve`` with no broker configured (embedded worker, no Redis).
* ``scale``: with the grasps planned first (shared plan cache), one run through the service with 1 worker
  process and one with 2 (wall time from ``POST`` to ``done``, which includes finalize + ``store verify``;
  broken down from the run store's times), and ``depthgrasp generate --workers 1|2`` in a fresh process on
  the same spec and plan cache: the 2-vs-1 ratio and the service overhead (service / local - 1).
* ``latency``: p50/p99 of ``GET /datasets/{id}`` (one keep-alive client) while a run renders.

Every mode uses a temporary DEPTHGRASP_HOME and store root; the 1-minute load average is reported.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

REDIS = "redis://127.0.0.1:6379/10"


def _load() -> float:
    return round(os.getloadavg()[0], 2)


def _body(args, **kw) -> dict:
    body = {"objects": args.objects, "samples_per_object": args.samples_per_object,
            "shard_size": args.shard_size, "grasps_per_object": args.grasps, "seed": args.seed}
    body.update(kw)
    return body


def _wait(server, run_id: str, timeout_s: float = 3600, step_s: float = 0.1) -> dict:
    from tests.integration.service_support import wait_for

    return wait_for(lambda: server.client.get(f"/datasets/{run_id}").json(),
                    lambda r: r["status"] in ("done", "failed", "cancelled"), timeout_s, "the run", step_s)


def _post(server, body) -> str:
    r = server.client.post("/datasets", json=body)
    r.raise_for_status()
    return r.json()["id"]


def _verify(url: str, n: int) -> dict:
    """``depthgrasp store verify URL --expect N --json`` in a subprocess: its exit code and report."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "services.cli.main", "store", "verify", url, "--expect",
                          str(n), "--json"], capture_output=True, text=True)
    try:
        report = json.loads(out.stdout)
    except ValueError:
        report = {"stdout": out.stdout[-500:], "stderr": out.stderr[-500:]}
    return {"command": f"depthgrasp store verify STORE --expect {n} --json", "rc": out.returncode,
            "ok": report.get("ok"), "verified_samples": report.get("verified_samples"),
            "problems": report.get("problems", [])[:5]}


def _redis_env(tmp: Path) -> dict:
    import redis

    from tests.integration.service_support import service_env

    redis.Redis.from_url(REDIS).flushdb()
    return service_env(tmp / "home", REDIS, DEPTHGRASP_STORE_ROOT=str(tmp / "stores"))


#: the test settings of service_env (6 s stale timeout, 4 s lease, 1 s coordinator loop) are dropped: the
#: must-show runs use the defaults (600 s stale, 30 s lease, 10 s loop, visibility from the longest task)
TEST_SETTINGS = ("DEPTHGRASP_STALE_AFTER_S", "DEPTHGRASP_LEASE_S", "DEPTHGRASP_RECONCILE_INTERVAL_S",
                 "DEPTHGRASP_API_COORDINATOR_INTERVAL_S", "DEPTHGRASP_VISIBILITY_TIMEOUT_S")


def _defaults(env: dict) -> dict:
    return {k: v for k, v in env.items() if k not in TEST_SETTINGS}


def _run_store(args, env: dict):
    from shared.generation.runstate import RedisRunStore, SqliteRunStore

    if args.broker == "redis":
        import redis

        return RedisRunStore(redis.Redis.from_url(REDIS))
    return SqliteRunStore(str(Path(env["DEPTHGRASP_HOME"]) / "runs.sqlite"))


def kill(args, tmp: Path) -> dict:
    """Two ``depthgrasp worker`` processes, one SIGKILLed inside a render task, on Redis or on the embedded
    broker (no Redis: both workers share the filesystem transport under the server's DEPTHGRASP_HOME)."""
    from tests.integration.service_support import Server, Worker, service_env, wait_for

    env = _defaults(_redis_env(tmp) if args.broker == "redis" else service_env(tmp / "home", None))
    workers = [Worker(env, tmp / f"worker{i}.log") for i in range(2)]
    server = Server(env, tmp / "serve.log", workers=0)
    try:
        t0 = time.perf_counter()
        run_id = _post(server, _body(args))
        victim = wait_for(lambda: next((w for w in workers if w.running_shard_task()), None),
                          lambda w: w is not None, 1800, "a worker inside a render task", step_s=0.05)
        shards_before = server.client.get(f"/datasets/{run_id}").json()["progress"]["shards_done"]
        victim.kill()
        killed_at = time.perf_counter() - t0
        killed_epoch = time.time()
        run = _wait(server, run_id, step_s=0.5)
        seconds = time.perf_counter() - t0
        runs = _run_store(args, env)
        times = runs.times(run_id, tasks=True)
        sends = [what for what, _ in runs.task_ids(run_id)]
        resent = sorted({w for w in sends if sends.count(w) > 1})  # the tasks sent more than once
        return {"mode": "kill", "broker": args.broker, "run": run_id, "status": run["status"],
                "errors": run["errors"], "samples_written": run["progress"]["samples_written"],
                "shards": run["progress"]["shards_total"], "settings": "defaults (stale 600 s, lease 30 s)",
                "killed_worker_pid": victim.proc.pid, "killed_after_s": round(killed_at, 2),
                "shards_done_when_killed": shards_before, "sent_again": resent,
                "sent_again_s_after_kill": [round(times[f"sent:{w}"] - killed_epoch, 1) for w in resent],
                "done_s_after_kill": round(seconds - killed_at, 1), "seconds": round(seconds, 2),
                "store_verify": _verify(run["store"], run["progress"]["samples_total"]), "load1": _load()}
    finally:
        server.stop()
        for w in workers:
            w.stop()


def embedded(args, tmp: Path) -> dict:
    from tests.integration.service_support import Server, service_env

    env = service_env(tmp / "home", None)
    server = Server(env, tmp / "serve.log", workers=1)
    try:
        t0 = time.perf_counter()
        run_id = _post(server, _body(args))
        run = _wait(server, run_id)
        return {"mode": "embedded", "run": run_id, "status": run["status"], "errors": run["errors"],
                "samples_written": run["progress"]["samples_written"],
                "seconds": round(time.perf_counter() - t0, 2), "broker": "filesystem (embedded)",
                "store_verify": _verify(run["store"], run["progress"]["samples_total"]), "load1": _load()}
    finally:
        server.stop()


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system, the process and its reaped children) of a live process, from /proc."""
    with open(f"/proc/{pid}/stat", "rb") as fh:
        fields = fh.read().rsplit(b")", 1)[1].split()
    return sum(int(f) for f in fields[11:15]) / os.sysconf("SC_CLK_TCK")


def _shard_cpu_s(worker) -> float:
    """The render CPU seconds the shard tasks of a worker reported (``generate_shard``'s ``cpu_seconds``)."""
    import re

    return sum(float(x) for x in re.findall(r"generate_shard\[[0-9a-f-]+\] succeeded in [0-9.]+s: .*?"
                                            r"'cpu_seconds': ([0-9.e-]+)", worker.text()))


def _service_run(env, tmp: Path, args, n_workers: int, tag: str) -> dict:
    from tests.integration.service_support import Server, Worker, wait_for

    workers = [Worker(env, tmp / f"{tag}-worker{i}.log") for i in range(n_workers)]
    server = Server(env, tmp / f"{tag}-serve.log", workers=0)
    try:
        # workers up (each answers a ping) before the clock starts
        wait_for(lambda: all("ready." in w.text() for w in workers), bool, 120, "workers ready")
        api0, work0 = _cpu_s(server.proc.pid), [_cpu_s(w.proc.pid) for w in workers]
        t0 = time.perf_counter()
        run_id = _post(server, _body(args))
        run = _wait(server, run_id, step_s=0.5)  # a client following the run (CLI --follow: 0.5 s)
        seconds = time.perf_counter() - t0
        api_cpu = _cpu_s(server.proc.pid) - api0
        work_cpu = sum(_cpu_s(w.proc.pid) - c for w, c in zip(workers, work0, strict=True))
        assert run["status"] == "done", run
        import redis

        from shared.generation.runstate import RedisRunStore

        runs = RedisRunStore(redis.Redis.from_url(REDIS))
        t = runs.times(run_id)
        created = runs.require(run_id).created_at
        shard_cpu = sum(_shard_cpu_s(w) for w in workers)
        return {"workers": n_workers, "seconds": round(t["finished"] - created, 3),
                "seconds_seen_by_client": round(seconds, 3),
                "samples_per_s": round(run["progress"]["samples_total"] / (t["finished"] - created), 1),
                "post_to_first_shard_s": round(t["rendering"] - created, 3),
                "render_span_s": round(t["last_shard"] - t["rendering"], 3),
                "finalize_and_verify_s": round(t["finished"] - t["last_shard"], 3),
                "api_cpu_s": round(api_cpu, 2), "workers_cpu_s": round(work_cpu, 2),
                "shard_cpu_s": round(shard_cpu, 2),
                "service_cpu_beyond_shards_s": round(api_cpu + work_cpu - shard_cpu, 2)}
    finally:
        server.stop()
        for w in workers:
            w.stop()


def _local_run(args, tmp: Path, k: int, tag: str) -> dict:
    """``depthgrasp generate`` itself in a fresh process (same spec and plan cache): wall and CPU seconds."""
    import resource
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "services.cli.main", "generate", "--objects", args.objects,
           "--samples-per-object", str(args.samples_per_object), "--shard-size", str(args.shard_size),
           "--grasps-per-object", str(args.grasps), "--seed", str(args.seed), "--workers", str(k),
           "--out", str(tmp / f"local{k}-{tag}.zarr"), "--json"]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=dict(os.environ))
    sec = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    summary = json.loads(out.stdout)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    shard = summary.get("shard_cpu_seconds") or 0.0
    if k == 1:  # every shard ran in the generate process itself
        return {"seconds": round(sec, 3), "cpu_s": round(cpu, 2), "shard_cpu_s": shard,
                "cpu_beyond_shards_s": round(cpu - shard, 2)}
    # pool workers are children of the forkserver, never reaped by generate: their CPU is not in cpu; the
    # total is at least generate's own CPU + the shards' CPU
    return {"seconds": round(sec, 3), "cpu_main_s": round(cpu, 2), "shard_cpu_s": shard,
            "cpu_s_at_least": round(cpu + shard, 2)}


def scale(args, tmp: Path) -> dict:
    """1 and 2 workers through the service against ``depthgrasp generate --workers 1|2``, interleaved.

    Service seconds are the run store's (``finished - created``: POST to done, load-independent of the
    client's polling); CPU seconds come from /proc (the API process, coordinator loop included, and each
    worker from POST to done) and from the shard tasks' own reports. ``depthgrasp generate``'s CPU is its
    whole process tree's (``RUSAGE_CHILDREN``: Python start-up and imports included; with 2 workers its pool
    processes count only when reaped).
    """
    from shared.generation.local import generate_local
    from shared.generation.spec import spec_from_options

    env = _defaults(_redis_env(tmp))
    root = args.store_root or tmp / "stores"  # the service's plan cache is STORE_ROOT/plan-cache
    env.update(DEPTHGRASP_STORE_ROOT=str(root), DEPTHGRASP_PLAN_CACHE=str(root / "plan-cache"))
    os.environ.update({k: v for k, v in env.items() if k.startswith("DEPTHGRASP_")})
    spec = spec_from_options(objects=args.objects, samples_per_object=args.samples_per_object,
                             shard_size=args.shard_size, grasps_per_object=args.grasps, seed=args.seed)
    t = time.perf_counter()
    generate_local(spec.model_copy(update={"samples_per_object": 1}), str(tmp / "plan.zarr"), workers=1,
                   progress=False)  # plans every object into the shared plan cache
    planning_s = time.perf_counter() - t
    out = {"mode": "scale", "num_samples": spec.samples_per_object * len(args.objects.split(",")),
           "planning_s": round(planning_s, 1), "load1_start": _load(), "repeats": args.repeat, "runs": []}
    for r in range(args.repeat):  # interleaved; the best of each kind is kept (the machine is shared)
        for k in (1, 2):
            local = _local_run(args, tmp, k, str(r))
            svc = _service_run(env, tmp, args, k, f"svc{k}-{r}")
            out["runs"].append({"workers": k, "local": local, "service": svc, "load1": _load()})
            if f"local_{k}" not in out or local["seconds"] < out[f"local_{k}"]["seconds"]:
                out[f"local_{k}"] = local
            if f"service_{k}" not in out or svc["seconds"] < out[f"service_{k}"]["seconds"]:
                out[f"service_{k}"] = svc
    out["service_ratio_2_vs_1"] = round(out["service_1"]["seconds"] / out["service_2"]["seconds"], 3)
    out["local_ratio_2_vs_1"] = round(out["local_1"]["seconds"] / out["local_2"]["seconds"], 3)
    for k in (1, 2):
        svc, local = out[f"service_{k}"]["seconds"], out[f"local_{k}"]["seconds"]
        out[f"service_overhead_{k}"] = round(svc / local - 1, 3)
    out["load1_end"] = _load()
    return out


def latency(args, tmp: Path) -> dict:
    import numpy as np

    from tests.integration.service_support import Server, Worker

    env = _redis_env(tmp)
    worker = Worker(env, tmp / "worker.log")
    if args.nice_worker:  # the API and the worker as on separate cores: the worker yields the CPU first
        os.setpriority(os.PRIO_PROCESS, worker.proc.pid, args.nice_worker)
    server = Server(env, tmp / "serve.log", workers=0)
    try:
        run_id = _post(server, _body(args))
        from tests.integration.service_support import wait_for

        wait_for(lambda: server.client.get(f"/datasets/{run_id}").json()["status"],
                 lambda st: st in ("rendering", "finalizing", "done"), 1800, "rendering")
        times, statuses = [], set()
        for _ in range(args.requests):
            t = time.perf_counter()
            r = server.client.get(f"/datasets/{run_id}")
            times.append(time.perf_counter() - t)
            statuses.add(r.json()["status"])
        ms = np.asarray(times) * 1000
        return {"mode": "latency", "requests": len(ms), "worker_nice": args.nice_worker,
                "p50_ms": round(float(np.percentile(ms, 50)), 2),
                "p99_ms": round(float(np.percentile(ms, 99)), 2), "max_ms": round(float(ms.max()), 2),
                "statuses_seen": sorted(statuses), "load1": _load()}
    finally:
        server.stop()
        worker.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", choices=["kill", "embedded", "scale", "latency"])
    ap.add_argument("--objects", default="rnd-900,rnd-901")
    ap.add_argument("--samples-per-object", type=int, default=512)
    ap.add_argument("--shard-size", type=int, default=128)
    ap.add_argument("--grasps", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--requests", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=1, help="scale: interleaved repeats, best kept")
    ap.add_argument("--nice-worker", type=int, default=0, help="latency: nice value of the worker")
    ap.add_argument("--store-root", type=Path, default=None, help="scale: a store root to reuse (its "
                    "plan-cache folder holds the plans of earlier runs)")
    ap.add_argument("--broker", choices=["redis", "embedded"], default="redis", help="kill: which broker")
    ap.add_argument("--json", type=Path, default=None, help="also write the result here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="dg-bench-service-") as tmp:
        result = {"kill": kill, "embedded": embedded, "scale": scale, "latency": latency}[args.mode](
            args, Path(tmp))
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")


if __name__ == "__main__":
    main()
