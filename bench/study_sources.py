"""Per-view study of the default policy's grasp sources (ranked choice, flat face, face, part, wall grasp).

Every source is a variant of the bundled ranked policy that returns that source's grasp whenever it has
one (else the ranked choice); all are judged on the harness's paired views (:mod:`training.evaluate.core`),
so per view one can compare what each source would have given and what the shipped order gives. Writes
``OUT/sources.csv``: one row per (object, view) with, per source, whether it had a grasp, FC, the robust
FC share, the quality network's logit (``*_net``) and the silhouette score (``*_sil``, degrees) of its pose
after AVPP on the network input (what ``RankingConfig.source_choice`` compares), and the ranked score, plus
the view's features the policy can see.

    python -m bench.study_sources --objects "usr-pval2-*,rnd-05?" --views 8 --robust-n 30 --out OUT
    python -m bench.study_sources --objects "usr-parts-*" --sources wall --part wall_refine_steps=0 --out OUT

``--face KEY=VALUE`` and ``--part KEY=VALUE`` set ``FaceConfig`` and ``SliceConfig`` options of the
sources (a comma in the value makes a tuple); :mod:`bench.simulate_fallbacks` merges such a study's
columns into a full one (``--faces-from``, ``--parts-from``).

Evaluation objects (YCB) are for the final check only: run this on training or validation objects.
"""

from __future__ import annotations

import argparse
import csv
import multiprocessing as mp
from dataclasses import replace
from pathlib import Path

import numpy as np

SOURCES = {  # source -> (fallbacks, the ranked score under which each is tried)
    "ranked": ((), None),
    "flat_face": (("flat_faces",), 1e9),
    "face": (("faces",), 1e9),
    "part": (("parts",), 1e9),
    "wall": (("walls",), 1e9),
    "strip": (("strips",), 1e9),
}


class _Recording:
    """A predictor around a :class:`RankedPolicy` that keeps the last choice (seed and score)."""

    def __init__(self, policy, config):
        from shared.policies.ranking import RankedPolicy

        self.inner = RankedPolicy(policy.scorer, policy.hand, policy.camera, policy.seeders, config,
                                  model_id=policy.model_id, record=policy.record)
        self.model_id, self.camera, self.hand = policy.model_id, policy.camera, policy.hand
        self.record = policy.record
        self.last = None
        self.parts: dict[str, float] = {}

    def predict(self, depth):
        from shared.geometry.pose import pose_to_pos_rpy

        depth = np.asarray(depth, dtype=np.float32)
        self.last = self.inner.choose(depth)
        self.parts = part_scores(self.inner, depth, self.last.T)
        return pose_to_pos_rpy(self.last.T)


def part_scores(policy, depth: np.ndarray, T: np.ndarray) -> dict[str, float]:
    """Each scorer's score of ``T`` (4, 4) after AVPP on ``depth`` (``-inf`` where AVPP finds no free pose),
    keyed by scorer class (``TorchScorer``: the quality network's logit; ``SilhouetteScorer``: degrees)."""
    from shared.policies.labels import avpp_on_depth
    from shared.policies.ranking import bind_scorer

    scorers = getattr(policy.scorer, "scorers", (policy.scorer,))
    shifted, _, free = avpp_on_depth(policy.hand, T[None], depth, policy.camera)
    return {type(s).__name__: (float(bind_scorer(s, depth)(shifted)[0]) if free[0] else float("-inf"))
            for s in scorers}


def _predictors(face_options: dict, part_options: dict | None = None, strip_options: int = 1):
    from training.predictor import load_predictor

    base = load_predictor("default")
    out = {}
    faces = replace(base.config.faces, **face_options)
    parts = replace(base.config.parts, **(part_options or {}))
    for name, (fallbacks, below) in SOURCES.items():
        config = replace(base.config, fallbacks=fallbacks, face_below=below, flat_face_below=below,
                         part_below=None, faces=faces, parts=parts, source_choice=False)
        if name == "strip" and strip_options > 1:  # the judge picks among the strips; any strip beats ranked
            config = replace(config, source_choice=True, source_bias=(("strips", 1e6),),
                             source_parts_below=None, strip_options=strip_options)
        out[name] = _Recording(base, config)
    return base, out


