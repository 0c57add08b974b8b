"""Long commands report progress: the planners and generation call back (shared/ prints nothing and never
imports rich), the command line draws the bars (services/cli/progress.py)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

from shared.generation.local import generate_local
from shared.generation.spec import DatasetSpec
from shared.grasping.config import EvalConfig
from shared.grasping.planners import get_planner
from shared.hands import load_hand
from shared.objects.model import ObjectModel, mass_properties
from shared.progress import events_to

SHARED = Path(__file__).resolve().parents[2] / "shared"


def test_shared_never_imports_rich():
    pattern = re.compile(r"^\s*(import rich|from rich)", re.MULTILINE)
    offenders = [str(p.relative_to(SHARED.parent)) for p in SHARED.rglob("*.py")
                 if pattern.search(p.read_text())]
    assert offenders == []


@pytest.mark.parametrize("planner", ["approach", "antipodal"])
def test_planners_report_grasps_found(planner):
    mesh = trimesh.creation.icosphere(2, 0.03)
    sphere = ObjectModel(id="ball", name="ball", source="test", split="test", mesh=mesh,
                         mass=mass_properties(mesh), watertight=True)
    calls = []
    result = get_planner(planner, {"evaluation": EvalConfig(ows_samples=30).model_dump()}).run(
        sphere, load_hand("panda"), 6, np.random.default_rng(1), progress=lambda f, w: calls.append((f, w)))
    assert calls[0] == (0, 6) and calls[-1] == (len(result.grasps), 6)
    found = [f for f, _ in calls]
    assert found == sorted(found) and len(calls) >= 2


@pytest.fixture
def box_home(isolated_home, tmp_path):
    from shared.objects.catalogue import Catalogue

    trimesh.creation.box(extents=(0.05, 0.035, 0.09)).export(tmp_path / "pbox.stl")
    Catalogue().add(tmp_path / "pbox.stl", name="pbox", split="gen")
    return isolated_home


def test_generate_local_reports_planning_then_samples(box_home, tmp_path):
    spec = DatasetSpec(objects="pbox", samples_per_object=5, shard_size=2, grasps_per_object=6, seed=3)
    events = []
    generate_local(spec, str(tmp_path / "a.zarr"), workers=1, progress=events_to(events.append))
    kinds = [e["event"] for e in events]
    assert kinds[0] == "planning" and "planned" in kinds
    assert kinds.index("planned") < kinds.index("samples")
    done = [e["done"] for e in events if e["event"] == "samples"]
    assert done[0] == 0 and done[-1] == 5 and done == sorted(done)
    assert len(done) == 6  # one report before, then one per sample (one worker: in this process)
    # the plan cache answers the second store at once: no planning events, still the samples
    again = []
    generate_local(spec, str(tmp_path / "b.zarr"), workers=1, progress=events_to(again.append))
    assert [e["event"] for e in again if e["event"] != "samples"] == ["planned"]
    # a bool (the old signature) reports nothing and still works
    assert generate_local(spec, str(tmp_path / "c.zarr"), progress=False)["num_samples"] == 5


def test_generation_progress_bars_follow_the_events():
    from services.cli.progress import GenerationProgress

    with GenerationProgress() as bar:
        bar(0, 8, stage="planning", object="pbox", index=0, objects=2)
        bar(5, 8, stage="planning", object="pbox", index=0, objects=2)
        (task,) = bar.bar.tasks
        assert task.completed == 5 and task.total == 8 and "pbox (1/2)" in task.description
        bar(1, 2, stage="planned", object="pbox", index=0, grasps=8)
        bar(4, 10, stage="samples")
        bar(7, 10, stage="samples")
        (task,) = bar.bar.tasks
        assert task.completed == 7 and task.total == 10 and task.fields["unit"] == "samples"
    with GenerationProgress(enabled=False) as off:
        off(1, 2, stage="samples")  # a no-op


def test_plan_command_shows_planning_progress(box_home, tmp_path):
    from services.cli.main import build_app

    argv = ["plan", "pbox", "--count", "4", "--out", str(tmp_path / "g.json")]
    result = CliRunner().invoke(build_app(), argv, env={"COLUMNS": "120"}, catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert "force-closure grasps" in result.output
