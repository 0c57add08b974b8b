"""Benchmark of training-sample generation and read-back (issue 4 targets).

    .venv/bin/python -m bench.bench_generation [--objects "rnd-00*"] [--samples-per-object 200]
                                               [--shard-size 256] [--grasps 250] [--json out.json]

Measures, for objects whose grasps are already planned (planning is done first and cached, and timed
separately):
* end-to-end generation (render, select, encode, write) in samples/s with 1 and 2 worker processes
  (targets: >= 150/s for one, >= 1.8x that for two), through ``generate_local`` on fresh stores;
* bytes per sample on disk (target <= 10 KB);
* read-back: ``SampleStore.read_shard`` of every shard, all arrays, depth decoded to float32 m, pinned to one
  core (target >= 3,000 samples/s);
* a per-stage profile of one process (pose sampling, rendering, selection, depth encoding, shard write);
* CPU seconds of the shard tasks (all workers, ``ShardResult.cpu_seconds``): samples per CPU-second is
  far less sensitive to other load on a shared machine than samples per wall-second.
Uses a temporary DEPTHGRASP_HOME unless ``--home`` is given.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.common import emit


def _du(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def _read_back(url: str) -> float:
    """Samples/s of reading every shard (all arrays, depth decoded), in a subprocess pinned to one core."""
    code = (
        "import os, sys, time\n"
        "os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})\n"
        "from shared.store.reader import SampleStore\n"
        "s = SampleStore(sys.argv[1]); s.read_shard(0)\n"
        "best = 0.0\n"
        "for _ in range(3):\n"
        "    t = time.perf_counter(); n = 0\n"
        "    for i in range(s.num_shards): n += len(s.read_shard(i)['depth'])\n"
        "    best = max(best, n / (time.perf_counter() - t))\n"
        "print(best)\n"
    )
    env = dict(os.environ, OMP_NUM_THREADS="1", BLOSC_NTHREADS="1")
    out = subprocess.run([sys.executable, "-c", code, url], capture_output=True, text=True, env=env,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _profile(spec, url: str, n: int = 200) -> dict:
    """Milliseconds per sample of each stage, in this process (objects and renderer warm)."""
    import numpy as np

    from shared.generation import shard as shard_mod
    from shared.generation.spec import shard_seed_sequence
    from shared.rendering.poses import sample_object_pose
    from shared.samples.selection import grasps_in_camera, select_k_best
    from shared.store import schema
    from shared.store.reader import SampleStore

    store = SampleStore(url)
    rec = store.objects[0]
    obj, hull = shard_mod._object(rec)
    grasps = store.planned_grasps(0)
    renderer = shard_mod._renderer(spec)
    rng = np.random.default_rng(shard_seed_sequence(0, 0))
    com = np.asarray(obj.mass.center_of_mass)
    t = time.perf_counter()
    poses = [sample_object_pose(hull, com, renderer.camera, spec.pose, rng) for _ in range(n)]
    t_pose = time.perf_counter() - t
    t = time.perf_counter()
    depths = [renderer.render(obj, T) for T in poses]
    t_render = time.perf_counter() - t
    t = time.perf_counter()
    for T in poses:
        select_k_best(grasps_in_camera(T, grasps), 1, spec.phi_matrix(), spec.theta, spec.omega)
    t_select = time.perf_counter() - t
    t = time.perf_counter()
    enc = np.stack([schema.encode_depth(d) for d in depths])
    t_encode = time.perf_counter() - t
    # one whole-shard write of these n samples into a scratch store of the same layout
    from shared.geometry.pose import pose_to_pos_rpy
    from shared.store.location import StoreLocation
    from shared.store.writer import create_store_arrays, write_shard

    loc = StoreLocation.parse(url + ".scratch")
    cam = renderer.camera
    create_store_arrays(loc, {"num_samples": n, "shard_size": n}, cam.height, cam.width, overwrite=True)
    T = np.stack(poses)
    arrays = {schema.DEPTH: enc, schema.GRASP: pose_to_pos_rpy(T).astype(np.float32),
              schema.GRASP_POSE: T.astype(np.float32), schema.OBJECT_INDEX: np.zeros(n, np.int32),
              schema.OBJECT_POSE: T.astype(np.float32), schema.PENALTY: np.zeros(n, np.float32)}
    t = time.perf_counter()
    write_shard(loc, 0, arrays)
    t_write = time.perf_counter() - t
    stages = {"pose_sampling": t_pose, "render": t_render, "selection": t_select, "encode_depth": t_encode,
              "write_shard": t_write}
    ms = {k: round(1000 * v / n, 3) for k, v in stages.items()}
    ms["sum"] = round(sum(ms.values()), 3)
    ms["grasps_per_object"] = int(len(grasps))
    ms["mean_object_pixels"] = float(np.mean([(d > 0).sum() for d in depths]))
    return ms


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--objects", default="rnd-00*", help="object selection (default: 10 random_urdfs)")
    ap.add_argument("--samples-per-object", type=int, default=200)
    ap.add_argument("--shard-size", type=int, default=256)
    ap.add_argument("--grasps", type=int, default=250, help="planned grasps per object")
    ap.add_argument("--home", default=None, help="DEPTHGRASP_HOME to use (keeps the planning cache)")
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args(argv)

    tmp = Path(tempfile.mkdtemp(prefix="bench-gen-"))
    os.environ["DEPTHGRASP_HOME"] = args.home or str(tmp / "home")

    from shared.generation.coordinator import create_store
    from shared.generation.local import generate_local
    from shared.generation.spec import DatasetSpec

    spec = DatasetSpec(objects=args.objects, samples_per_object=args.samples_per_object,
                       shard_size=args.shard_size, grasps_per_object=args.grasps)
    t = time.perf_counter()
    attrs = create_store(spec, str(tmp / "plan.zarr"))
    planning_s = time.perf_counter() - t
    n = int(attrs["num_samples"])
    results: dict = {"objects": args.objects, "num_objects": len(attrs["objects"]), "num_samples": n,
                     "shard_size": args.shard_size,
                     "planned_grasps": [o["num_grasps"] for o in attrs["objects"]],
                     "planning_s_first_run": round(planning_s, 1), "cpu_count": os.cpu_count(),
                     "loadavg_before": os.getloadavg()}
    rates = {}
    for workers in (1, 2):
        url = str(tmp / f"w{workers}.zarr")
        t = time.perf_counter()
        summary = generate_local(spec, url, workers=workers, progress=False)
        wall = time.perf_counter() - t
        cpu = summary["shard_cpu_seconds"]
        rates[workers] = n / wall
        results[f"workers_{workers}"] = {"samples_per_s": round(rates[workers], 1), "wall_s": round(wall, 2),
                                         "generate_only_samples_per_s": summary["samples_per_s"],
                                         "cpu_s": round(cpu, 2), "samples_per_cpu_s": round(n / cpu, 1)}
    results["speedup_2_vs_1"] = round(rates[2] / rates[1], 2)
    size = _du(tmp / "w1.zarr")
    depth_size = _du(tmp / "w1.zarr" / "depth")
    results["bytes_per_sample"] = round(size / n, 1)
    results["depth_bytes_per_sample"] = round(depth_size / n, 1)
    results["read_samples_per_s_one_core"] = round(_read_back(str(tmp / "w1.zarr")), 1)
    results["profile_ms_per_sample"] = _profile(spec, str(tmp / "w1.zarr"))
    results["loadavg_after"] = os.getloadavg()
    return emit(results, args.json)


if __name__ == "__main__":
    main()
