"""Progress bars of the long commands (generate, plan, evaluate, demo, store verify --repair).

The library reports progress through one callback convention, ``progress(done, total, **info)``
(:mod:`shared.progress`), and prints nothing (``shared/`` never imports rich): the planners report grasps
found of wanted, :func:`shared.generation.local.generate_local` its ``planning`` / ``planned`` / ``samples``
stages, :func:`training.evaluate.run.run_evaluation` views done of total. These classes turn the reports into
rich bars on stderr (``services/cli/train.py`` draws training's).
"""

from __future__ import annotations

from typing import Any

from services.cli.common import console


def _progress(transient: bool = False):
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.fields[unit]}"),
        TaskProgressColumn(), _RateColumn(), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
        console=console, transient=transient,
    )


def _rate_column_cls():
    from rich.progress import ProgressColumn
    from rich.text import Text

    class RateColumn(ProgressColumn):
        """``12 samples/s`` (the task's ``unit`` field), ``--`` before the first report."""

        def render(self, task):
            speed = task.finished_speed or task.speed
            unit = task.fields.get("unit", "")
            return Text(f"-- {unit}/s" if speed is None else f"{speed:,.1f} {unit}/s" if speed < 10
                        else f"{speed:,.0f} {unit}/s")

    return RateColumn


def _RateColumn():  # noqa: N802 - a factory that reads like a class
    return _rate_column_cls()()


class _Bars:
    """A rich Progress that is a no-op when disabled; a context manager."""

    def __init__(self, enabled: bool = True, transient: bool = False):
        self.bar = _progress(transient) if enabled else None

    def __enter__(self):
        if self.bar is not None:
            self.bar.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.__exit__(*exc)


class CountProgress(_Bars):
    """One bar: a :class:`shared.progress.Progress` (a planner's grasps found of wanted, evaluation's
    views)."""

    def __init__(self, description: str, unit: str, enabled: bool = True, transient: bool = False):
        super().__init__(enabled, transient)
        self.description, self.unit, self.task = description, unit, None

    def __call__(self, done: int, total: int, /, **_info: Any) -> None:
        if self.bar is None:
            return
        if self.task is None:
            self.task = self.bar.add_task(self.description, total=total, completed=done, unit=self.unit)
        else:
            self.bar.update(self.task, completed=done, total=total)


class GenerationProgress(_Bars):
    """The bars of :func:`shared.generation.local.generate_local`'s reports (a
    :class:`shared.progress.Progress`): planning each object (grasps found of wanted), then samples (done of
    total, samples/s, ETA)."""

    def __init__(self, enabled: bool = True):
        super().__init__(enabled)
        self.planning = self.samples = None

    def __call__(self, done: int, total: int, /, **info: Any) -> None:
        if self.bar is None:
            return
        stage = info.get("stage")
        if stage == "planning":
            label = f"planning {info['object']} ({info['index'] + 1}/{info['objects']})"
            if self.planning is None:
                self.planning = self.bar.add_task(label, total=total, unit="grasps")
            self.bar.update(self.planning, description=label, completed=done, total=total)
        elif stage == "planned" and self.planning is not None:  # planned now (a plan-cache hit is silent)
            self.bar.remove_task(self.planning)
            self.planning = None
            self.bar.console.print(f"planned {info['object']}: {info['grasps']} grasps "
                                   f"({done}/{total} objects)", highlight=False)
        elif stage == "samples":
            if self.samples is None:
                self.samples = self.bar.add_task("generating", total=total, completed=done, unit="samples")
            else:
                self.bar.update(self.samples, completed=done, total=total)
