"""Issue 12, data safety of ``depthgrasp generate``: foreign --out refused (exit 2, nothing deleted), a rerun
regenerates a corrupted shard, SIGTERM / SIGHUP / SIGKILL of ``--workers 2`` leave no process behind."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from shared.generation.local import generate_local
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.verify import verify_store
from tests.integration.test_generate import _all_arrays, _cli, _spec, home, planned_home  # noqa: F401
from tests.process_support import session_processes

GEN = ["generate", "--objects", "genbox,gencyl", "--samples-per-object", "8", "--shard-size", "8",
       "--grasps-per-object", "16", "--seed", "11", "--no-progress"]


pytestmark = pytest.mark.usefixtures("home")


def _run(*args, env=None):
    return subprocess.run(_cli(*args), env=env or dict(os.environ), capture_output=True, text=True,
                          timeout=120)


def test_generate_never_deletes_a_users_files(tmp_path):
    thesis = tmp_path / "e"
    thesis.mkdir()
    (thesis / "thesis.txt").write_text("x")
    foreign = tmp_path / "z"
    foreign.mkdir()
    (foreign / "zarr.json").write_text(json.dumps({"zarr_format": 3, "node_type": "group", "attributes": {}}))
    (foreign / "notes.txt").write_text("mine")
    fake_home = tmp_path / "home"
    (fake_home / "docs").mkdir(parents=True)
    (fake_home / "docs" / "cv.txt").write_text("x")
    cases = [(["--out", str(thesis), "--overwrite"], None), (["--out", str(foreign)], None),
             (["--out", "~", "--overwrite"], {**os.environ, "HOME": str(fake_home)})]
    for args, env in cases:
        res = _run(*GEN, *args, env=env)
        assert res.returncode == 2, res.stdout + res.stderr
        assert "not a depthgrasp sample store" in " ".join(res.stderr.split())
    assert (thesis / "thesis.txt").read_text() == "x" and sorted(os.listdir(thesis)) == ["thesis.txt"]
    assert sorted(os.listdir(foreign)) == ["notes.txt", "zarr.json"]
    assert (fake_home / "docs" / "cv.txt").is_file() and sorted(os.listdir(fake_home)) == ["docs"]


def test_rerun_regenerates_a_corrupted_shard(store_url_factory):
    url = store_url_factory("corrupted")
    first = generate_local(_spec(), url, progress=False)
    assert first["finalized"] and first["repaired_shards"] == []
    before = _all_arrays(url)
    loc = StoreLocation.parse(url)
    fs = loc.filesystem()
    chunk = loc.join("depth/c/1/0/0")
    data = bytearray(fs.cat_file(chunk))
    data[len(data) // 2] ^= 0xFF
    fs.pipe_file(chunk, bytes(data))
    assert not verify_store(url).ok
    again = generate_local(_spec(), url, progress=False)
    assert again["repaired_shards"] == [1] and again["generated"] == 8 and again["finalized"]
    assert verify_store(url, expect_samples=16).ok
    after = _all_arrays(url)
    assert all(after[k].tobytes() == before[k].tobytes() for k in before)  # generation is deterministic


def _session(sid: int) -> list[int]:
    """Pids of live (not zombie) processes in session ``sid``."""
    return [pid for pid, _ in session_processes(sid)]


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc to list processes")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGKILL])
def test_a_stopped_or_killed_generate_leaves_no_process_behind(tmp_path, sig):
    out = tmp_path / "big.zarr"
    args = [*GEN[:4], "400", *GEN[5:], "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(_cli(*args), env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None and \
                not (out / schema.marker_key(0)).exists():
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        assert len(_session(proc.pid)) >= 4  # generate, resource tracker, forkserver, 2 workers
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == (-sig if sig == signal.SIGKILL else 128 + sig), err
        if sig != signal.SIGKILL:
            assert f"interrupted by {signal.Signals(sig).name}" in err.decode()
        deadline = time.monotonic() + 10
        while _session(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _session(proc.pid) == []
    finally:
        for pid in _session(proc.pid):
            os.kill(pid, signal.SIGKILL)


def test_store_verify_repair_regenerates_damaged_and_missing_shards(tmp_path):
    url = str(tmp_path / "repair.zarr")
    generate_local(_spec(), url, progress=False)
    before = _all_arrays(url)
    os.remove(tmp_path / "repair.zarr" / "penalty" / "c" / "0")  # shard 0 now reads zeros: digest fails
    os.remove(tmp_path / "repair.zarr" / schema.marker_key(1))  # shard 1 incomplete
    assert _run("store", "verify", url).returncode == 1
    res = _run("store", "verify", url, "--repair", "--expect", "16")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "repaired: 1 damaged shard(s) [0], 16 samples regenerated" in " ".join(res.stderr.split())
    after = _all_arrays(url)
    assert all(after[k].tobytes() == before[k].tobytes() for k in before)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc to list processes")
def test_a_stopped_evaluate_leaves_no_worker_behind(tmp_path):
    import trimesh

    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box((0.05, 0.04, 0.06)).export(meshes / "ebox.stl")
    trimesh.creation.cylinder(radius=0.02, height=0.08, sections=16).export(meshes / "ecyl.stl")
    args = ["evaluate", "--objects", str(meshes), "--model", "heuristic", "--samples-per-object", "400",
            "--robust-n", "0", "--workers", "2", "--no-progress", "--out", str(tmp_path / "out")]
    proc = subprocess.Popen(_cli(*args), env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None and len(_session(proc.pid)) < 3:
            time.sleep(0.1)
        assert proc.poll() is None, proc.communicate()
        time.sleep(1.0)  # the workers are past their start-up
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=60)
        deadline = time.monotonic() + 10
        while _session(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _session(proc.pid) == []  # before: both spawned workers ran on for the rest of the evaluation
    finally:
        for pid in _session(proc.pid):
            os.kill(pid, signal.SIGKILL)
