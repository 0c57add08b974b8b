"""The progress convention on tiny real runs: planning, generation, training and evaluation each report
``progress(done, total, **info)`` with ``done`` never decreasing within a stage and reaching ``total``."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
import trimesh

from shared.generation.spec import DatasetSpec
from shared.progress import events_to


def _by_stage(events: list[dict], key=lambda e: e["event"]) -> dict:
    stages: dict = defaultdict(list)
    for e in events:
        assert isinstance(e["done"], int) and isinstance(e["total"], int)
        assert 0 <= e["done"] <= e["total"], e
        stages[key(e)].append((e["done"], e["total"]))
    return stages


def _monotone_to_total(reports: list[tuple[int, int]], complete: bool = True) -> None:
    done = [d for d, _ in reports]
    assert done == sorted(done), reports
    assert len({t for _, t in reports}) == 1, reports  # one total per stage
    if complete:
        assert reports[-1][0] == reports[-1][1], reports


@pytest.fixture
def box_home(isolated_home, tmp_path):
    from shared.objects.catalogue import Catalogue

    for name, extents in (("pbox", (0.05, 0.035, 0.09)), ("qbox", (0.04, 0.04, 0.07))):
        trimesh.creation.box(extents=extents).export(tmp_path / f"{name}.stl")
        Catalogue().add(tmp_path / f"{name}.stl", name=name, split="gen")
    return isolated_home


SPEC = dict(objects="pbox,qbox", samples_per_object=3, shard_size=2, grasps_per_object=6, seed=3)


def test_planning_reports_grasps_found_of_wanted(box_home, tmp_path):
    from shared.generation.coordinator import prepare_store
    from shared.generation.planning import store_object_grasps

    attrs = prepare_store(DatasetSpec(**SPEC), str(tmp_path / "p.zarr"))
    events: list[dict] = []
    grasps = store_object_grasps(attrs, 0, events_to(events.append))
    stages = _by_stage(events)
    assert set(stages) == {None}  # one kind of report: no stage
    _monotone_to_total(stages[None], complete=False)
    assert stages[None][-1] == (len(grasps), 6) and stages[None][0][0] == 0


def test_generation_reports_each_stage_monotone_to_its_total(box_home, tmp_path):
    from shared.generation.local import generate_local
    from shared.generation.shard import generate_shard

    events: list[dict] = []
    summary = generate_local(DatasetSpec(**SPEC), str(tmp_path / "g.zarr"), workers=1,
                             progress=events_to(events.append))
    assert summary["num_samples"] == 6
    stages = _by_stage(events)
    assert list(stages) == ["planning", "planned", "samples"]
    _monotone_to_total(stages["planned"])
    assert stages["planned"][-1] == (2, 2)
    _monotone_to_total(stages["samples"])
    assert stages["samples"][-1] == (6, 6)
    per_object = _by_stage([e for e in events if e["event"] == "planning"], key=lambda e: e["index"])
    assert sorted(per_object) == [0, 1]
    for reports in per_object.values():
        _monotone_to_total(reports, complete=False)
    # one shard on its own: samples of the shard (the store is complete: a skipped shard reports nothing)
    shard: list[dict] = []
    generate_local(DatasetSpec(**{**SPEC, "seed": 4}), str(tmp_path / "h.zarr"), workers=1, progress=False)
    from shared.store.location import StoreLocation
    from shared.store.writer import remove_marker

    remove_marker(StoreLocation.parse(str(tmp_path / "h.zarr")), 1)
    generate_shard(str(tmp_path / "h.zarr"), 1, events_to(shard.append))
    _monotone_to_total(_by_stage(shard)[None])
    assert shard[-1]["done"] == 2


def test_training_reports_each_stage_monotone_to_its_total(tmp_path):
    from tests.integration.test_train_support import write_tiny_store
    from training.config import TrainConfig
    from training.train import train

    url = write_tiny_store(str(tmp_path / "t.zarr"), 8, 8, num_objects=3, rotate="tabletop")
    config = TrainConfig.build(data=[url], arch="lite", net_kwargs={"width": 8}, epochs=2, batch_size=8,
                               threads=1, out=str(tmp_path / "models"), val_fraction=0.34, log_every=1)
    events: list[dict] = []
    train(config, progress=events_to(events.append))
    stages = _by_stage(events)
    assert list(stages) == ["start", "step", "epoch", "done"]
    assert stages["start"] == [(0, 2)] and stages["done"] == [(2, 2)]
    _monotone_to_total(stages["epoch"])
    _monotone_to_total(stages["step"])
    steps = [e for e in events if e["event"] == "step"]
    assert steps[-1]["total"] == 2 * steps[-1]["steps"] and {e["epoch"] for e in steps} == {1, 2}


def test_evaluation_reports_views_monotone_to_the_total():
    import tempfile
    from pathlib import Path

    from shared.hands import load_hand
    from shared.objects.mesh_import import import_mesh
    from training.baselines import MeanPredictor
    from training.evaluate.core import HarnessConfig
    from training.evaluate.run import run_evaluation

    with tempfile.TemporaryDirectory() as tmp:
        objects = []
        for name, mesh in (("box", trimesh.creation.box((0.05, 0.04, 0.07))),
                           ("cyl", trimesh.creation.cylinder(radius=0.025, height=0.09, sections=24))):
            mesh.export(Path(tmp) / f"{name}.stl")
            objects.append(import_mesh(Path(tmp) / f"{name}.stl", name=f"progress-{name}"))
    events: list[dict] = []
    preds = {"mean": MeanPredictor(np.array([0.0, 0.0, 0.42, 0.0, 0.0, 0.0]))}
    run_evaluation(objects, load_hand("panda"), [], HarnessConfig(3, 10, 0), predictors=preds,
                   progress=events_to(events.append))
    stages = _by_stage(events)
    assert set(stages) == {None}
    _monotone_to_total(stages[None])
    assert stages[None][-1] == (6, 6) and len(stages[None]) == 6
