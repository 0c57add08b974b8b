"""Benchmark of the hand collision tests (run by hand, not a timed test).

    .venv/bin/python bench/hands_bench.py [--ycb ../shared/objects/ycb] [--objects 5] [--poses 2000]

Prints a markdown report:

* ``Hand.collides`` of the open hand against the fcl BVH of YCB scans (16k faces each), for
  planner-like poses (GCP on the object surface, approach along the inward normal, 0-6 cm standoff,
  random roll) and for random poses around the object; hits and misses separately.
* ``Hand.collides_with_points`` (early exit) and ``Hand.points_in_hand`` (full mask) on 20,000 and
  40,000 surface points of the same objects with the same poses.
* where the time of one ``collides`` call goes (FK cache, transforms, fcl).

Timings are per call, single thread. The machine this was first run on had 2 cores shared with
other jobs, so the numbers are pessimistic.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from shared.geometry.pose import look_at, make_pose  # noqa: E402
from shared.hands import load_hand  # noqa: E402


def bvh_object(mesh: trimesh.Trimesh):
    import fcl

    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int32))
    model.endModel()
    return fcl.CollisionObject(model, fcl.Transform())


def planner_poses(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """GCP on a surface point, Z along the inward normal, backed off 0-6 cm, random roll about Z."""
    pts, faces = trimesh.sample.sample_surface(mesh, n, seed=int(rng.integers(1 << 31)))
    normals = mesh.face_normals[faces]
    poses = []
    for p, nrm in zip(pts, normals, strict=True):
        standoff = rng.uniform(0.0, 0.06)
        eye = p + nrm * standoff
        T = look_at(eye, eye - nrm)
        roll = rng.uniform(-np.pi, np.pi)
        c, s = np.cos(roll), np.sin(roll)
        T = T @ make_pose(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), np.zeros(3))
        poses.append(T)
    return poses


def random_poses(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    from shared.geometry.pose import random_rotation

    lo, hi = mesh.bounds
    return [make_pose(random_rotation(rng), rng.uniform(lo - 0.1, hi + 0.1)) for _ in range(n)]


def time_calls(fn, args_list, repeat: int = 3) -> tuple[np.ndarray, list]:
    """Per-call seconds (best of ``repeat`` per argument) and results."""
    best = np.full(len(args_list), np.inf)
    results = [None] * len(args_list)
    for _ in range(repeat):
        for i, args in enumerate(args_list):
            t0 = time.perf_counter()
            results[i] = fn(*args)
            best[i] = min(best[i], time.perf_counter() - t0)
    return best, results


def us(x: float) -> str:
    return f"{x * 1e6:.1f} us"


def row(label: str, times: np.ndarray, hits: np.ndarray) -> str:
    def stats(t):
        if len(t) == 0:
            return "-", "-", "-"
        return us(np.mean(t)), us(np.median(t)), us(np.percentile(t, 95))

    a, h, m = stats(times), stats(times[hits]), stats(times[~hits])
    return f"| {label} | {hits.mean():.2f} | {a[0]} / {a[1]} / {a[2]} | {h[0]} / {h[2]} | {m[0]} / {m[2]} |"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--ycb", default=str(REPO.parent / "shared" / "objects" / "ycb"))
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--poses", type=int, default=2000)
    parser.add_argument("--hand", default="panda")
    args = parser.parse_args()
    files = sorted(Path(args.ycb).glob("*.obj"))[: args.objects]
    if not files:
        sys.exit(f"no YCB meshes in {args.ycb}")
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    hand = load_hand(args.hand)
    hand.collides(bvh_object(trimesh.creation.box()), np.eye(4))  # builds the link BVHs
    build = time.perf_counter() - t0
    print(f"# Hand collision benchmark ({args.hand})\n")
    print(
        f"cores: {os.cpu_count()}, load average at start: {os.getloadavg()[0]:.2f}; hand load + BVH build "
        f"{build * 1e3:.0f} ms\n"
    )
    print("## Hand.collides, open hand vs YCB BVH (16k faces)\n")
    print("per call: mean / median / p95 (all), mean / p95 (hits), mean / p95 (misses); best of 3 repeats\n")
    print("| object, poses | hit rate | all | hits | misses |")
    print("|---|---|---|---|---|")
    all_times = []
    meshes = {}
    for path in files:
        mesh = trimesh.load(path, force="mesh")
        meshes[path.stem] = mesh
        obj = bvh_object(mesh)
        for kind, poses in (
            ("planner", planner_poses(mesh, args.poses, rng)),
            ("random", random_poses(mesh, args.poses, rng)),
        ):
            times, res = time_calls(hand.collides, [(obj, T) for T in poses])
            all_times.append(times)
            print(row(f"{path.stem} ({len(mesh.faces)} faces), {kind}", times, np.array(res, dtype=bool)))
    flat = np.concatenate(all_times)
    print(
        f"\nall objects and poses: mean {us(flat.mean())}, median {us(np.median(flat))}, "
        f"p95 {us(np.percentile(flat, 95))}\n"
    )

    print("## Hand.collides_with_points / points_in_hand, open hand vs surface points\n")
    print(
        "| object | points | poses | collides_with_points mean / median / p95 | points_in_hand mean / p95 |"
    )
    print("|---|---|---|---|---|")
    for (name, mesh), kind in [
        (item, kind) for item in list(meshes.items())[:3] for kind in ("planner", "random")
    ]:
        poses = planner_poses(mesh, 300, rng) if kind == "planner" else random_poses(mesh, 300, rng)
        for n in (20000, 40000):
            pts = trimesh.sample.sample_surface(mesh, n, seed=1)[0]
            t_any, res_any = time_calls(
                lambda T, p=pts: hand.collides_with_points(p, 0.0, T), [(T,) for T in poses]
            )
            t_all, res_all = time_calls(
                lambda T, p=pts: hand.points_in_hand(p, 0.0, T), [(T,) for T in poses]
            )
            assert [bool(r) for r in res_any] == [bool(m.any()) for m in res_all]
            print(
                f"| {name} | {n} | {len(poses)} {kind} | {us(t_any.mean())} / {us(np.median(t_any))} / "
                f"{us(np.percentile(t_any, 95))} | {us(t_all.mean())} / {us(np.percentile(t_all, 95))} |"
            )

    print("\n## Where one collides call goes (open hand, planner-like poses, first object)\n")
    import fcl

    mesh = next(iter(meshes.values()))
    obj = bvh_object(mesh)
    poses = planner_poses(mesh, 2000, rng)
    n = len(poses)
    t0 = time.perf_counter()
    for _ in poses:
        hand.shape_poses_gcp(None)
    t_fk = (time.perf_counter() - t0) / n
    shape_poses = hand.shape_poses_gcp(None)
    t0 = time.perf_counter()
    Ts = [np.einsum("ij,kjl->kil", T, shape_poses) for T in poses]
    t_mul = (time.perf_counter() - t0) / n
    objects = [fcl.CollisionObject(s.fcl_geometry, fcl.Transform()) for s in hand.shapes]
    t0 = time.perf_counter()
    for T in Ts:
        for k, o in enumerate(objects):
            o.setRotation(T[k, :3, :3])
            o.setTranslation(T[k, :3, 3])
    t_tf = (time.perf_counter() - t0) / n
    request = fcl.CollisionRequest()
    t0 = time.perf_counter()
    for T in Ts:
        for k, o in enumerate(objects):
            o.setRotation(T[k, :3, :3])
            o.setTranslation(T[k, :3, 3])
            fcl.collide(o, obj, request, fcl.CollisionResult())
    t_collide = (time.perf_counter() - t0) / n - t_tf
    times, _ = time_calls(hand.collides, [(obj, T) for T in poses], repeat=3)
    print("| step | per call |")
    print("|---|---|")
    print(f"| FK / shape poses (cached for the open hand) | {us(t_fk)} |")
    print(f"| GCP pose x shape poses | {us(t_mul)} |")
    print(f"| setRotation + setTranslation, {len(objects)} shapes | {us(t_tf)} |")
    print(f"| fcl.collide, all {len(objects)} shapes (no early exit) | {us(t_collide)} |")
    print(f"| Hand.collides total (early exit at the first hit), mean of best of 3 | {us(times.mean())} |")


if __name__ == "__main__":
    main()
