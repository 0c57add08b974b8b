"""Issue 12 data-safety probes: each one run as a user would, with wall time, peak memory and exit code.

    python bench/probe_data_safety.py [--code DIR] [--out FILE.md]

``--code DIR``: a tree to probe (default: this checkout), so that an older commit can be probed the same way
(``git archive COMMIT | tar -x -C DIR``; the virtual environment of this checkout runs it). Every probe works
in a fresh temporary folder (its own ``DEPTHGRASP_HOME``, two generated meshes); files that must survive are
checked after each probe. Peak memory is the largest resident set of the probe's process tree
(``/usr/bin/time -v``, else ``getrusage`` of the children). Linux only (process sessions via ``/proc``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if not __package__:  # run as a script (python bench/probe_data_safety.py): the repo root holds tests/
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.process_support import session_processes  # noqa: E402

GEN = ["generate", "--objects", "pbox,pcyl", "--samples-per-object", "8", "--shard-size", "8",
       "--grasps-per-object", "16", "--no-progress"]
TIME = shutil.which("time") if Path("/usr/bin/time").exists() else None


class Probe:
    def __init__(self, code: Path, work: Path):
        self.code, self.work = code, work
        self.env = {**os.environ, "DEPTHGRASP_HOME": str(work / "home"), "PYTHONPATH": str(code)}
        self.rows: list[dict] = []

    def cli(self, *args) -> list[str]:
        return [sys.executable, "-c", "from services.cli.main import main; main()", *args]

    def run(self, *args, env=None, timeout=600) -> dict:
        """Run the CLI; ``{"rc", "wall_s", "peak_mb", "err"}``."""
        cmd = self.cli(*args)
        stats = self.work / "time.txt"
        if TIME:
            cmd = ["/usr/bin/time", "-v", "-o", str(stats), *cmd]
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        t0 = time.perf_counter()
        res = subprocess.run(cmd, env=env or self.env, cwd=self.code, capture_output=True, text=True,
                             timeout=timeout)
        wall = time.perf_counter() - t0
        peak = max(before, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024
        if TIME and stats.exists():
            line = [x for x in stats.read_text().splitlines() if "Maximum resident" in x]
            peak = int(line[0].split()[-1]) / 1024 if line else peak
        return {"rc": res.returncode, "wall_s": round(wall, 2), "peak_mb": round(peak),
                "err": " ".join(res.stderr.split()), "out": res.stdout}

    def add(self, name: str, r: dict, outcome: str) -> None:
        outcome = outcome.replace(str(self.work), "TMP").replace("|", "/")  # no machine path in a table
        self.rows.append({"probe": name, "rc": r["rc"], "wall_s": r["wall_s"], "peak_mb": r["peak_mb"],
                          "outcome": outcome})
        print(f"{name}: rc={r['rc']} {r['wall_s']} s {r['peak_mb']} MB: {outcome}", flush=True)


def setup(p: Probe) -> None:
    script = ("import trimesh; from shared.objects.catalogue import Catalogue; c = Catalogue(); "
              f"trimesh.creation.box(extents=(0.05, 0.035, 0.09)).export('{p.work}/pbox.stl'); "
              "trimesh.creation.cylinder(radius=0.022, height=0.1, sections=32)"
              f".export('{p.work}/pcyl.stl'); "
              f"c.add('{p.work}/pbox.stl', name='pbox', split='probe'); "
              f"c.add('{p.work}/pcyl.stl', name='pcyl', split='probe')")
    subprocess.run([sys.executable, "-c", script], env=p.env, cwd=p.code, check=True)
    p.run(*GEN, "--out", str(p.work / "warm"))  # plans once: every later run reads the plan cache


def probe_out(p: Probe) -> None:
    a = p.work / "A"
    a.mkdir()
    (a / "zarr.json").write_text(json.dumps({"zarr_format": 3, "node_type": "group", "attributes": {}}))
    (a / "notes.txt").write_text("mine")
    r = p.run(*GEN, "--out", str(a))
    p.add("generate --out: foreign Zarr group + notes.txt", r,
          "notes.txt kept" if (a / "notes.txt").exists() else "notes.txt DELETED")
    b = p.work / "B"
    b.mkdir()
    (b / "thesis.txt").write_text("x")
    r = p.run(*GEN, "--out", str(b), "--overwrite")
    p.add("generate --out: folder with thesis.txt, --overwrite", r,
          "thesis.txt kept" if (b / "thesis.txt").exists() else "thesis.txt DELETED")
    home = p.work / "fakehome"
    (home / "docs").mkdir(parents=True)
    (home / "docs" / "cv.txt").write_text("x")
    r = p.run(*GEN, "--out", "~", "--overwrite", env={**p.env, "HOME": str(home)})
    p.add("generate --out ~ --overwrite (HOME = a scratch home)", r,
          "home kept" if (home / "docs" / "cv.txt").exists() else "home DELETED")


def _flip(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def probe_corrupt(p: Probe) -> None:
    d = p.work / "D"
    p.run(*GEN, "--out", str(d))
    _flip(d / "depth" / "c" / "1" / "0" / "0")
    r = p.run(*GEN, "--out", str(d), "--json")
    summary = json.loads(r["out"]) if r["rc"] == 0 else {}
    v = p.run("store", "verify", str(d))
    p.add("generate rerun on a corrupted shard", r,
          f"generated {summary.get('generated')}, finalized {summary.get('finalized')}; "
          f"store verify afterwards rc={v['rc']}")


def probe_train(p: Probe) -> None:
    e1, e2 = p.work / "E1", p.work / "E2"
    p.run(*GEN[:4], "16", *GEN[5:], "--out", str(e1))  # 4 shards: 0-1 the box, 2-3 the cylinder
    shutil.copytree(e1, e2)
    for shard in (1, 3):  # one shard of each object, so the training side has one whatever the split
        (e1 / "depth" / "c" / str(shard) / "0" / "0").unlink()
    chunk = e2 / "depth" / "c" / "1" / "0" / "0"
    os.truncate(chunk, chunk.stat().st_size // 2)
    train = ["train", "--epochs", "1", "--batch-size", "8", "--no-progress", "--out", str(p.work / "models")]
    for name, store in (("deleted", e1), ("truncated", e2)):
        r = p.run(*train, "--data", str(store))
        err = r["err"]
        what = f"traceback: {err[-90:]}" if "Traceback" in err else err[err.find("error:"):][:150]
        if r["rc"] == 0:
            what = "trained and registered a model (exit 0)"
        p.add(f"train on a store with a {name} shard file", r, what)


def probe_signals(p: Probe) -> None:
    for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGKILL):
        out = p.work / f"F{sig.name}"
        args = [*GEN[:4], "6000", *GEN[5:], "--workers", "2", "--out", str(out)]
        proc = subprocess.Popen(p.cli(*args), env=p.env, cwd=p.code, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (out / "shards" / "000004.json").exists():
            time.sleep(0.05)
        t0 = time.perf_counter()
        proc.send_signal(sig)
        proc.wait()
        while session_processes(proc.pid) and time.perf_counter() - t0 < 10:
            time.sleep(0.05)
        left = session_processes(proc.pid)
        r = {"rc": proc.returncode, "wall_s": round(time.perf_counter() - t0, 2),
             "peak_mb": round(sum(k for _, k in left) / 1024)}
        p.add(f"generate --workers 2, {sig.name} to the main process", r,
              f"{len(left)} processes left after {r['wall_s']} s ({r['peak_mb']} MB)")
        for pid, _ in left:
            os.kill(pid, signal.SIGKILL)


def probe_mesh(p: Probe) -> None:
    gib = 1 << 30
    ply = p.work / "big.ply"
    nv = (gib - 200) // 12
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {nv}\nproperty float x\n"
              "property float y\nproperty float z\nelement face 0\n"
              "property list uchar int vertex_indices\nend_header\n").encode()
    ply.write_bytes(header)
    os.truncate(ply, len(header) + 12 * nv)  # sparse: no disk used
    obj = p.work / "big.obj"
    obj.write_bytes(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    os.truncate(obj, gib)
    for path in (ply, obj):
        r = p.run("objects", "add", str(path), timeout=900)
        p.add(f"objects add: 1 GiB sparse {path.suffix}", r, r["err"][-120:])


def probe_payloads(p: Probe) -> None:
    script = ("from shared.contract import PlanObjectPayload as P\n"
              "for kw in (dict(count=10**9), dict(hand='/etc/passwd')):\n"
              "    try:\n        P(object_id='pbox', **kw); print('accepted', kw)\n"
              "    except Exception as e:\n        print('refused', kw)\n")
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", script], env=p.env, cwd=p.code, capture_output=True,
                         text=True)
    r = {"rc": res.returncode, "wall_s": round(time.perf_counter() - t0, 2), "peak_mb": 0}
    p.add("plan payload count=1e9 / hand=/etc/passwd", r, "; ".join(res.stdout.split("\n")[:2]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", type=Path, default=Path(__file__).resolve().parents[1])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--skip", default="", help="comma list of probes to skip: out,corrupt,train,signals,mesh")
    args = ap.parse_args()
    skip = set(args.skip.split(","))
    with tempfile.TemporaryDirectory(prefix="dg-probe-") as tmp:
        p = Probe(args.code.resolve(), Path(tmp))
        setup(p)
        for name, fn in (("out", probe_out), ("corrupt", probe_corrupt), ("train", probe_train),
                         ("signals", probe_signals), ("mesh", probe_mesh), ("payloads", probe_payloads)):
            if name not in skip:
                fn(p)
    load = os.getloadavg()
    lines = [f"load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}", "",
             "| probe | exit | wall s | peak MB | outcome |", "|---|---|---|---|---|"]
    lines += [f"| {r['probe']} | {r['rc']} | {r['wall_s']} | {r['peak_mb']} | {r['outcome']} |"
              for r in p.rows]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
