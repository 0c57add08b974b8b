"""Several methods on the same views of the same objects, optionally on a process pool over objects.

A method is a :class:`MethodSpec` (a model id, or a baseline name), built into a predictor once per process
(:func:`build_predictors`). :func:`run_evaluation` returns an :class:`EvaluationRun` (per method and object a
Table I row, every outcome, the report's kept views, run times); :mod:`training.evaluate.outputs` writes it.
"""

from __future__ import annotations

import dataclasses
import os
import re
import time
from dataclasses import dataclass

import numpy as np

from shared.errors import InvalidInput
from shared.progress import Progress, report
from training.evaluate.core import HarnessConfig, ObjectResult, ObjectRow, evaluate_object, summarize

_STATE: dict = {}  # per worker process: hand, predictors, renderer


@dataclass(frozen=True)
class MethodSpec:
    """One method: ``kind`` ``"model"`` (``name`` a model id of :func:`training.predictor.load_predictor`,
    ``None``: the default policy; ``pretrained``: the bundled regression network alone)
    or ``"baseline"`` (``name`` in :data:`training.baselines.BASELINES`; ``mean_store`` for ``mean``)."""

    kind: str
    name: str | None = None
    mean_store: str | None = None
    label: str = ""

    def build(self, hand):
        """The predictor of this method for ``hand``."""
        if self.kind == "baseline":
            from training.baselines import make_baseline

            return make_baseline(str(self.name), hand, self.mean_store)
        if self.kind == "model":
            from training.predictor import load_predictor

            return load_predictor(self.name)
        raise InvalidInput(f"unknown method kind {self.kind!r}")


def parse_methods(models: list[str] | None, baselines: list[str] | None,
                  mean_store: str | None = None) -> list[MethodSpec]:
    """Method specs from repeatable and/or comma-separated ``--model`` / ``--baseline`` values.

    No method at all means the default model; a ``--model`` naming a baseline is that baseline. Labels are
    the model id or baseline name (``default`` for the default model), unique and safe as folder names.
    """
    from training.baselines import BASELINES

    def split(values):
        return [v.strip() for item in values or [] for v in str(item).split(",") if v.strip()]

    specs = [MethodSpec("model", None if m == "default" else m) for m in split(models)
             if m not in BASELINES]
    for b in [m for m in split(models) if m in BASELINES] + split(baselines):
        if b not in BASELINES:
            raise InvalidInput(f"unknown baseline {b!r}; choose from {', '.join(BASELINES)}")
        specs.append(MethodSpec("baseline", b, mean_store))
    specs = specs or [MethodSpec("model", None)]
    out, seen = [], set()
    for s in specs:
        label = safe_label("default" if s.kind == "model" and s.name is None else str(s.name))
        if label not in seen:
            seen.add(label)
            out.append(dataclasses.replace(s, label=label))
    return out


