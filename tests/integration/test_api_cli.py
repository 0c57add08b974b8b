"""`depthgrasp predict` and `depthgrasp serve` from the command line (subprocess: real exit codes)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from shared.inference.depth_io import encode_png16
from tests.integration.test_api_support import KINECT, REPO, register_lite, render_depth


def _cli(args, home, timeout=120):
    """The real console entry point in a subprocess."""
    env = dict(os.environ, DEPTHGRASP_HOME=str(home))
    return subprocess.run([sys.executable, "-m", "services.cli.main", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


class _Result:
    def __init__(self, code, out, err):
        self.returncode, self.stdout, self.stderr = code, out, err


@pytest.fixture
def cli(home, monkeypatch, capsys):
    """``services.cli.main.main`` in-process (fast): returns code, stdout, stderr like a subprocess."""
    from services.cli.main import main

    monkeypatch.setenv("DEPTHGRASP_HOME", str(home))

    def run(args):
        monkeypatch.setattr(sys, "argv", ["depthgrasp", *args])
        capsys.readouterr()
        try:
            main()
            code = 0
        except SystemExit as exc:
            code = exc.code
        out = capsys.readouterr()
        return _Result(code, out.out, " ".join(out.err.split()))  # rich wraps long lines

    return run


@pytest.fixture(scope="module")
def home(tmp_path_factory):
    home = tmp_path_factory.mktemp("cli_home")
    register_lite(home / "models")
    (home / "kinect.png").write_bytes(encode_png16(render_depth(KINECT)))
    return home


def test_predict_json_and_png(home):
    out = home / "grasp.png"
    intr = ["--fx", "525", "--fy", "525", "--cx", "319.5", "--cy", "239.5"]
    r = _cli(["predict", str(home / "kinect.png"), *intr, "--png", str(out), "--json"], home)
    assert r.returncode == 0, r.stderr
    body = json.loads(r.stdout)
    assert body["camera"]["width"] == 640 and len(body["pose"]["matrix"]) == 4
    assert body["avpp"]["collision_free"] and body["model"]  # the registered model, or a bundled one
    assert out.read_bytes().startswith(b"\x89PNG")


def test_predict_human_output_with_K(home, cli):
    r = cli(["predict", str(home / "kinect.png"), "--K", "525,0,319.5,0,525,239.5,0,0,1"])
    assert r.returncode == 0, r.stderr
    assert "position (m)" in r.stdout and "AVPP exact" in r.stdout


INTR = ["--fx", "525", "--fy", "525", "--cx", "319.5", "--cy", "239.5"]


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--fx", "-525", "--fy", "525", "--cx", "319.5", "--cy", "239.5"], "positive"),
        (["--fx", "525", "--fy", "525", "--cx", "319.5"], "missing cy"),
        ([*INTR, "--depth-scale", "0"], "depth_scale"),
        ([*INTR, "--hand", "octopus"], "unknown hand"),
        ([*INTR, "--avpp", "magic"], "exact or iterative"),
    ],
)
def test_predict_bad_input_exits_2(home, cli, args, needle):
    r = cli(["predict", str(home / "kinect.png"), *args])
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert needle in r.stderr


def test_predict_missing_file_and_bad_image(home, cli):
    r = cli(["predict", str(home / "nope.png"), "--K", "1,0,0,0,1,0,0,0,1"])
    assert r.returncode == 2 and "does not exist" in r.stderr, (r.stdout, r.stderr)
    (home / "rgb.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)
    r = cli(["predict", str(home / "rgb.png"), "--K", "1,0,0,0,1,0,0,0,1"])
    assert r.returncode == 2 and "PNG" in r.stderr


def test_serve_help(cli):
    r = cli(["serve", "--help"])
    assert r.returncode == 0 and "--port" in r.stdout and "--host" in r.stdout
