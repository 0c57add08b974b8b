"""One progress convention (``shared.progress``): ``progress(done, total, **info)``, taken by the library
functions of planning, generation, training and evaluation; the bars that draw it live in services/cli."""

from __future__ import annotations

import inspect

import pytest

from shared.progress import as_event, events_to, report


def test_report_skips_none_and_passes_info():
    report(None, 1, 2, stage="x")  # no callback: nothing happens
    seen = []
    report(lambda d, t, **i: seen.append((d, t, i)), 1, 2, stage="samples", object="a")
    assert seen == [(1, 2, {"stage": "samples", "object": "a"})]


def test_events_are_json_dicts_named_by_their_stage():
    assert as_event(3, 10, stage="samples") == {"event": "samples", "done": 3, "total": 10}
    assert as_event(1, 6) == {"event": None, "done": 1, "total": 6}
    events: list[dict] = []
    progress = events_to(events.append)
    progress(0, 2, stage="planned", object="a", index=0, grasps=4)
    assert events == [{"event": "planned", "done": 0, "total": 2, "object": "a", "index": 0, "grasps": 4}]


def _library_functions():
    from shared.generation.coordinator import build_store, create_store
    from shared.generation.local import generate_local, repair_local
    from shared.generation.planning import plan_poses, store_object_grasps
    from shared.generation.shard import generate_shard
    from training.evaluate.run import run_evaluation
    from training.quality.data import generate_dataset
    from training.quality.train import train_quality
    from training.train import train

    return [build_store, create_store, generate_local, repair_local, plan_poses, store_object_grasps,
            generate_shard, run_evaluation, train, generate_dataset, train_quality]


@pytest.mark.parametrize("fn", _library_functions(), ids=lambda f: f.__qualname__)
def test_every_long_library_function_takes_a_progress(fn):
    annotation = str(inspect.signature(fn).parameters["progress"].annotation)
    assert "Progress" in annotation, f"{fn.__module__}.{fn.__qualname__}: progress is {annotation}"


def test_the_cli_bars_take_the_same_calls():
    from services.cli.progress import CountProgress, GenerationProgress
    from services.cli.train import _ProgressView

    with CountProgress("planning", "grasps") as bar:
        bar(2, 6)
        bar(6, 6, stage="ignored")
        (task,) = bar.bar.tasks
        assert (task.completed, task.total) == (6, 6)
    with GenerationProgress() as gen:
        gen(0, 4, stage="samples")
        gen(4, 4, stage="samples")
        assert gen.bar.tasks[0].completed == 4
    with _ProgressView(True) as view:
        view(0, 2, stage="start", model_id="m", epochs=2, steps=3, train_samples=9, val_samples=3,
             start_epoch=0, device="cpu", root="r")
        view(2, 6, stage="step", epoch=1, step=2, steps=3, loss=0.5, samples_per_s=10.0)
        assert view.bar.tasks[0].completed == 2
        view(1, 2, stage="epoch", epoch=1.0, train_loss=0.5)