def safe_label(text: str) -> str:
    """``text`` usable as a folder name and table cell."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("._") or "method"


def build_predictors(specs: list[MethodSpec], hand) -> dict:
    """``{label: predictor}`` in the order of ``specs``, each warmed up with one prediction (so a network's
    first-call set-up is not charged to the first view)."""
    predictors = {s.label: s.build(hand) for s in specs}
    for p in predictors.values():
        if not hasattr(p, "observe"):  # the oracle answers only after observing a view
            h, w = int(p.camera.height), int(p.camera.width)  # shared.inference.predictor.Predictor
            yy, xx = np.mgrid[:h, :w]
            blob = np.where((yy - h / 2) ** 2 + (xx - w / 2) ** 2 < (min(h, w) / 8) ** 2, 0.42, 0.0)
            p.predict(blob.astype(np.float32))
    return predictors


@dataclass
class EvaluationRun:
    """The result of :func:`run_evaluation`.

    ``rows[method]``: one :class:`ObjectRow` per object; ``objects``: the per-object results (every
    outcome, kept views); ``model_ids[method]``: the predictor's ``model_id``; ``seconds[method]``: summed
    wall time of that method's inference and judging; ``render_seconds``; ``wall_seconds``: the whole run.
    """

    config: HarnessConfig
    hand: str
    methods: list[str]
    model_ids: dict[str, str]
    rows: dict[str, list[ObjectRow]]
    objects: list[ObjectResult]
    seconds: dict[str, float]
    render_seconds: float
    wall_seconds: float
    workers: int = 1


def portable(obj):
    """A copy of ObjectModel ``obj`` without its per-process caches (fcl geometry), picklable for a worker."""
    import trimesh

    mesh = trimesh.Trimesh(vertices=obj.mesh.vertices.copy(), faces=obj.mesh.faces.copy(), process=False)
    return dataclasses.replace(obj, mesh=mesh)


def _init_worker(specs: list[MethodSpec], hand_name: str, renderer: str,
                 owner_pid: int | None = None) -> None:
    from shared.generation.local import exit_with_owner
    from shared.geometry.camera import CameraIntrinsics
    from shared.hands import load_hand
    from shared.rendering import get_renderer

    try:  # one thread per worker process: the pool is the parallelism
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    exit_with_owner(owner_pid)  # a killed evaluate leaves no worker behind
    hand = load_hand(hand_name)
    _STATE.update(hand=hand, predictors=build_predictors(specs, hand),
                  renderer=get_renderer(renderer, CameraIntrinsics()))


def _work(obj, config: HarnessConfig) -> ObjectResult:
    return evaluate_object(obj, _STATE["hand"], _STATE["predictors"], config, _STATE["renderer"])


def run_evaluation(objects, hand, specs: list[MethodSpec], config: HarnessConfig, workers: int = 1,
                   progress: Progress | None = None, predictors: dict | None = None) -> EvaluationRun:
    """Every method of ``specs`` on the same views of every object of ``objects`` (ObjectModels).

    ``workers > 1``: a spawn process pool over objects, each worker building its predictors once (results
    are identical to ``workers=1``). ``progress(views_done, total_views)`` (:mod:`shared.progress`) after each
    view (after each object with a pool). ``predictors``:
    ready-made ``{label: predictor}`` for the in-process run (tests), used instead of building ``specs``.
    """
    t0 = time.perf_counter()
    objects = list(objects)
    if workers > 1 and predictors is None and len(objects) > 1:
        results = _pooled(objects, hand, specs, config, workers, progress)
        labels = [s.label for s in specs]
        model_ids = {s.label: s.label if s.kind == "baseline" else str(s.name or "default") for s in specs}
    else:
        from shared.geometry.camera import CameraIntrinsics
        from shared.rendering import get_renderer

        predictors = predictors or build_predictors(specs, hand)
        labels = list(predictors)
        model_ids = {m: str(getattr(p, "model_id", m)) for m, p in predictors.items()}
        render = get_renderer(config.renderer, CameraIntrinsics())
        results, n = [], config.samples_per_object
        for i, obj in enumerate(objects):
            cb = None if progress is None else (lambda j, i=i: progress(i * n + j + 1, len(objects) * n))
            results.append(evaluate_object(obj, hand, predictors, config, render, cb))
    rows = {m: [summarize(r, r.outcomes[m]) for r in results] for m in labels}
    seconds = {m: round(sum(o.seconds for r in results for o in r.outcomes[m]), 2) for m in labels}
    return EvaluationRun(config, hand.name, labels, model_ids, rows, results, seconds,
                         round(sum(r.render_seconds for r in results), 2), round(time.perf_counter() - t0, 2),
                         max(1, int(workers)))


def _pooled(objects, hand, specs, config, workers, progress: Progress | None) -> list[ObjectResult]:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = mp.get_context("spawn")
    results: list[ObjectResult | None] = [None] * len(objects)
    with ProcessPoolExecutor(max_workers=min(workers, len(objects)), mp_context=ctx, initializer=_init_worker,
                             initargs=(specs, hand.name, config.renderer, os.getpid())) as pool:
        futures = {pool.submit(_work, portable(o), config): i for i, o in enumerate(objects)}
        for done, fut in enumerate(as_completed(futures), 1):
            results[futures[fut]] = fut.result()
            report(progress, done * config.samples_per_object, len(objects) * config.samples_per_object)
    return results  # type: ignore[return-value]
