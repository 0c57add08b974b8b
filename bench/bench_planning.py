"""Benchmark of analytic grasp planning and robustness (issue 3 targets).

    .venv/bin/python -m bench.bench_planning [--objects "0*,banana"] [--hands panda,three_finger]
        [--planner panda=approach,three_finger=approach] [--count 250] [--robust 5] [--jobs 1]
        [--ycb ../shared/objects/ycb] [--json out.json] [--md bench/results/planning.md]

For every YCB mesh (name filter ``--objects``: comma list of substrings or globs) and hand:
* plans ``--count`` force-closure grasps from scratch (fresh temporary DEPTHGRASP_HOME), timing the
  planner and, separately, the one-off object-wrench-space hull used for the normalised quality
  (targets: 250 grasps in <= 30 s for panda, <= 90 s for three_finger, one core);
* re-evaluates every returned grasp from scratch (all must be force closure);
* runs ``robust_force_closure`` (n = 300, 10 mm / 5 deg) on ``--robust`` of the grasps (target
  <= 0.25 s per grasp for panda) and profiles where its time goes.
Each (object, hand) job runs in its own process pinned to one core (``--jobs`` processes at once).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import platform
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_YCB = REPO.parent / "shared" / "objects" / "ycb"


def _pin(slot: int) -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[slot % len(cpus)]})
    except (AttributeError, OSError):
        pass


def _profile_robust(obj, hand, pose, n: int) -> dict:
    """Seconds per stage of one robust_force_closure-like loop (closing, contacts, hull)."""
    import numpy as np

    from shared.grasping.closing import close_hand
    from shared.grasping.config import EvalConfig
    from shared.grasping.contacts import find_contacts
    from shared.grasping.quality import grasp_quality
    from shared.grasping.robustness import perturbed_poses

    cfg = EvalConfig()
    co = obj.collision_object()
    poses = perturbed_poses(pose, n, 0.01, np.deg2rad(5), np.random.default_rng(1))
    t = {"closing": 0.0, "contacts": 0.0, "quality_hull": 0.0}
    for P in poses:
        t0 = time.perf_counter()
        c = close_hand(obj, hand, P, cfg, co)
        t1 = time.perf_counter()
        k = find_contacts(obj, hand, P, c, cfg)
        t2 = time.perf_counter()
        grasp_quality(obj, k, cfg, normalize=False)
        t3 = time.perf_counter()
        t["closing"] += t1 - t0
        t["contacts"] += t2 - t1
        t["quality_hull"] += t3 - t2
    return {key: round(v / n * 1e3, 3) for key, v in t.items()}  # ms per perturbation


def run_job(args: tuple) -> dict:
    path, hand_name, planner, count, robust, slot = args
    _pin(slot)
    os.environ["DEPTHGRASP_HOME"] = tempfile.mkdtemp(prefix="dg_bench_")
    import numpy as np

    from shared.grasping.evaluate import evaluate_grasp
    from shared.grasping.planners import get_planner
    from shared.grasping.quality import object_wrench_epsilon
    from shared.grasping.robustness import robust_force_closure
    from shared.hands import load_hand
    from shared.objects.mesh_import import import_mesh

    obj = import_mesh(path)
    hand = load_hand(hand_name)
    t0 = time.perf_counter()
    ows = object_wrench_epsilon(obj)
    ows_s = time.perf_counter() - t0
    c0 = time.process_time()
    result = get_planner(planner).run(obj, hand, count, np.random.default_rng(0))
    cpu = time.process_time() - c0
    grasps = result.grasps
    not_fc = sum(not evaluate_grasp(obj, hand, g.pose, normalize=False).force_closure for g in grasps)
    row = {
        "object": Path(path).stem,
        "hand": hand_name,
        "planner": planner,
        "grasps": len(grasps),
        "attempts": result.attempts,
        "seconds": round(result.seconds, 2),
        "cpu_seconds": round(cpu, 2),
        "grasps_per_s": round(len(grasps) / max(result.seconds, 1e-9), 2),
        "ows_seconds": round(ows_s, 2),
        "ows_epsilon": round(ows, 5),
        "reeval_not_fc": not_fc,
        "stats": result.stats,
        "mean_quality": round(float(np.mean([g.quality for g in grasps])), 5) if grasps else 0.0,
        "mean_quality_normalized": round(float(np.mean([g.quality_normalized for g in grasps])), 4)
        if grasps
        else 0.0,
    }
    if robust and grasps:
        picks = np.random.default_rng(0).choice(len(grasps), size=min(robust, len(grasps)), replace=False)
        c0 = time.process_time()
        rs = [
            robust_force_closure(obj, hand, grasps[i].pose, n=300, rng=np.random.default_rng(int(i)))
            for i in picks
        ]
        row["robust_cpu_s_per_grasp"] = round((time.process_time() - c0) / len(picks), 3)
        row["robust_valid"] = round(float(np.mean([r.fraction_valid for r in rs])), 3)
        row["robust_s_per_grasp"] = round(float(np.mean([r.seconds for r in rs])), 3)
        row["robust_fc"] = round(float(np.mean([r.fraction_fc for r in rs])), 3)
        row["robust_profile_ms"] = _profile_robust(obj, hand, grasps[int(picks[0])].pose, 100)
    return row


def _select(ycb: Path, spec: str | None) -> list[Path]:
    files = sorted(p for p in ycb.glob("*.obj"))
    if not spec:
        return files
    parts = [s.strip() for s in spec.split(",") if s.strip()]
    return [f for f in files if any(fnmatch.fnmatch(f.stem, p) or p in f.stem for p in parts)]


def _machine() -> str:
    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    py = platform.python_version()
    return f"{cpu}, {os.cpu_count()} cores visible, load average {load[0]:.2f} at start, Python {py}"


def markdown(rows: list[dict], machine: str) -> str:
    """The rows as a markdown table (with the machine noted)."""
    lines = [
        f"Machine: {machine}.",
        "",
        "| object | hand | planner | grasps | attempts | seconds | CPU s | grasps/s | OWS hull s | "
        "robust s/grasp | robust CPU s/grasp | robust valid | robust FC | mean q (norm.) | re-eval not FC |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['object']} | {r['hand']} | {r['planner']} | {r['grasps']} | {r['attempts']} | "
            f"{r['seconds']} | {r['cpu_seconds']} | {r['grasps_per_s']} | {r['ows_seconds']} | "
            f"{r.get('robust_s_per_grasp', '-')} | {r.get('robust_cpu_s_per_grasp', '-')} | "
            f"{r.get('robust_valid', '-')} | {r.get('robust_fc', '-')} | "
            f"{r['mean_quality_normalized']} | {r['reeval_not_fc']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default=None, help="comma list of name substrings or globs (default: all)")
    ap.add_argument("--hands", default="panda,three_finger")
    ap.add_argument(
        "--planner",
        default="panda=approach,three_finger=approach",
        help="hand=planner pairs, or one planner for all hands",
    )
    ap.add_argument("--count", type=int, default=250)
    ap.add_argument("--robust", type=int, default=5, help="grasps per job to run robust_force_closure on")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--first-core", type=int, default=0, help="pin job processes from this core on")
    ap.add_argument("--ycb", type=Path, default=DEFAULT_YCB)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--md", type=Path, default=None, help="write a markdown table here")
    ap.add_argument(
        "--from-json",
        type=Path,
        nargs="*",
        default=None,
        help="only render --md from these result files (no run)",
    )
    a = ap.parse_args(argv)
    if a.from_json:
        data = [json.loads(p.read_text()) for p in a.from_json]
        text = markdown([r for d in data for r in d["rows"]], data[0]["machine"])
        if a.md:
            a.md.write_text(text)
        print(text)
        return 0
    if not a.ycb.is_dir():
        print(f"YCB folder {a.ycb} not found", file=sys.stderr)
        return 2
    planners = {}
    for part in a.planner.split(","):
        if "=" in part:
            k, v = part.split("=", 1)
            planners[k.strip()] = v.strip()
    default_planner = a.planner if "=" not in a.planner else "approach"
    files = _select(a.ycb, a.objects)
    hands = [h.strip() for h in a.hands.split(",") if h.strip()]
    jobs = [
        (str(f), h, planners.get(h, default_planner), a.count, a.robust, a.first_core + i % max(a.jobs, 1))
        for i, (f, h) in enumerate((f, h) for f in files for h in hands)
    ]
    machine = _machine()
    print(f"# machine: {machine}; {len(jobs)} jobs, {a.jobs} at a time", flush=True)
    header = (
        f"{'object':28s} {'hand':13s} {'planner':9s} {'grasps':>6s} {'attempts':>8s} {'seconds':>8s} "
        f"{'cpu_s':>7s} {'grasps/s':>8s} {'ows_s':>6s} {'robust_s':>8s} {'rob_cpu':>7s} {'robust_fc':>9s} "
        f"{'not_fc':>6s}"
    )
    print(header, flush=True)
    rows = []
    with ProcessPoolExecutor(max_workers=max(a.jobs, 1)) as pool:
        for row in pool.map(run_job, jobs):
            rows.append(row)
            if a.json:  # rewritten after every job, so an interrupted run keeps what it measured
                a.json.write_text(json.dumps({"machine": machine, "rows": rows}, indent=1))
            nan = float("nan")
            print(
                f"{row['object']:28s} {row['hand']:13s} {row['planner']:9s} {row['grasps']:6d} "
                f"{row['attempts']:8d} {row['seconds']:8.1f} {row['cpu_seconds']:7.1f} "
                f"{row['grasps_per_s']:8.2f} {row['ows_seconds']:6.1f} "
                f"{row.get('robust_s_per_grasp', nan):8.3f} "
                f"{row.get('robust_cpu_s_per_grasp', nan):7.3f} {row.get('robust_fc', nan):9.3f} "
                f"{row['reeval_not_fc']:6d}",
                flush=True,
            )
    if a.json:
        a.json.write_text(json.dumps({"machine": machine, "rows": rows}, indent=1))
    if a.md:
        a.md.write_text(markdown(rows, machine))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
