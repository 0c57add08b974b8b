"""Benchmark of the object catalogue and mesh import (run by hand, not a timed test).

    .venv/bin/python bench/objects_bench.py [--ycb ../shared/objects/ycb] [--all-builtins]

Prints a markdown report: listing time and count through the CLI, first (import + cache write)
and second (cache hit) load times of random_urdfs and YCB objects, ``objects add`` of every YCB
mesh, the exit codes and messages of broken files, and (--all-builtins) an import sweep of every
built-in object. Every run uses a fresh temporary DEPTHGRASP_HOME.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def cli(home: Path, *args: str) -> tuple[subprocess.CompletedProcess, float]:
    env = {**os.environ, "DEPTHGRASP_HOME": str(home), "COLUMNS": "200"}
    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "services.cli.main", *args], capture_output=True,
                            text=True, env=env, cwd=REPO)
    return result, time.perf_counter() - start


def ms(seconds: float) -> str:
    return f"{seconds * 1000:.1f} ms"


def bench_listing(home: Path) -> None:
    times, count = [], None
    for _ in range(5):
        result, seconds = cli(home, "objects", "list", "--json")
        assert result.returncode == 0, result.stderr
        count = len(json.loads(result.stdout))
        times.append(seconds)
    print("## Listing\n")
    print(f"- `depthgrasp objects list --json` -> {count} objects; wall time of the whole command "
          f"(interpreter start included) median {ms(statistics.median(times))}, "
          f"min {ms(min(times))} (5 runs)")
    from shared.objects.catalogue import Catalogue

    start = time.perf_counter()
    n = len(Catalogue(home).entries())
    print(f"- `Catalogue().entries()` in process: {n} entries in {ms(time.perf_counter() - start)}\n")


def bench_loads(home: Path, ycb: Path | None) -> None:
    from shared.objects.catalogue import Catalogue

    rng = np.random.default_rng(0)
    catalogue = Catalogue(home)
    groups = {"random_urdfs": [f"rnd-{i:03d}" for i in sorted(rng.choice(1000, 10, replace=False))]}
    entries = {oid: catalogue.get(oid) for oid in groups["random_urdfs"]}
    if ycb is not None and ycb.is_dir():
        folder = catalogue.select(str(ycb))
        groups["ycb"] = [e.id for e in folder]
        entries.update({e.id: e for e in folder})
    print("## First and second load (`Catalogue.load`)\n")
    print("First load = read, clean, union, mass properties, cache write; second = a new `Catalogue`, "
          "cache hit (npz + json, content hash of the source).\n")
    print("| set | objects | first load median / max | second load median / max | faces median |")
    print("|---|---|---|---|---|")
    for group, ids in groups.items():
        first, second, faces = [], [], []
        for oid in ids:
            start = time.perf_counter()
            model = Catalogue(home).load(entries[oid])
            first.append(time.perf_counter() - start)
            assert model.report["cache"] == "miss"
            start = time.perf_counter()
            again = Catalogue(home).load(entries[oid])
            second.append(time.perf_counter() - start)
            assert again.report["cache"] == "hit"
            faces.append(len(model.mesh.faces))
        print(f"| {group} | {len(ids)} | {ms(statistics.median(first))} / {ms(max(first))} | "
              f"{ms(statistics.median(second))} / {ms(max(second))} | {int(statistics.median(faces))} |")
    print()


def bench_cli_show(home: Path) -> None:
    print("## `depthgrasp objects show` (whole command, interpreter start and trimesh import included)\n")
    for oid in ("rnd-417", "pb-teddy"):
        first, t1 = cli(home, "objects", "show", oid, "--json")
        second, t2 = cli(home, "objects", "show", oid, "--json")
        assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
        inner1, inner2 = json.loads(first.stdout)["seconds"], json.loads(second.stdout)["seconds"]
        print(f"- `{oid}`: first {ms(t1)} (load {ms(inner1)}, cache miss), "
              f"second {ms(t2)} (load {ms(inner2)}, cache hit)")
    print()


def bench_ycb_add(home: Path, ycb: Path) -> None:
    print("## `depthgrasp objects add` of every YCB mesh\n")
    print("| file | exit | watertight | faces | extents (m) | import | command wall time |")
    print("|---|---|---|---|---|---|---|")
    files = sorted(ycb.glob("*.obj")) + sorted(ycb.glob("*.stl"))
    for path in files:
        result, seconds = cli(home, "objects", "add", str(path), "--split", "ycb", "--json")
        if result.returncode != 0:
            error = " ".join(result.stderr.split())
            print(f"| {path.name} | {result.returncode} | - | - | - | {error} | {ms(seconds)} |")
            continue
        data = json.loads(result.stdout)
        ext = " x ".join(f"{v:.3f}" for v in data["extents"])
        print(f"| {path.name} | 0 | {data['watertight']} | {data['faces']} | {ext} | "
              f"{data['report']['import_ms']:.0f} ms | {ms(seconds)} |")
    print()


def bench_errors(home: Path) -> None:
    import trimesh

    print("## Broken files\n")
    tmp = Path(tempfile.mkdtemp())
    (tmp / "empty.obj").write_bytes(b"")
    (tmp / "readme.obj").write_text("This is a text file, not a mesh.\n")
    trimesh.creation.box(extents=(80.0, 50.0, 30.0)).export(tmp / "box_mm.stl")
    file = home / "catalogue" / "objects.json"
    before = file.read_bytes() if file.exists() else b""
    print("| file | exit code | message |")
    print("|---|---|---|")
    for name in ("empty.obj", "readme.obj", "box_mm.stl"):
        result, _ = cli(home, "objects", "add", str(tmp / name))
        message = " ".join(result.stderr.split())
        print(f"| {name} | {result.returncode} | `{message}` |")
    after = file.read_bytes() if file.exists() else b""
    print(f"\nCatalogue file unchanged by the failed adds: {before == after}\n")


def bench_all_builtins(home: Path) -> None:
    from shared.objects.catalogue import Catalogue

    catalogue = Catalogue(home)
    start = time.perf_counter()
    not_watertight, fragments, extents, times = [], {}, [], []
    failed = {}
    for entry in catalogue.builtin():
        t = time.perf_counter()
        try:
            model = catalogue.load(entry)
        except Exception as exc:
            failed[entry.id] = str(exc)
            continue
        times.append(time.perf_counter() - t)
        if not model.watertight:
            not_watertight.append(entry.id)
        if model.report.get("fragments_removed"):
            fragments[entry.id] = model.report["fragments_removed"]
        extents.append(model.extents.max())
    total = time.perf_counter() - start
    extents = np.array(extents)
    print("## Import sweep of every built-in object\n")
    print(f"- {len(times)} objects in {total:.1f} s "
          f"(median {ms(statistics.median(times))}, max {ms(max(times))})")
    print(f"- failed: {failed or 'none'}")
    print(f"- not watertight: {not_watertight or 'none'}")
    print(f"- objects with fragments removed: {fragments or 'none'}")
    print(f"- largest extent: min {extents.min():.3f} m, median {np.median(extents):.3f} m, "
          f"max {extents.max():.3f} m\n")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--ycb", type=Path, default=REPO.parent / "shared" / "objects" / "ycb")
    parser.add_argument("--all-builtins", action="store_true")
    args = parser.parse_args()
    home = Path(tempfile.mkdtemp(prefix="dg_bench_objects_"))
    os.environ["DEPTHGRASP_HOME"] = str(home)
    print(f"# Object catalogue benchmark ({os.cpu_count()} CPUs, python {sys.version.split()[0]})\n")
    bench_listing(home)
    ycb = args.ycb if args.ycb.is_dir() else None
    bench_loads(home, ycb)
    bench_cli_show(home)
    if ycb is not None:
        bench_ycb_add(home, ycb)
    else:
        print("(YCB folder not found: YCB rows skipped)\n")
    bench_errors(home)
    if args.all_builtins:
        bench_all_builtins(Path(tempfile.mkdtemp(prefix="dg_bench_objects_all_")))


if __name__ == "__main__":
    main()
