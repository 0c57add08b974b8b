"""Files of an evaluation run: tables, comparison, grasps, a self-contained report; the mean baseline from a
store; a worker pool gives the same results as one process; the paper's Table I data."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import trimesh

from shared.hands import load_hand
from shared.objects.mesh_import import import_mesh
from shared.policies.heuristic import HeuristicPredictor
from training.baselines import MeanPredictor, OracleConfig, OraclePredictor
from training.evaluate import HarnessConfig
from training.evaluate.outputs import COLUMNS, write_outputs
from training.evaluate.run import MethodSpec, run_evaluation
from training.report_paper import PAPER_TABLE_I, YCB_COUNTERPARTS, counterparts, paper_mean


@pytest.fixture(scope="module")
def objects(tmp_path_factory):
    folder = tmp_path_factory.mktemp("meshes")
    out = []
    for name, mesh in (("out-box", trimesh.creation.box((0.05, 0.04, 0.07))),
                       ("out-cyl", trimesh.creation.cylinder(radius=0.025, height=0.09, sections=24))):
        mesh.export(folder / f"{name}.stl")
        out.append(import_mesh(folder / f"{name}.stl", name=name))
    return out


@pytest.fixture(scope="module")
def run(objects):
    hand = load_hand("panda")
    preds = {"oracle": OraclePredictor(hand, OracleConfig(count=30)), "heuristic": HeuristicPredictor()}
    return run_evaluation(objects, hand, [], HarnessConfig(2, 8, 0, keep_views=2), predictors=preds)


def test_tables_comparison_grasps_and_report(run, tmp_path):
    paths = write_outputs(run, tmp_path)
    for m in ("oracle", "heuristic"):
        with open(tmp_path / m / "table.csv") as f:
            rows = list(csv.DictReader(f))
        assert tuple(rows[0]) == COLUMNS
        assert [r["object"] for r in rows] == ["out-box", "out-cyl", "mean"]
        assert int(rows[-1]["samples"]) == 4
        md = (tmp_path / m / "table.md").read_text()
        assert "| object | samples | valid_pct | force_closure_pct | avg_force_closure_pct |" in md
        assert "| mean |" in md
    with open(tmp_path / "table.csv") as f:
        combined = list(csv.DictReader(f))
    assert tuple(combined[0]) == ("method",) + COLUMNS
    assert [(r["method"], r["object"]) for r in combined][2::3] == [("oracle", "mean"), ("heuristic", "mean")]
    comparison = (tmp_path / "comparison.md").read_text()
    assert "| oracle |" in comparison and "| heuristic |" in comparison and "seconds" in comparison
    grasps = np.load(paths["grasps"]) if paths["grasps"].suffix == ".npz" else None
    if grasps is not None:
        assert len(grasps["method"]) == 2 * 2 * 2  # methods x objects x views
        assert grasps["T_cam_gcp"].shape == (8, 16)
        assert set(grasps["failure"]) <= {"fc", "collision", "no_contact", "one_side", "not_fc", "error"}
    html = (tmp_path / "report.html").read_text()
    assert html.startswith("<!DOCTYPE html>") and "<svg" in html
    assert html.count("data:image/png;base64,") == 2 * 2  # objects x kept views
    for remote in ('src="http', "src='http", 'href="http', "<link", "<script", "@import", "url(http"):
        assert remote not in html, remote
    assert "Beside the paper" in html and "out-box" in html


def test_mean_baseline_from_a_store(tmp_path):
    from tests.integration.test_train_support import write_tiny_store
    from training.data import StoreDataset, label_statistics

    url = write_tiny_store(str(tmp_path / "store"), samples_per_object=4, shard_size=8, num_objects=3)
    mean = MeanPredictor.from_store(url)
    expected = label_statistics(StoreDataset(url, split="all"), max_samples=10_000)
    np.testing.assert_allclose(mean.predict(np.zeros((200, 200), np.float32)), expected, atol=1e-5)
    assert mean.model_id == "mean" and mean.image_size == 200 and mean.record is None


def test_worker_pool_matches_one_process(objects):
    hand = load_hand("panda")
    specs = [MethodSpec("baseline", "heuristic", label="heuristic")]
    config = HarnessConfig(2, 6, 1)
    one = run_evaluation(objects, hand, specs, config, workers=1)
    two = run_evaluation(objects, hand, specs, config, workers=2)
    assert two.workers == 2
    for a, b in zip(one.objects, two.objects, strict=True):
        for x, y in zip(a.outcomes["heuristic"], b.outcomes["heuristic"], strict=True):
            np.testing.assert_array_equal(x.T_cam_obj, y.T_cam_obj)
            assert (x.valid, x.force_closure, x.robust_fc) == (y.valid, y.force_closure, y.robust_fc)


def test_report_puts_the_paper_rows_beside_ours(run):
    import dataclasses

    from training.report import render_report

    renamed = dataclasses.replace(run, objects=[dataclasses.replace(run.objects[0], name="011_banana")]
                                  + run.objects[1:])
    html = render_report(renamed)
    section = html[html.index("Beside the paper"):html.index("Per object and column")]
    assert "paper: banana" in section and "paper: 19 objects" in section
    assert "<td>oracle</td>" in section and "<td>43.0</td>" in section  # the paper's banana avg FC


def test_paper_table_data():
    assert len(PAPER_TABLE_I) == 19
    assert PAPER_TABLE_I["bleach"] == (96, 84, 0.32, 18)
    assert paper_mean()[1] == pytest.approx(55.2, abs=0.1)  # the paper's mean average force closure
    assert counterparts("ycb-048_hammer") == ("hammer7", "hammer8", "hammer10", "hammer11")
    assert all(p in PAPER_TABLE_I for names in YCB_COUNTERPARTS.values() for p in names)


def test_cli_runs_several_methods_into_a_folder(monkeypatch, capsys, tmp_path):
    import json
    import sys

    from services.cli.main import main

    folder = tmp_path / "objects"
    folder.mkdir()
    trimesh.creation.box((0.05, 0.04, 0.07)).export(folder / "cli_box.stl")
    out = tmp_path / "eval"
    args = ["evaluate", "--objects", str(folder), "--model", "heuristic", "--baseline", "mean",
            "--samples-per-object", "2", "--robust-n", "4", "--report-views", "1", "--out", str(out),
            "--json"]
    monkeypatch.setattr(sys, "argv", ["depthgrasp", *args])
    try:
        main()
    except SystemExit as exc:
        assert not exc.code, capsys.readouterr()
    data = json.loads(capsys.readouterr().out)
    assert [m["method"] for m in data["methods"]] == ["heuristic", "mean"]
    for name in ("heuristic/table.csv", "mean/table.md", "table.csv", "comparison.md", "report.html",
                 "results.json"):
        assert (out / name).is_file(), name
