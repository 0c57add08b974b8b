"""`depthgrasp plan` end to end on a generated mesh file: JSON output, PNG, cache, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from tests.cli_support import run_cli


@pytest.fixture()
def can_file(tmp_path):
    path = tmp_path / "can.stl"
    trimesh.creation.cylinder(0.03, 0.1, sections=32).export(path)
    return path


@pytest.mark.slow  # the 300-point object wrench space hull (~5 s) and the PNG
def test_plan_writes_json_and_png(monkeypatch, capsys, tmp_path, can_file):
    out, png = tmp_path / "grasps.json", tmp_path / "grasps.png"
    plan = ("plan", str(can_file), "--planner", "antipodal", "--count", "6", "--seed", "1")
    code, _, err = run_cli(monkeypatch, capsys, *plan, "--out", str(out), "--png", str(png))
    assert code == 0, err
    data = json.loads(out.read_text())
    assert data["hand"] == "panda" and data["object"]
    assert len(data["grasps"]) == 6
    for g in data["grasps"]:
        T = np.array(g["pose"])
        assert T.shape == (4, 4) and np.allclose(T[3], [0, 0, 0, 1])
        assert g["force_closure"] is True and g["quality"] > 0
        assert g["contacts"] and {"point", "normal", "link"} <= set(g["contacts"][0])
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # second run reads the cache: same grasps
    out2 = tmp_path / "again.json"
    code, _, _ = run_cli(monkeypatch, capsys, *plan, "--out", str(out2))
    assert code == 0
    assert json.loads(out2.read_text())["grasps"] == data["grasps"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--count", "0"], "count"),
        (["--hand", "no_such_hand"], "unknown hand"),
        (["--planner", "nope"], "unknown planner"),
    ],
)
def test_plan_bad_input_exits_2(monkeypatch, capsys, can_file, args, message):
    code, out, err = run_cli(monkeypatch, capsys, "plan", str(can_file), *args)
    assert code == 2
    assert message in (out + err)


def test_plan_missing_object_exits_2(monkeypatch, capsys, tmp_path):
    code, out, err = run_cli(monkeypatch, capsys, "plan", "no-such-object-anywhere")
    assert code == 2
    assert "error" in (out + err)
