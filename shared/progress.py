"""The one progress convention of the library: ``progress(done, total, **info)``.

Every long library function (grasp planning, generation, training, evaluation) takes an optional
``progress: Progress | None`` and calls it as it goes; it never prints or draws anything itself (bars
and lines are the consumer's: ``services/cli/progress.py``, ``services/cli/train.py``,
``services/cli/quality.py``; the service counts in its run store and the train task forwards the reports
to its Celery state through :func:`as_event`).

* ``done``: units finished so far; ``total``: units in all (ints, ``0 <= done <= total``). Within one
  ``stage`` ``done`` never decreases and the last report of a completed stage has ``done == total``.
* ``info``: keyword details, JSON-able values. ``stage`` (str) names what is counted when one callback hears
  several kinds of report; a function that counts one thing only passes no ``stage``. ``info`` never holds the
  keys ``done`` and ``total``.

The reports, by function (``stage``: done / total; info):

* the planners, ``shared.grasping.cache.planned_grasps``, ``shared.generation.planning.plan_poses`` and
  ``store_object_grasps``: no stage; grasps found / wanted.
* ``shared.generation.shard.generate_shard``: no stage; samples of the shard written / its samples.
* ``shared.generation.coordinator.build_store`` (and ``generate_local``): ``planning``: grasps found /
  wanted for one object, not on a plan-cache hit; ``object``, ``index`` (0-based), ``objects``.
  ``planned``: objects planned / objects; ``object``, ``index``, ``grasps``.
* ``shared.generation.local.generate_local``: ``samples``: samples in the store / ``num_samples`` (the first
  report before the first shard: the samples already there).
* ``training.train.train``: ``start``: epochs already done (a resume) / epochs; ``model_id``, ``epochs``,
  ``steps`` (per epoch), ``train_samples``, ``val_samples``, ``start_epoch``, ``device``, ``root``.
  ``step``: optimiser steps / ``epochs * steps``; ``epoch`` (1-based), ``step`` (within the epoch),
  ``steps``, ``loss``, ``samples_per_s``. ``epoch``: epochs done / epochs; the epoch's metrics.
  ``done``: epochs / epochs; ``model_id`` and the last metrics.
* ``training.evaluate.run.run_evaluation``: no stage; views evaluated / views.
* ``training.quality.data.generate_dataset``: no stage; parts complete / parts of the dataset (parts kept
  from an earlier run counted), after each part; the part's summary (``part``, ``objects``, ``views``,
  ``candidates``, ``fc_rate``, ``seconds``).
* ``training.quality.train.train_quality``: no stage; epochs / epochs, after each epoch; the epoch's
  metrics (``epoch``, ``train_loss``, the validation ranking metrics, ``seconds``).

Only ``typing`` is imported: any module may use it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

__all__ = ["Progress", "report", "as_event", "events_to"]


class Progress(Protocol):
    """A progress callback: ``progress(done, total, **info)`` (see the module docstring)."""

    def __call__(self, done: int, total: int, /, **info: Any) -> None: ...


def report(progress: Progress | None, done: int, total: int, /, **info: Any) -> None:
    """Call ``progress(done, total, **info)`` unless ``progress`` is None."""
    if progress is not None:
        progress(int(done), int(total), **info)


def as_event(done: int, total: int, /, **info: Any) -> dict[str, Any]:
    """One report as a JSON-able dict: ``{"event": stage, "done": done, "total": total, **info}``
    (``"event"`` is None for a report without a ``stage``). For queues, task states and logs."""
    details = dict(info)
    return {"event": details.pop("stage", None), "done": int(done), "total": int(total), **details}


def events_to(sink: Callable[[dict[str, Any]], object]) -> Progress:
    """A :class:`Progress` that hands every report to ``sink`` as :func:`as_event`'s dict (``list.append``,
    a task's state update, a logger)."""

    def progress(done: int, total: int, /, **info: Any) -> None:
        sink(as_event(done, total, **info))

    return progress
