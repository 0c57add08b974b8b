"""Same grasps, less time: the default policy of this checkout against another checkout's (issue 10).

    .venv/bin/python -m bench.bench_choices --ref-root DIR [--views 80] [--repeats 3] [--ref-policy]
        [--json out.json]

``DIR`` is a checkout of older code (``git worktree add --detach DIR <commit>``). Renders ``--views``
deterministic depth views once (never YCB): object-only 200 x 200 views of built-in random_urdfs
(``rnd-010`` on, two each) and of generated primitives (:mod:`training.quality.primitives`), and 640 x 480
tabletop scenes (plane fit, resampling). One worker process per checkout (``PYTHONPATH`` = its root, one
torch thread as the server) loads the ranked policy from one copy of the bundled quality network (the
bundled files may be retrained meanwhile) and runs the whole pipeline
(:func:`shared.inference.pipeline.grasp_from_depth`) on each view. The two workers take the views in turn,
view by view and ``--repeats`` times, so both see the same load; per view the fastest repeat counts. With
``--ref-policy`` the old checkout loads its own bundled network and policy instead (to time a change of the
policy itself: the choices then differ where the new policy chooses otherwise).

Reported: how many views give the same choice (``RankedChoice`` pose, score, seed), the same pipeline
grasp (network frame and after AVPP) and the same warnings, or the same 422; the median over views of each
stage and of ``choose`` (``RankedPolicy.choose`` alone), old and new, wall and the worker process's CPU time
(``*_cpu_ms``: what the code costs, less inflated by other processes on a busy machine); the per-view
new/old ratios of the totals; the split of ``choose`` into its steps where the code reports it
(``RankedChoice.timings_ms``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

if TYPE_CHECKING:
    from shared.geometry.camera import CameraIntrinsics
    from shared.typed import ObjectLike

REPO = Path(__file__).resolve().parents[1]
QUALITY_FILES = ("quality.pt", "quality.json")


def render_views(path: Path, count: int) -> Path:
    """Write ``count`` views to ``path`` (.npz, ``depth_i`` (H, W) m and ``camera_i`` (fx, fy, cx, cy)):
    3/5 random_urdfs, 1/5 generated primitives (object only, training camera), 1/5 tabletop scenes."""
    from shared.geometry.camera import CameraIntrinsics
    from shared.objects.catalogue import Catalogue
    from shared.rendering.poses import PoseSamplerConfig
    from shared.rendering.pybullet_renderer import PyBulletRenderer
    from shared.rendering.tabletop import VGA, render_tabletop
    from shared.rendering.views import render_view
    from training.quality.primitives import KINDS, primitive_mesh

    train, vga = PyBulletRenderer(CameraIntrinsics()), PyBulletRenderer(VGA)
    catalogue = Catalogue()
    n_table = n_prim = count // 5
    n_rnd = count - n_table - n_prim
    depths: list[tuple[np.ndarray, CameraIntrinsics]] = []
    rng = np.random.default_rng(7)
    for i in range(n_rnd):
        obj = catalogue.load(f"rnd-{10 + i // 2:03d}")
        depth, _ = render_view(obj, np.asarray(obj.mesh.convex_hull.vertices), train, PoseSamplerConfig(),
                               np.random.default_rng([i, 1]))
        depths.append((depth, train.camera))
    for i in range(n_prim):
        mesh = primitive_mesh(KINDS[i % len(KINDS)], rng)
        prim = cast("ObjectLike", _MeshObject(mesh, f"prim-{i}"))  # render_view reads mesh, mass, name only
        depth, _ = render_view(prim, np.asarray(mesh.convex_hull.vertices), train, PoseSamplerConfig(),
                               np.random.default_rng([i, 2]))
        depths.append((depth, train.camera))
    for i in range(n_table):
        obj = catalogue.load(f"rnd-{40 + i:03d}") if i % 2 else primitive_mesh(KINDS[i % len(KINDS)], rng)
        scene = render_tabletop(obj, vga, float(25 + 5 * (i % 5)), np.random.default_rng([i, 3]))
        depths.append((scene.depth, VGA))
    arrays: dict[str, np.ndarray] = {}
    for i, (depth, cam) in enumerate(depths):
        arrays[f"depth_{i}"] = depth
        arrays[f"camera_{i}"] = np.array([cam.fx, cam.fy, cam.cx, cam.cy])
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]  # numpy's stub types **kwds as bool
    return path


class _MeshObject:
    """A generated mesh as ``render_view`` takes it (``mesh``, ``mass.center_of_mass``, ``name``, ``id``)."""

    def __init__(self, mesh, name: str):
        from types import SimpleNamespace

        self.mesh, self.name, self.id = mesh, name, name
        self.mass = SimpleNamespace(center_of_mass=np.asarray(mesh.center_mass, dtype=float))


def worker(views: Path, weights: Path) -> None:
    """Answer view indices read from stdin (one per line) with one JSON line each on stdout: the choice,
    the pipeline's grasp or 422, and the times (module doc). The first line written names the code root."""
    import torch

    import shared
    from shared.errors import DepthgraspError
    from shared.inference.options import GraspOptions
    from shared.inference.pipeline import grasp_from_depth
    from training.quality.policy import load_ranked_predictor

    torch.set_num_threads(1)  # as the server (DEPTHGRASP_API_TORCH_THREADS default)
    policy = load_ranked_predictor(weights, None)
    if policy is None:
        raise SystemExit(f"no quality network in {weights}")
    data = np.load(views)
    out = sys.stdout
    out.write(json.dumps({"code": str(Path(shared.__file__).resolve().parents[1])}) + "\n")
    out.flush()
    for line in sys.stdin:
        i = int(line)
        fx, fy, cx, cy = (float(x) for x in data[f"camera_{i}"])
        depth = data[f"depth_{i}"]
        row: dict = {}
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            res = grasp_from_depth(depth, GraspOptions(fx=fx, fy=fy, cx=cx, cy=cy), policy)
        except DepthgraspError as exc:
            row["error"] = f"{exc.code}: {exc.message}"
        else:
            row["total_ms"] = (time.perf_counter() - t0) * 1e3
            row["total_cpu_ms"] = (time.process_time() - c0) * 1e3  # the process: helper threads too
            row.update({f"stage_{k}": v for k, v in res.timings_ms.items()})
            t0, c0 = time.perf_counter(), time.process_time()
            choice = policy.choose(res.network_input)
            row["choose_ms"] = (time.perf_counter() - t0) * 1e3
            row["choose_cpu_ms"] = (time.process_time() - c0) * 1e3
            row.update({f"choose_{k}": v for k, v in (getattr(choice, "timings_ms", None) or {}).items()})
            row.update(T=np.asarray(choice.T).tolist(), score=float(choice.score), seed=int(choice.seed),
                       network_pose=res.T_cam_gcp_network.tolist(), pose=res.T_cam_gcp.tolist(),
                       warnings=list(res.warnings))
        out.write(json.dumps(row) + "\n")
        out.flush()


