"""Run every benchmark in turn (``make bench``); each writes its own table, see bench/RESULTS.md.

The scripts are run as separate processes, one after the other, so they never share the cores.
YCB-based benchmarks are skipped when ../shared/objects/ycb is absent.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
YCB = REPO.parent / "shared" / "objects" / "ycb"


def run(args: list[str], env: dict) -> int:
    print("\n$ python " + " ".join(args), flush=True)
    return subprocess.call([sys.executable, *args], cwd=REPO, env=env)


def main() -> int:
    home = tempfile.mkdtemp(prefix="dg-bench-")
    env = {**os.environ, "DEPTHGRASP_HOME": home, "PYTHONPATH": str(REPO)}
    store = str(Path(home) / "bench-store")
    failures = 0
    failures += run(["-m", "bench.bench_generation", "--objects", "rnd-00*", "--home", home], env) != 0
    generate = ["-m", "services.cli.main", "generate", "--objects", "rnd-01*", "--samples-per-object", "100"]
    failures += run([*generate, "--out", store, "--workers", "2"], env) != 0
    failures += run(["-m", "bench.bench_training", "--data", store], env) != 0
    failures += run(["-m", "bench.bench_inference"], env) != 0
    if YCB.is_dir():
        failures += run(["-m", "bench.bench_planning", "--hands", "panda,three_finger"], env) != 0
        failures += run(["bench/hands_bench.py"], env) != 0
        failures += run(["bench/objects_bench.py"], env) != 0
    else:
        print(f"skipping the YCB benchmarks: {YCB.name} folder not found")
    print(f"\n{failures} benchmark(s) failed" if failures else "\nall benchmarks ran")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
