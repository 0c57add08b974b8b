"""Benchmark of ``robust_force_closure`` (n = 300, 10 mm / 5 deg, panda): batched vs reference path.

    .venv/bin/python -m bench.bench_robustness [--objects "005_tomato_soup_can,003_cracker_box"]
        [--grasps 3] [--n 300] [--quality] [--profile] [--ycb ../shared/objects/ycb]

For every YCB mesh (``--objects``: comma list of substrings or globs) it plans ``--grasps`` grasps
with the ``antipodal`` planner (fresh temporary DEPTHGRASP_HOME), then times, in the same process and
interleaved, :func:`robust_force_closure_reference` (every copy closed on its own) and
:func:`robust_force_closure` (copies closed in one batch) on the same displaced copies (same rng
seed), and checks that their fractions agree. Seconds are wall time; the cpu columns are this
process's CPU time (``time.process_time``), less inflated when other work shares the cores.
``--quality`` also computes the epsilon (qhull per force-closure copy); the default is the FC-only
path that the Table I harness uses. ``--profile`` prints a cProfile summary of the batched path on the
last object.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_YCB = REPO.parent / "shared" / "objects" / "ycb"
DEFAULT_OBJECTS = "005_tomato_soup_can,003_cracker_box,011_banana,013_apple,006_mustard_bottle"


def _select(ycb: Path, spec: str) -> list[Path]:
    import fnmatch

    parts = [s.strip() for s in spec.split(",") if s.strip()]
    return [
        f for f in sorted(ycb.glob("*.obj")) if any(fnmatch.fnmatch(f.stem, p) or p in f.stem for p in parts)
    ]


def bench_object(path: Path, hand, grasps: int, n: int, quality: bool) -> dict:
    """Seconds per grasp of both paths on ``grasps`` planned grasps of the mesh at ``path``."""
    import numpy as np

    from shared.grasping.planners import get_planner
    from shared.grasping.robustness import robust_force_closure, robust_force_closure_reference
    from shared.objects.mesh_import import import_mesh

    obj = import_mesh(path)
    planned = get_planner("antipodal").run(obj, hand, grasps, np.random.default_rng(0)).grasps
    old_s: list[float] = []
    new_s: list[float] = []
    old_cpu: list[float] = []
    new_cpu: list[float] = []
    agree, fc = 0, []
    for i, g in enumerate(planned):
        for fn, acc, cpu in (
            (robust_force_closure_reference, old_s, old_cpu),
            (robust_force_closure, new_s, new_cpu),
        ):
            t0, c0 = time.perf_counter(), time.process_time()
            r = fn(obj, hand, g.pose, n=n, rng=np.random.default_rng(i), quality=quality)
            acc.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            fc.append((r.fraction_fc, r.fraction_valid, r.fraction_fc_of_valid))
        agree += fc[-1] == fc[-2]
    return {
        "object": path.stem,
        "grasps": len(planned),
        "old_s": float(np.mean(old_s)) if old_s else float("nan"),
        "new_s": float(np.mean(new_s)) if new_s else float("nan"),
        "old_cpu": float(np.mean(old_cpu)) if old_cpu else float("nan"),
        "new_cpu": float(np.mean(new_cpu)) if new_cpu else float("nan"),
        "agree": f"{agree}/{len(planned)}",
        "fc_of_valid": float(np.mean([f[2] for f in fc[1::2]])) if fc else float("nan"),
        "obj": obj,
        "pose": planned[-1].pose if planned else None,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default=DEFAULT_OBJECTS)
    ap.add_argument("--grasps", type=int, default=3)
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--quality", action="store_true")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--ycb", type=Path, default=DEFAULT_YCB)
    a = ap.parse_args(argv)
    if not a.ycb.is_dir():
        print(f"YCB folder {a.ycb} not found", file=sys.stderr)
        return 2
    os.environ.setdefault("DEPTHGRASP_HOME", tempfile.mkdtemp(prefix="dg_bench_"))
    import numpy as np

    from shared.grasping.robustness import robust_force_closure
    from shared.hands import load_hand

    hand = load_hand("panda")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"# n={a.n} quality={a.quality} grasps/object={a.grasps} load average {load:.2f} at start")
    print(
        f"{'object':24s} {'grasps':>6s} {'ref s/grasp':>11s} {'new s/grasp':>11s} {'speed-up':>8s} "
        f"{'agree':>6s} {'fc/valid':>8s} {'ref cpu s':>9s} {'new cpu s':>9s}"
    )
    row = None
    for path in _select(a.ycb, a.objects):
        row = bench_object(path, hand, a.grasps, a.n, a.quality)
        print(
            f"{row['object']:24s} {row['grasps']:6d} {row['old_s']:11.3f} {row['new_s']:11.3f} "
            f"{row['old_s'] / row['new_s']:8.2f} {row['agree']:>6s} {row['fc_of_valid']:8.3f} "
            f"{row['old_cpu']:9.3f} {row['new_cpu']:9.3f}",
            flush=True,
        )
    if a.profile and row is not None and row["pose"] is not None:
        pr = cProfile.Profile()
        pr.enable()
        robust_force_closure(
            row["obj"], hand, row["pose"], n=a.n, rng=np.random.default_rng(0), quality=a.quality
        )
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(14)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
