"""The quality-network pipeline reports through ``shared.progress`` (parts of a dataset, epochs of training);
the library prints nothing, ``depthgrasp quality generate|train`` render each report as a JSON line on stderr
and ``--json`` prints only the result on stdout."""

from __future__ import annotations

import json
import os

import pytest
from typer.testing import CliRunner

from shared.progress import events_to


class _InlinePool:
    """``multiprocessing``'s Pool, run in this process (the part runner below is this test's)."""

    initargs: tuple = ()

    def __init__(self, _workers: int, initializer=None, initargs: tuple = ()):
        _InlinePool.initargs = initargs  # the settings handed to the workers (checked below)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        return None

    def imap_unordered(self, fn, jobs):
        return (fn(job) for job in jobs)


class _InlineContext:
    Pool = _InlinePool


def _summary(job) -> dict:
    _config, part, ids, _out = job
    return {"part": part, "objects": list(ids), "views": 2, "candidates": 8, "fc_rate": 0.25, "seconds": 0.1}


def test_generate_dataset_reports_parts_complete_of_all_parts(tmp_path, monkeypatch):
    import multiprocessing

    from training.quality import data as D

    monkeypatch.setattr(D, "check_training_objects", lambda _ids: None)
    monkeypatch.setattr(D, "_run_part", _summary)
    monkeypatch.setattr(multiprocessing, "get_context", lambda _method: _InlineContext())
    config = D.QualityDataConfig(objects=("a", "b", "c"), p_network_seed=0.0)
    out = tmp_path / "data"
    out.mkdir()  # part 1 complete from an earlier run: kept, counted as done
    (out / "config.json").write_text(json.dumps({"format": D.DATASET_FORMAT, **config.to_dict()}))
    (out / "part-0001").mkdir()
    (out / "part-0001" / "zarr.json").write_text(json.dumps({"attributes": {"complete": True}}))
    events: list[dict] = []
    parts = D.generate_dataset(config, out, objects_per_part=1, progress=events_to(events.append))
    assert [p["part"] for p in parts] == [0, 2]
    # the workers get this process's settings (a forkserver started earlier would lack them)
    assert _InlinePool.initargs[0]["DEPTHGRASP_HOME"] == os.environ["DEPTHGRASP_HOME"]
    assert [(e["event"], e["done"], e["total"]) for e in events] == [(None, 2, 3), (None, 3, 3)]
    assert [e["objects"] for e in events] == [["a"], ["c"]] and events[0]["fc_rate"] == 0.25
    # no callback: nothing reported, nothing printed (the default is no longer print)
    assert D.generate_dataset(config, out, objects_per_part=1) == [_summary((config, 0, ("a",), out)),
                                                                   _summary((config, 2, ("c",), out))]


def test_quality_functions_take_a_progress_and_default_to_none():
    import inspect

    from training.quality.data import generate_dataset
    from training.quality.train import train_quality

    for fn in (generate_dataset, train_quality):
        param = inspect.signature(fn).parameters["progress"]
        assert "Progress" in str(param.annotation) and param.default is None


@pytest.mark.parametrize("as_json", [False, True])
def test_quality_train_command_renders_the_epochs(isolated_home, tmp_path, monkeypatch, as_json):
    import training.quality.train as T
    from services.cli.main import build_app

    epochs = [{"epoch": 1, "train_loss": 0.7, "top1_fc": 0.5, "seconds": 1.0},
              {"epoch": 2, "train_loss": 0.6, "top1_fc": 0.6, "seconds": 2.0}]
    record = {"kind": "grasp-quality", "metrics": epochs[-1], "history": epochs}

    def fake_train(config, out, progress=None):
        assert (progress is None) == as_json
        for i, metrics in enumerate(epochs):
            if progress is not None:
                progress(i + 1, len(epochs), **metrics)
        return record

    monkeypatch.setattr(T, "train_quality", fake_train)
    argv = ["quality", "train", "--data", str(tmp_path / "d"), "--out", str(tmp_path / "q"), "--epochs", "2"]
    result = CliRunner().invoke(build_app(), argv + (["--json"] if as_json else []),
                                env={"COLUMNS": "200"}, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    if as_json:
        assert json.loads(result.stdout) == record and result.stderr == ""
    else:  # the same JSON line per epoch as before the convention, then the summary
        lines = result.stderr.strip().splitlines()
        assert [json.loads(line) for line in lines[:2]] == epochs
        assert lines[2].startswith("wrote ") and result.stdout == ""


@pytest.mark.parametrize("as_json", [False, True])
def test_quality_generate_command_renders_the_parts(isolated_home, tmp_path, monkeypatch, as_json):
    import training.quality.data as D
    from services.cli.main import build_app

    summaries = [{"part": 1, "objects": ["rnd-001"], "views": 2, "candidates": 8, "fc_rate": 0.5,
                  "seconds": 0.2}, {"part": 0, "objects": ["rnd-000"], "views": 2, "candidates": 8,
                                    "fc_rate": 0.25, "seconds": 0.3}]

    def fake_generate(config, out, workers=1, objects_per_part=8, progress=None):
        assert config.objects == ("rnd-000", "rnd-001") and (progress is None) == as_json
        assert config.source_parts == (4 if as_json else 0)  # --source-parts, off by default
        for i, summary in enumerate(summaries):
            if progress is not None:
                progress(i + 1, 2, **summary)
        return summaries

    monkeypatch.setattr(D, "generate_dataset", fake_generate)
    argv = ["quality", "generate", "--objects", "rnd-000,rnd-001", "--out", str(tmp_path / "d"),
            "--objects-per-part", "1"]
    result = CliRunner().invoke(build_app(), argv + (["--json", "--source-parts", "4"] if as_json else []),
                                env={"COLUMNS": "200"}, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    if as_json:
        assert json.loads(result.stdout) == summaries and result.stderr == ""
    else:
        assert [json.loads(line) for line in result.stderr.strip().splitlines()] == summaries
