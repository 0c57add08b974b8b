"""What the ranked policy's fallbacks and part candidates cost per request (issue 10, latency goals).

    .venv/bin/python -m bench.bench_fallbacks [--views 80] [--repeats 3] [--json out.json]

Renders the views of :func:`bench.bench_choices.render_views` (never YCB: built-in random_urdfs, generated
primitives, tabletop scenes) and runs the whole pipeline (:func:`shared.inference.pipeline.grasp_from_depth`)
on each with the bundled quality network under several policies, in one process with one torch thread (as
the server), the policies taking each view in turn and ``--repeats`` times (the fastest repeat counts), so
all see the same load:

* ``faces``: the face grasp as the only fallback (the previous release);
* ``faces+parts``: then the part grasp;
* ``record``: the bundled record's own policy, whatever it is (this release: a flat face's grasp first,
  whatever the ranked score, then face and part grasps below 15, the sixth session's face placement).

Reported per policy: p50, p90, p99 and max over views of the pipeline's wall time (ms), and how often each
fallback answered (``RankedChoice.seed`` -1: face, -2: part, -3: wall, -4: flat face).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def policies() -> dict:
    """Name -> ranked policy on the bundled quality network."""
    from training.predictor import PRETRAINED_DIR
    from training.quality.policy import PolicySpec, load_ranked_predictor
    from training.quality.train import load_quality_record

    record = PolicySpec.from_record(load_quality_record(PRETRAINED_DIR))
    specs = {"faces": replace(record, fallbacks=("faces",)),
             "faces+parts": replace(record, fallbacks=("faces", "parts")), "record": record}
    return {name: load_ranked_predictor(PRETRAINED_DIR, None, spec=spec) for name, spec in specs.items()}


def run(count: int, repeats: int) -> dict:
    import torch

    from bench.bench_choices import render_views
    from shared.errors import DepthgraspError
    from shared.inference.options import GraspOptions
    from shared.inference.pipeline import grasp_from_depth
    from shared.policies.ranking import FALLBACK_SEEDS

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        data = dict(np.load(render_views(Path(tmp) / "views.npz", count)))
    named = policies()
    answer = {seed: fallback for fallback, seed in FALLBACK_SEEDS.items()}  # RankedChoice.seed -> its source
    times: dict[str, list[float]] = {name: [] for name in named}
    answers: dict[str, dict[str, int]] = {
        name: dict.fromkeys(("ranked", *answer.values(), "422"), 0) for name in named}
    for i in range(count):
        fx, fy, cx, cy = (float(x) for x in data[f"camera_{i}"])
        options = GraspOptions(fx=fx, fy=fy, cx=cx, cy=cy)
        best = {name: np.inf for name in named}
        inputs = {}
        for _ in range(repeats):
            for name, policy in named.items():
                t0 = time.perf_counter()
                try:
                    res = grasp_from_depth(data[f"depth_{i}"], options, policy)
                except DepthgraspError:
                    continue
                best[name] = min(best[name], (time.perf_counter() - t0) * 1e3)
                inputs[name] = res.network_input
        for name, policy in named.items():
            if name not in inputs:
                answers[name]["422"] += 1
                continue
            times[name].append(best[name])
            seed = int(policy.choose(inputs[name]).seed)  # untimed: which answer the request got
            answers[name][answer.get(seed, "ranked")] += 1
    return {name: summary(times[name]) | {"answers": answers[name]} for name in named} | {
        "views": count, "repeats": repeats}


def summary(ms: list[float]) -> dict:
    a = np.asarray(ms)
    return {"n": int(a.size), "p50_ms": float(np.percentile(a, 50)), "p90_ms": float(np.percentile(a, 90)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max())}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=80)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    result = run(args.views, args.repeats)
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