class _Worker:
    def __init__(self, root: Path, views: Path, weights: Path):
        env = dict(os.environ, PYTHONPATH=str(root))
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker", str(views), "--weights",
             str(weights)],
            cwd=str(root), env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.code = Path(json.loads(self._read())["code"])

    def _read(self) -> str:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"the worker for {self.proc.args!r} ended")
        return line

    def run(self, i: int) -> dict:
        assert self.proc.stdin is not None
        self.proc.stdin.write(f"{i}\n")
        self.proc.stdin.flush()
        return json.loads(self._read())

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(30)


def same_choice(a: dict, b: dict, tol: float = 1e-9) -> bool:
    """The same 422, or the same choice (pose within ``tol``, score, seed), pipeline grasp and warnings."""
    if "error" in a or "error" in b:
        return a.get("error") == b.get("error")
    close = all(np.allclose(a[k], b[k], rtol=0, atol=tol) for k in ("T", "network_pose", "pose"))
    scores = a["score"] == b["score"] or abs(a["score"] - b["score"]) <= 1e-6 * max(1.0, abs(a["score"]))
    return close and scores and a["seed"] == b["seed"] and a["warnings"] == b["warnings"]


def _copy_weights(source: Path, folder: Path) -> Path:
    """``folder`` holding a copy of the quality network files of ``source`` (a ``training/pretrained``)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in QUALITY_FILES:
        (folder / name).write_bytes((source / name).read_bytes())
    return folder


def compare(ref_root: Path, count: int, repeats: int, work: Path, ref_policy: bool = False) -> dict:
    """Run both checkouts on the views (module doc); the report as a dict. With ``ref_policy`` the old
    checkout loads its own bundled network and policy (a change of the policy: the choices then differ)."""
    from training.predictor import PRETRAINED_DIR

    work.mkdir(parents=True, exist_ok=True)
    weights = _copy_weights(PRETRAINED_DIR, work / "weights")
    old_weights = (_copy_weights(ref_root / "training" / "pretrained", work / "weights-ref") if ref_policy
                   else weights)
    views = work / f"views-{count}.npz"
    if not views.is_file():
        render_views(views, count)
    workers = {"old": _Worker(ref_root, views, old_weights), "new": _Worker(REPO, views, weights)}
    try:
        if workers["old"].code != ref_root or workers["new"].code != REPO:
            raise SystemExit(f"imported the wrong code: {workers['old'].code}, {workers['new'].code}")
        load_before = os.getloadavg()
        rows: dict[str, list[list[dict]]] = {k: [[] for _ in range(count)] for k in workers}
        for rep in range(max(1, repeats)):
            for i in range(count):
                order = ("old", "new") if (i + rep) % 2 == 0 else ("new", "old")
                for label in order:
                    rows[label][i].append(workers[label].run(i))
        load_after = os.getloadavg()
    finally:
        for w in workers.values():
            w.close()
    same = [same_choice(rows["old"][i][0], rows["new"][i][0]) for i in range(count)]
    return {"views": count, "identical": int(sum(same)),
            "different": [i for i, ok in enumerate(same) if not ok],
            "errors_422": int(sum("error" in r[0] for r in rows["new"])),
            "face_grasps": int(sum(r[0].get("seed") == -1 for r in rows["new"])),
            "repeats": repeats, "load_before": load_before, "load_after": load_after,
            "old_ms": _medians(rows["old"]), "new_ms": _medians(rows["new"]),
            "ratio_total_new_over_old": _ratio(rows, "total_ms"),
            "ratio_choose_new_over_old": _ratio(rows, "choose_ms"),
            "ratio_total_cpu_new_over_old": _ratio(rows, "total_cpu_ms"),
            "ratio_choose_cpu_new_over_old": _ratio(rows, "choose_cpu_ms")}


def _best(reps: list[dict], key: str) -> float | None:
    values = [r[key] for r in reps if key in r]
    return min(values) if values else None


def _medians(rows: list[list[dict]]) -> dict:
    """Per key: the median over views of each view's fastest repeat; p90 and max of the totals."""
    keys = sorted({k for reps in rows for r in reps for k in r if k.endswith("_ms") or k.startswith(
        ("stage_", "choose_"))})
    out: dict = {}
    for key in keys:
        best = [b for reps in rows if (b := _best(reps, key)) is not None]
        out[key] = round(float(np.median(best)), 2)
        if key in ("total_ms", "choose_ms", "total_cpu_ms", "choose_cpu_ms"):
            out[key.replace("_ms", "_p90_ms")] = round(float(np.percentile(best, 90)), 2)
            out[key.replace("_ms", "_max_ms")] = round(float(np.max(best)), 2)
    return out


