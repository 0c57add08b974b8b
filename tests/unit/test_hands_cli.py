"""`depthgrasp hands list / show` through the real console entry point (in-process)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from PIL import Image

from tests.cli_support import run_cli


def _cli(monkeypatch, capsys, *args) -> tuple[int, str, str]:
    return run_cli(monkeypatch, capsys, "hands", *args, columns=200)


def test_hands_list_json(monkeypatch, capsys):
    code, out, err = _cli(monkeypatch, capsys, "list", "--json")
    assert code == 0, err
    rows = {r["name"]: r for r in json.loads(out)}
    assert {"panda", "three_finger"} <= set(rows)
    assert rows["panda"]["num_fingers"] == 2 and rows["panda"]["num_closing_joints"] == 2
    assert rows["three_finger"]["num_fingers"] == 3 and rows["three_finger"]["num_closing_joints"] == 6
    for row in rows.values():
        assert len(row["gcp"]["position"]) == 3
        assert np.linalg.norm(row["gcp"]["quaternion_xyzw"]) == pytest.approx(1.0)
    assert rows["panda"]["gcp"]["position"] == [0.0, 0.0, 0.1034]
    code, out, _ = _cli(monkeypatch, capsys, "list")
    assert code == 0 and "panda" in out and "three_finger" in out


def test_hands_show_png(monkeypatch, capsys, tmp_path):
    png = tmp_path / "panda.png"
    code, out, err = _cli(monkeypatch, capsys, "show", "panda", "--png", str(png), "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["png"] == str(png) and info["max_aperture"] == pytest.approx(0.08)
    image = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert image.shape[1] > image.shape[0] > 300  # two views side by side
    # GCP axes drawn: pure-ish red, green and blue pixels in both halves
    for half in (image[:, : image.shape[1] // 2], image[:, image.shape[1] // 2 :]):
        r, g, b = half[..., 0], half[..., 1], half[..., 2]
        assert ((r > 200) & (g < 60) & (b < 60)).sum() > 20
        assert ((g > 90) & (r < 60) & (b < 60)).sum() > 20
        assert ((b > 200) & (r < 60) & (g < 60)).sum() > 20
    code, out, err = _cli(monkeypatch, capsys, "show", "three_finger")
    assert code == 0 and "f1_spread" in out


def test_hands_show_errors(monkeypatch, capsys, tmp_path):
    code, _, err = _cli(monkeypatch, capsys, "show", "no_such_hand")
    assert code == 2
    assert "unknown hand 'no_such_hand'" in err and "panda" in err and "three_finger" in err
    assert "Traceback" not in err
    code, _, err = _cli(monkeypatch, capsys, "show", "panda", "--png", str(tmp_path / "missing" / "x.png"))
    assert code == 2 and "does not exist" in " ".join(err.split())


def test_hands_show_png_write_failure(monkeypatch, capsys, tmp_path):
    """An existing folder that refuses the file: the OS error is reported, exit 2, no traceback."""
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        target = locked / "x.png"
        if os.access(locked, os.W_OK):  # running as root: permissions are not enforced, use /proc
            if not os.path.isdir("/proc/self"):
                pytest.skip("no folder that refuses writes here")
            target = "/proc/depthgrasp-hand.png"
        code, _, err = _cli(monkeypatch, capsys, "show", "panda", "--png", str(target))
        assert code == 2 and "cannot write" in err and "Traceback" not in err
    finally:
        locked.chmod(0o700)


def test_hands_show_png_into_unwritable_target(monkeypatch, capsys, tmp_path):
    """A target that is a folder, or has the wrong suffix, or sits below a file: clear errors, exit 2."""
    (tmp_path / "afile").write_text("x")
    for target, fragment in (
        (tmp_path, "is a folder"),
        (tmp_path / "picture.jpg", "must end in .png"),
        (tmp_path / "afile" / "x.png", "does not exist"),
    ):
        code, _, err = _cli(monkeypatch, capsys, "show", "panda", "--png", str(target))
        assert code == 2, target
        assert fragment in " ".join(err.split()) and "Traceback" not in err
