"""The demo says plainly how the network it trained compares with the mean-grasp baseline."""

from __future__ import annotations

from types import SimpleNamespace

from services.cli.demo import _verdict
from training.evaluate import HarnessConfig
from training.evaluate.core import ObjectRow, mean_row
from training.evaluate.run import EvaluationRun, parse_methods


def _row(fc: float) -> ObjectRow:
    return ObjectRow(object_id="o", name="o", samples=4, valid_pct=100.0, force_closure_pct=fc,
                     avg_force_closure_pct=fc, strict_avg_force_closure_pct=fc, quality=0.01, avpp_pct=0.0,
                     collision=0.0, no_contact=0.0, one_side=0.0, not_fc=100.0 - fc)


def _run(served: float, trained: float, mean: float):
    specs = parse_methods(["default", "lite-x"], ["mean"], mean_store="store")
    labels = [s.label for s in specs]
    rows = {labels[0]: [_row(served)] * 2, labels[1]: [_row(trained), _row(trained + 10)],
            labels[2]: [_row(mean)] * 2}
    run = EvaluationRun(HarnessConfig(4, 0), "panda", labels, {labels[0]: "ranked", labels[1]: "lite-x",
                        labels[2]: "mean"}, rows, [], {m: 0.0 for m in labels}, 0.0, 0.0)
    return run, specs


def test_verdict_names_the_comparison_in_words():
    result = SimpleNamespace(model_id="lite-x", metrics={"val_pos_mm": 30.0, "val_rot_deg": 20.0,
                                                          "baseline_pos_mm": 40.0, "baseline_rot_deg": 25.0})
    run, specs = _run(60.0, 20.0, 10.0)
    text = _verdict(run, specs, result, mean_row)
    assert "25 %" in text and "10 %" in text and "better than the mean grasp (+15 points)" in text
    assert "served policy (ranked) reaches 60 %" in text
    assert "misses the label grasp by 30 mm / 20 deg, the mean grasp by 40 mm / 25 deg" in text
    run, specs = _run(60.0, 0.0, 20.0)
    assert "worse than the mean grasp (-15 points)" in _verdict(run, specs, result, mean_row)
    run, specs = _run(60.0, 0.0, 5.0)
    assert "level with the mean grasp" in _verdict(run, specs, result, mean_row)
