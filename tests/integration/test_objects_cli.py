"""`depthgrasp objects ...` end to end through the console entry point (subprocess)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import trimesh
from typer.testing import CliRunner

from services.cli.main import build_app


def _cli(home, *args):
    env = {**os.environ, "DEPTHGRASP_HOME": str(home), "COLUMNS": "200"}
    return subprocess.run(
        [sys.executable, "-m", "services.cli.main", "objects", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


def _in_process(*args):
    """Run in this interpreter (DEPTHGRASP_HOME is the test's isolated home); for successful calls."""
    result = CliRunner().invoke(build_app(), ["objects", *args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.stdout


def test_list_json_has_the_training_objects(isolated_home):
    result = _cli(isolated_home, "list", "--json")
    assert result.returncode == 0, result.stderr
    entries = json.loads(result.stdout)
    assert len(entries) >= 1000
    assert {"id", "name", "source", "split", "path", "scale"} <= set(entries[0])
    result = _cli(isolated_home, "list", "--set", "rnd-00*,duck", "--json")
    assert [e["id"] for e in json.loads(result.stdout)] == [f"rnd-00{i}" for i in range(10)] + ["pb-duck"]
    human = _in_process("list", "--set", "pb-*")
    assert "pb-duck" in human and "17 objects" in human


def test_add_show_and_bad_files(isolated_home, tmp_path):
    good = tmp_path / "widget.stl"
    trimesh.creation.cylinder(radius=0.03, height=0.1, sections=32).export(good)
    result = _cli(isolated_home, "add", str(good), "--split", "mine", "--json")
    assert result.returncode == 0, result.stderr
    added = json.loads(result.stdout)
    assert added["id"] == "usr-widget" and added["watertight"] is True and added["split"] == "mine"
    assert added["faces"] == 128 and added["extents"][2] == pytest.approx(0.1)
    catalogue_file = isolated_home / "catalogue" / "objects.json"
    before = catalogue_file.read_bytes()

    (tmp_path / "empty.obj").write_bytes(b"")
    (tmp_path / "notes.obj").write_text("just some text\n")
    trimesh.creation.box(extents=(80.0, 50.0, 30.0)).export(tmp_path / "mm.obj")
    expected = {"empty.obj": "empty", "notes.obj": "no triangles", "mm.obj": "--scale 0.001"}
    for name, fragment in expected.items():
        bad = _cli(isolated_home, "add", str(tmp_path / name))
        assert bad.returncode == 2, (name, bad.stdout, bad.stderr)
        assert "error:" in bad.stderr and fragment in " ".join(bad.stderr.split()), bad.stderr
        assert "Traceback" not in bad.stderr
    assert catalogue_file.read_bytes() == before

    data = json.loads(_in_process("show", "widget", "--json"))
    assert data["mass"]["volume"] == pytest.approx(added["mass"]["volume"])
    assert data["report"]["cache"] == "hit"
    human = _in_process("show", "pb-duck")
    assert "watertight" in human and "max radius" in human
    missing = _cli(isolated_home, "show", "widgit")
    assert missing.returncode == 2 and "widget" in missing.stderr
    listed = json.loads(_in_process("list", "--set", "mine", "--json"))
    assert [e["id"] for e in listed] == ["usr-widget"]