_WORKER: dict = {}  # per worker process: the bundled policy and its source variants, loaded once


def _init_worker(face_options: dict, sources: tuple[str, ...], part_options: dict | None = None,
                 strip_options: int = 1) -> None:
    base, preds = _predictors(face_options, part_options, strip_options)
    _WORKER.update(base=base, preds={k: v for k, v in preds.items() if k in sources})


def _object_rows(args):
    obj, views, robust_n, seed = args
    from shared.geometry.camera import CameraIntrinsics
    from shared.rendering import get_renderer
    from shared.rendering.poses import PoseSamplerConfig
    from shared.rendering.views import render_view
    from training.evaluate.core import copy_rng, evaluate_sample, view_rng

    base, preds = _WORKER["base"], _WORKER["preds"]
    render = get_renderer("pybullet", CameraIntrinsics())
    hull = np.asarray(obj.mesh.convex_hull.vertices, dtype=float)
    rng = view_rng(seed, obj.id)
    rows = []
    for j in range(views):
        depth, T = render_view(obj, hull, render, PoseSamplerConfig(), rng)
        row = {"object": obj.id, "view": j}
        row["score"] = float("nan")  # the ranked score: the same for every source
        for name, p in preds.items():
            p.last, p.parts = None, {}  # the pipeline may reject the view before the policy runs
            o = evaluate_sample(obj, base.hand, p, depth, T, render.camera, robust_n,
                                copy_rng(seed, obj.id, j), view=j, method=name)
            row[f"{name}_has"] = int(name == "ranked" or (p.last is not None and p.last.seed < 0))
            row[f"{name}_fc"] = int(o.force_closure)
            row[f"{name}_rfc"] = round(o.robust_fc, 3)
            row[f"{name}_fail"] = o.failure
            row[f"{name}_net"] = round(p.parts.get("TorchScorer", float("nan")), 3)
            row[f"{name}_sil"] = round(p.parts.get("SilhouetteScorer", float("nan")), 3)
            if p.last is not None:
                row["score"] = round(float(p.last.score), 3)
        row["pixels"] = int((depth > 0).sum())
        rows.append(row)
    return rows


def _number(text: str) -> int | float:
    """An integer option as an int (``stride=2``, ``wall_refine_steps=0``), anything else as a float."""
    return int(text) if text.lstrip("-").isdigit() else float(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", required=True)
    ap.add_argument("--views", type=int, default=8)
    ap.add_argument("--robust-n", type=int, default=30)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--sources", default=",".join(SOURCES), help="comma list of sources to judge")
    ap.add_argument("--face", action="append", default=[], metavar="KEY=VALUE",
                    help="a FaceConfig option for the face sources, e.g. thin_inward_m=0.01")
    ap.add_argument("--strip-options", type=int, default=1,
                    help="the strip source: the judge picks among the strip grasps of that many faces")
    ap.add_argument("--part", action="append", default=[], metavar="KEY=VALUE",
                    help="a SliceConfig option for the part source, e.g. gcp_depths_m=0.012,0.022,0.05")
    a = ap.parse_args()
    from shared.objects.catalogue import Catalogue
    from training.evaluate.run import portable

    cat = Catalogue()
    objs = [portable(cat.load(e)) for e in cat.select(a.objects)]
    face_options = {k: (v == "true") if v in ("true", "false") else float(v)
                    for k, v in (kv.split("=", 1) for kv in a.face)}
    part_options = {k: tuple(float(x) for x in v.split(",")) if "," in v else _number(v)
                    for k, v in (kv.split("=", 1) for kv in a.part)}
    sources = tuple(a.sources.split(","))
    jobs = [(o, a.views, a.robust_n, a.seed) for o in objs]
    with mp.get_context("forkserver").Pool(a.workers, _init_worker,
                                           (face_options, sources, part_options, a.strip_options)) as pool:
        rows = [r for rs in pool.imap(_object_rows, jobs) for r in rs]
    a.out.mkdir(parents=True, exist_ok=True)
    with open(a.out / "sources.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"{len(rows)} views -> {a.out / 'sources.csv'}")


if __name__ == "__main__":
    main()
