"""CPU of each step of one default-policy request on bench_inference's view (issue 10 latency).

    PYTHONPATH=TREE .venv/bin/python bench/profile_default.py [--repeats 60] [--json out.json]

``TREE``: the checkout whose code is profiled (this one, or a worktree of older code: run both in turn to
compare). Loads the default predictor (``training.predictor.load_predictor(None)``, one torch thread as the
server, the quality network's convolutions on one thread), renders the view of ``bench.bench_inference``
(``rnd-000``, 200 x 200) and times, each step alone, the median of ``--repeats`` runs of this thread's CPU
(ms): the whole request from the PNG, decoding, segmentation + resampling + Z-compensation, ``choose`` and
its steps (seeds, outline, silhouette score of every candidate, crops, convolutions and head of the
quality network on the candidates the silhouette score leaves finite, AVPP of the best ``top_k``, their
re-score), the pipeline's AVPP and the response dict. Steps timed alone differ a little from their share
of a request (caches, allocations).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np


def _median_cpu_ms(fn, repeats: int) -> float:
    for _ in range(3):
        fn()
    times = []
    for _ in range(repeats):
        c0 = time.thread_time()
        fn()
        times.append((time.thread_time() - c0) * 1e3)
    return round(float(np.median(times)), 2)


def profile(repeats: int) -> dict:
    import torch

    from bench.bench_inference import _scene_depths
    from shared.inference.depth_io import DepthLimits, decode_depth_upload, encode_png16
    from shared.inference.options import GraspOptions
    from shared.inference.pipeline import _avpp_stage, prepare_network_input, run_grasp_pipeline
    from shared.policies.labels import avpp_on_depth
    from shared.policies.ranking import bind_scorer, candidates_from_seeds
    from training.predictor import load_predictor
    from training.quality.net import grasp_crops

    torch.set_num_threads(1)
    _, _, (cam, d), _ = _scene_depths()
    png = encode_png16(d)
    policy = load_predictor(None)
    sil, net = policy.scorer.scorers
    if hasattr(net, "threads"):
        net.threads = 1
    opts = GraspOptions(fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy)
    res = run_grasp_pipeline(png, "d.png", opts, policy)
    depth = res.network_input
    cands = candidates_from_seeds(policy.seeds(depth), policy._params, policy._rotations)
    finite = cands[np.isfinite(sil.bind(depth)(cands))]
    P, dd = torch.from_numpy(finite.astype(np.float32)), torch.from_numpy(depth)
    full = bind_scorer(policy.scorer, depth)
    top = np.argsort(-full(cands))[: policy.config.top_k]
    shifted, _, _ = avpp_on_depth(policy.hand, cands[top], depth, policy.camera)
    out: dict = {"load": os.getloadavg(), "candidates": len(cands), "finite": len(finite)}

    def t(name: str, fn) -> None:
        out[name] = _median_cpu_ms(fn, repeats)

    t("request", lambda: run_grasp_pipeline(png, "d.png", opts, policy))
    t("decode", lambda: decode_depth_upload(png, "d.png", opts.depth_scale, None, DepthLimits()))
    t("segmentation_resample_zcomp", lambda: prepare_network_input(d, cam, None, True, policy.camera))
    t("choose", lambda: policy.choose(depth))
    t("choose.seeds_candidates", lambda: candidates_from_seeds(policy.seeds(depth), policy._params,
                                                               policy._rotations))
    t("choose.outline", lambda: sil.bind(depth))
    bound = sil.bind(depth)
    t("choose.silhouette_all", lambda: bound(cands))
    t("choose.network_finite", lambda: net.bind(depth)(finite))
    fx, fy, cx, cy = net.intrinsics
    with torch.inference_mode():
        t("choose.network_finite.crops", lambda: grasp_crops(dd, P, fx, fy, cx, cy, crop=net.net.crop))
        crops, feats = grasp_crops(dd, P, fx, fy, cx, cy, crop=net.net.crop)
        t("choose.network_finite.conv", lambda: net.net._conv_no_grad(crops))
        x = net.net._conv_no_grad(crops).flatten(1)
        t("choose.network_finite.head", lambda: net.net.head(torch.cat([x, feats], dim=1)))
    t("choose.avpp_top_k", lambda: avpp_on_depth(policy.hand, cands[top], depth, policy.camera))
    t("choose.rescore_top_k", lambda: full(shifted))  # after the first score: bound, as in choose
    t("pipeline_avpp", lambda: _avpp_stage(policy.hand, res.T_cam_gcp_network, res.object_depth, cam,
                                           opts.avpp_config(), None))
    t("response_dict", lambda: res.to_dict())
    out["load_after"] = os.getloadavg()
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=60)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    results = profile(args.repeats)  # printed here, not by bench.common: an older TREE may not have it
    text = json.dumps(results, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text)
    return results


if __name__ == "__main__":
    main()
