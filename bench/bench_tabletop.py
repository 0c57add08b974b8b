"""Tabletop scenes through ``POST /grasp`` (issue 11): built-in objects on a table, tilted cameras, no table
information in the request.

For each of ``--objects`` (built-in random_urdfs objects; never the YCB evaluation meshes) one scene is
rendered (``shared.rendering.tabletop``: object resting on a 2 m table, camera 0.6 m from it, tilt drawn from
``--tilts``, random yaw, azimuth and a few cm of offset) at 640 x 480 (RealSense-like intrinsics). Each goes
through the in-process API (``TestClient``, the default served model) with only ``fx fy cx cy``. Counted:

* answered 200, or 422 (with the reason);
* the grasp lies at the object: the GCP within 40 mm of the object's surface (or inside; as the e2e test);
* the GCP lies above the table top;
* the open hand is free of the table: every link's convex hull (which contains the link's collision mesh) lies
  above the table top (the table mesh is a slab whose top face is z = 0);
* the open hand is free of the object's depth points (the hand's own mesh test).

``--before DIR`` also writes the scenes as 16-bit PNGs with their ground truth to DIR, so that an older
checkout can be run on the very same images (``--score DIR`` with that checkout on the path reads them).

Latency: ``--latency N`` requests of one 640 x 480 and one 1280 x 720 scene, with plane removal (one
keep-alive client, in-process; the first request of each size is a warm-up and not counted).

    .venv/bin/python bench/bench_tabletop.py --objects "rnd-08?,rnd-09?" --latency 20 \
        --out bench/results/tabletop
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

AT_OBJECT_M = 0.04


def _scenes(objects: str, tilts: tuple[float, float], seed: int):
    from shared.objects.catalogue import Catalogue
    from shared.rendering.pybullet_renderer import PyBulletRenderer
    from shared.rendering.tabletop import VGA, render_tabletop

    cat = Catalogue()
    entries = cat.select(objects)
    rng = np.random.default_rng(seed)
    renderer = PyBulletRenderer(VGA)
    tilt_values = np.linspace(tilts[0], tilts[1], len(entries))
    rng.shuffle(tilt_values)
    for entry, tilt in zip(entries, tilt_values, strict=True):
        obj = cat.load(entry)
        yield entry.id, obj, render_tabletop(obj, renderer, float(tilt), rng)


def score(body: dict, obj_mesh, scene, hand) -> dict:
    """Ground-truth checks of one 200 answer (module doc)."""
    import trimesh

    from shared.avpp import depth_primitives, placed_hulls
    from shared.geometry.pose import invert

    T = np.array(body["pose"]["matrix"])
    p_obj = (invert(scene["T_cam_obj"]) @ T)[:3, 3]
    inside = bool(obj_mesh.contains(p_obj[None])[0]) if obj_mesh.is_watertight else False
    dist = 0.0 if inside else float(trimesh.proximity.closest_point(obj_mesh, p_obj[None])[1][0])
    T_table_cam = invert(scene["T_cam_table"])

    def height(points):
        return (np.asarray(points, dtype=float) @ T_table_cam[:3, :3].T + T_table_cam[:3, 3])[:, 2]

    gcp_height = float(height(T[None, :3, 3])[0])
    hand_low = min(float(height(h.vertices).min()) for h in placed_hulls(hand, T))
    pts, half = depth_primitives(scene["object_depth"], scene["camera"])
    hits_points = len(pts) > 0 and bool(
        hand.collides_with_points(pts, float(half.min()), T, hand.open_config()))
    return {"distance_mm": round(dist * 1e3, 1), "at_object": dist <= AT_OBJECT_M,
            "gcp_height_mm": round(gcp_height * 1e3, 1), "above_table": gcp_height > 0,
            "hand_low_mm": round(hand_low * 1e3, 1), "hand_free_of_table": hand_low >= 0,
            "hand_free_of_points": not hits_points}


def _post(client, png: bytes, cam) -> tuple[int, dict, float]:
    form = {"fx": str(cam.fx), "fy": str(cam.fy), "cx": str(cam.cx), "cy": str(cam.cy)}
    t0 = time.perf_counter()
    r = client.post("/grasp", files={"depth": ("d.png", png, "image/png")}, data=form)
    return r.status_code, r.json(), (time.perf_counter() - t0) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", default="rnd-08?,rnd-09?")
    ap.add_argument("--tilts", default="30,60", help="min,max tilt from straight down, degrees")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--latency", type=int, default=0, help="requests per image size for the latency run")
    ap.add_argument("--out", type=Path, default=Path("bench/results/tabletop"))
    ap.add_argument("--before", type=Path, default=None, help="also write the scenes to this folder")
    ap.add_argument("--score", type=Path, default=None,
                    help="only post the scenes saved in this folder (by --before) with the code on the path")
    args = ap.parse_args()
    if args.score is not None:
        return score_saved(args.score, args.out)

    import trimesh  # noqa: F401
    from fastapi.testclient import TestClient

    from services.api import create_app
    from services.api.settings import ApiSettings
    from shared.hands import load_hand
    from shared.inference.depth_io import encode_png16

    tilts = tuple(float(x) for x in args.tilts.split(","))
    hand = load_hand("panda")
    rows = []
    args.out.mkdir(parents=True, exist_ok=True)
    empty = tempfile.mkdtemp(prefix="tabletop-registry-")  # no registry model: the bundled default serves
    with TestClient(create_app(ApiSettings(registry_root=empty))) as client:
        model = client.get("/readyz").json().get("model")
        for oid, obj, sc in _scenes(args.objects, tilts, args.seed):
            png = encode_png16(sc.depth)
            status, body, ms = _post(client, png, sc.camera)
            row = {"object": oid, "tilt_deg": round(sc.tilt_deg, 1), "status": status, "ms": round(ms, 1)}
            scene = {"T_cam_obj": sc.T_cam_obj, "T_cam_table": sc.T_cam_table,
                     "object_depth": np.round(sc.object_depth * 1000) / 1000, "camera": sc.camera}
            if status == 200:
                row.update(score(body, obj.mesh, scene, hand))
                row["object_pixels"] = body["object_pixels"]
                plane = (body.get("segmentation") or {}).get("plane") or {}
                row["plane"] = plane.get("source")
                row["approach_tilt_deg"] = body["avpp"].get("approach_tilt_deg")
                row["warnings"] = body.get("warnings", [])
            else:
                row["error"] = body.get("error", {}).get("message", "")[:200]
            rows.append(row)
            print(json.dumps(row), flush=True)
            if args.before is not None:
                args.before.mkdir(parents=True, exist_ok=True)
                (args.before / f"{oid}.png").write_bytes(png)
                c = sc.camera
                np.savez(args.before / f"{oid}.npz", T_cam_obj=sc.T_cam_obj, T_cam_table=sc.T_cam_table,
                         object_depth=sc.object_depth, tilt=sc.tilt_deg,
                         camera=[c.width, c.height, c.fx, c.fy, c.cx, c.cy])
        latency = _latency(client, args.latency) if args.latency else {}
    summary = _summary(rows)
    load = os.getloadavg()
    out = {"model": model, "objects": args.objects, "tilts": tilts, "summary": summary, "rows": rows,
           "latency_ms": latency, "load_avg": [round(x, 2) for x in load]}
    (args.out / "tabletop.json").write_text(json.dumps(out, indent=1))
    print(json.dumps({"summary": summary, "latency_ms": latency, "load": out["load_avg"]}, indent=1))


def score_saved(folder: Path, out: Path) -> None:
    """Post the scenes of ``folder`` (16-bit PNG + ground truth .npz) to the in-process API of the code on
    ``sys.path`` (an older checkout, for the "before" numbers) and score them like :func:`main`."""
    from fastapi.testclient import TestClient

    from services.api import create_app
    from services.api.settings import ApiSettings
    from shared.geometry.camera import CameraIntrinsics
    from shared.hands import load_hand
    from shared.objects.catalogue import Catalogue

    cat, hand, rows = Catalogue(), load_hand("panda"), []
    out.mkdir(parents=True, exist_ok=True)
    empty = tempfile.mkdtemp(prefix="tabletop-registry-")
    with TestClient(create_app(ApiSettings(registry_root=empty))) as client:
        for npz in sorted(folder.glob("*.npz")):
            gt = np.load(npz)
            w, h, fx, fy, cx, cy = gt["camera"]
            cam = CameraIntrinsics(int(w), int(h), float(fx), float(fy), float(cx), float(cy))
            status, body, ms = _post(client, npz.with_suffix(".png").read_bytes(), cam)
            row = {"object": npz.stem, "tilt_deg": round(float(gt["tilt"]), 1), "status": status,
                   "ms": round(ms, 1)}
            if status == 200:
                scene = {"T_cam_obj": gt["T_cam_obj"], "T_cam_table": gt["T_cam_table"],
                         "object_depth": np.round(gt["object_depth"] * 1000) / 1000, "camera": cam}
                row.update(score(body, cat.load(npz.stem).mesh, scene, hand))
                row["object_pixels"] = body["object_pixels"]
                row["collision_free_claimed"] = body["avpp"]["collision_free"]
            else:
                row["error"] = body.get("error", {}).get("message", "")[:200]
            rows.append(row)
            print(json.dumps(row), flush=True)
    result = {"summary": _summary(rows), "rows": rows, "load_avg": [round(x, 2) for x in os.getloadavg()]}
    (out / "tabletop.json").write_text(json.dumps(result, indent=1))
    print(json.dumps(result["summary"], indent=1))


def _summary(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["status"] == 200]
    count = {k: sum(bool(r.get(k)) for r in ok) for k in
             ("at_object", "above_table", "hand_free_of_table", "hand_free_of_points")}
    both = sum(bool(r.get("at_object") and r.get("above_table")) for r in ok)
    refused = sum(r["status"] == 422 for r in rows)
    return {"scenes": len(rows), "answered_200": len(ok), "refused_422": refused,
            "at_object_and_above_table": both, **count}


def _latency(client, n: int) -> dict:
    from shared.inference.depth_io import encode_png16
    from shared.objects.catalogue import Catalogue
    from shared.rendering.pybullet_renderer import PyBulletRenderer
    from shared.rendering.tabletop import HD, VGA, render_tabletop

    cat = Catalogue()
    obj = cat.load(cat.get("rnd-093"))
    out = {}
    for cam in (VGA, HD):
        sc = render_tabletop(obj, PyBulletRenderer(cam), 45.0, np.random.default_rng(5))
        png = encode_png16(sc.depth)
        _post(client, png, cam)  # warm-up
        times, stages = [], []
        for _ in range(n):
            status, body, ms = _post(client, png, cam)
            if status != 200:
                raise RuntimeError(body)
            times.append(ms)
            stages.append(body["timings_ms"])
        t = np.array(times)
        per_stage = {f"{k}_p50": round(float(np.median([s[k] for s in stages])), 1)
                     for k in ("decode", "segmentation", "resample", "predict", "avpp")}
        out[f"{cam.width}x{cam.height}"] = {
            "n": n, "p50": round(float(np.median(t)), 1), "p90": round(float(np.percentile(t, 90)), 1),
            **per_stage}
    return out


if __name__ == "__main__":
    main()
