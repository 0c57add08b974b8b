"""The Table I harness: paired views across methods and runs, the oracle scores high on a box, the failure
breakdown is complete, and the real pipeline with a registered LiteNet yields well-formed rows."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shared.hands import load_hand
from shared.objects.mesh_import import import_mesh
from shared.policies.heuristic import HeuristicPredictor
from training.baselines import MeanPredictor, OracleConfig, OraclePredictor
from training.evaluate import (
    FAILURES,
    HarnessConfig,
    evaluate_object,
    evaluate_objects,
    format_table,
    mean_row,
    summarize,
)
from training.evaluate.run import MethodSpec, parse_methods, run_evaluation


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "box.stl"
    trimesh.creation.box((0.05, 0.04, 0.07)).export(path)
    return import_mesh(path, name="eval-box")


@pytest.fixture(scope="module")
def cylinder(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "cyl.stl"
    trimesh.creation.cylinder(radius=0.025, height=0.09, sections=24).export(path)
    return import_mesh(path, name="eval-cylinder")


@pytest.fixture(scope="module")
def hand():
    return load_hand("panda")


@pytest.fixture(scope="module")
def oracle(hand):
    return OraclePredictor(hand, OracleConfig(count=40))  # plans once for the module (kept in memory)


CONFIG = HarnessConfig(samples_per_object=4, robust_n=10, seed=3)


def test_oracle_scores_high_on_a_box(box, hand, oracle):
    result = evaluate_object(box, hand, {"oracle": oracle}, CONFIG)
    outcomes = result.outcomes["oracle"]
    assert sum(o.valid for o in outcomes) >= 3, outcomes
    assert sum(o.force_closure for o in outcomes) >= 3, outcomes
    assert np.mean([o.robust_fc for o in outcomes]) > 0.3
    assert all(o.quality > 0 for o in outcomes if o.force_closure)
    # the paper's column (over collision-free copies) is never below the strict one
    assert all(o.robust_fc >= o.robust_fc_strict - 1e-12 for o in outcomes)


def test_oracle_returns_the_label_before_avpp(box, hand, oracle):
    result = evaluate_object(box, hand, {"oracle": oracle}, CONFIG)
    for o in result.outcomes["oracle"]:
        np.testing.assert_allclose(o.T_cam_gcp_network, oracle.label(box, o.T_cam_obj), atol=1e-6)


def test_views_are_paired_across_methods_and_runs(box, hand):
    both = {"heuristic": HeuristicPredictor(), "mean": MeanPredictor([0.0, 0.0, 0.42, 0.0, 0.0, 0.0])}
    first = evaluate_object(box, hand, both, CONFIG)
    alone = evaluate_object(box, hand, {"heuristic": HeuristicPredictor()}, CONFIG)
    reordered = evaluate_object(box, hand, dict(reversed(list(both.items()))), CONFIG)
    poses = [o.T_cam_obj for o in first.outcomes["heuristic"]]
    for run in (first.outcomes["mean"], alone.outcomes["heuristic"], reordered.outcomes["mean"]):
        for o, T in zip(run, poses, strict=True):
            np.testing.assert_array_equal(o.T_cam_obj, T)
    # the same method on the same views draws the same displaced copies: identical outcomes
    for a, b in zip(first.outcomes["heuristic"], alone.outcomes["heuristic"], strict=True):
        assert (a.valid, a.force_closure, a.robust_fc, a.robust_fc_strict, a.failure) == (
            b.valid, b.force_closure, b.robust_fc, b.robust_fc_strict, b.failure)
    other_seed = evaluate_object(box, hand, {"heuristic": HeuristicPredictor()},
                                 HarnessConfig(samples_per_object=4, robust_n=10, seed=4))
    assert not np.allclose(other_seed.outcomes["heuristic"][0].T_cam_obj, poses[0])


def test_failure_breakdown_sums_with_fc_to_100(box, cylinder, hand):
    preds = {"heuristic": HeuristicPredictor(), "mean": MeanPredictor([0.0, 0.0, 0.42, 0.0, 0.0, 0.0])}
    run = run_evaluation([box, cylinder], hand, [], HarnessConfig(3, 10, 0), predictors=preds)
    assert run.methods == ["heuristic", "mean"]
    for m in run.methods:
        rows = run.rows[m] + [mean_row(run.rows[m])]
        for r in rows:
            assert r.force_closure_pct + sum(getattr(r, f) for f in FAILURES) == pytest.approx(100.0, abs=0.3)
            assert 0 <= r.force_closure_pct <= r.valid_pct <= 100
            assert r.collision == pytest.approx(100.0 - r.valid_pct, abs=0.2)
        assert run.seconds[m] > 0


def test_parse_methods():
    specs = parse_methods(["default", "m1,m2"], ["heuristic,oracle", "mean", "heuristic"], "store")
    assert [s.label for s in specs] == ["default", "m1", "m2", "heuristic", "oracle", "mean"]
    assert specs[0] == MethodSpec("model", None, label="default")
    assert specs[-1].mean_store == "store"
    assert MeanPredictor.from_model().mean.shape == (6,)  # no store: the default model's recorded mean
    assert [s.label for s in parse_methods(None, None)] == ["default"]
    assert parse_methods(["heuristic"], None)[0].kind == "baseline"
    with pytest.raises(Exception, match="unknown baseline"):
        parse_methods(None, ["best"])


def test_rows_from_a_registered_network(box, hand, tmp_path):
    from tests.integration.test_api_support import register_lite
    from training.predictor import load_predictor
    from training.registry import ModelRegistry

    root = tmp_path / "models"
    model_id = register_lite(root, seed=1, label_mean=(0.0, 0.0, 0.42, 0.0, 0.0, 0.0))
    predictor = load_predictor(model_id, ModelRegistry(str(root)))
    rows = evaluate_objects([box], hand, predictor, samples_per_object=3, robust_n=10, seed=2)
    (row,) = rows
    assert row.samples == 3
    assert 0 <= row.force_closure_pct <= row.valid_pct <= 100
    assert 0 <= row.avg_force_closure_pct <= 100 and 0 <= row.avpp_pct <= 100
    assert row.strict_avg_force_closure_pct <= row.avg_force_closure_pct + 1e-9
    assert "eval-box" in format_table(rows)
    with pytest.raises(Exception, match="samples_per_object"):
        evaluate_objects([box], hand, predictor, samples_per_object=0)


def test_summarize_needs_only_id_and_name(box, hand):
    result = evaluate_object(box, hand, {"heuristic": HeuristicPredictor()}, HarnessConfig(2, 0, 0))
    row = summarize(result, result.outcomes["heuristic"])
    assert (row.object_id, row.name, row.samples) == (box.id, box.name, 2)
    assert row.avg_force_closure_pct == 0.0  # robust_n = 0 skips the copies