def _ratio(rows: dict, key: str) -> dict:
    r = [n / o for o_reps, n_reps in zip(rows["old"], rows["new"], strict=True)
         if (o := _best(o_reps, key)) and (n := _best(n_reps, key))]
    return {"median": round(float(np.median(r)), 3), "p10": round(float(np.percentile(r, 10)), 3),
            "p90": round(float(np.percentile(r, 90)), 3)}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref-root", type=Path, help="checkout of the code to compare with (old code)")
    ap.add_argument("--views", type=int, default=80)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--work", type=Path, default=None, help="views and weights go here (default: a temp dir)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--ref-policy", action="store_true",
                    help="the old checkout uses its own bundled network and policy (default: this one's)")
    ap.add_argument("--worker", type=Path, default=None, help=argparse.SUPPRESS)  # internal: views file
    ap.add_argument("--weights", type=Path, default=None, help=argparse.SUPPRESS)  # internal
    args = ap.parse_args(argv)
    if args.worker is not None:
        worker(args.worker, args.weights)
        return {}
    if args.ref_root is None:
        ap.error("--ref-root is required")
    work = args.work or Path(tempfile.mkdtemp(prefix="dg-bench-choices-"))
    os.environ.setdefault("DEPTHGRASP_HOME", str(work / "home"))
    from bench.common import emit  # here: a --worker process imports another checkout's code

    return emit(compare(args.ref_root.resolve(), args.views, args.repeats, work, args.ref_policy), args.json)


if __name__ == "__main__":
    main()
