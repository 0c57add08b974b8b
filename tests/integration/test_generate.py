"""Generation end to end with the real planner and renderer, on generated meshes, local and S3 stores.

Must-show points: 2-shard dataset bit-identical with 1 and 2 workers; kill mid-shard then resume ->
``store verify`` passes with exactly the requested count; depth back-projects onto the posed mesh (< 2 mm) and
every label grasp lies at the posed object.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import trimesh

from shared.errors import StoreError
from shared.generation.local import generate_local
from shared.generation.shard import generate_shard
from shared.generation.spec import DatasetSpec
from shared.geometry.pose import invert, transform_points
from shared.samples.selection import penalties
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.reader import SampleStore
from shared.store.verify import verify_store

GRASPS = 16


@pytest.fixture(scope="module")
def planned_home(tmp_path_factory):
    """A home with two generated meshes in the catalogue and their grasps planned (cached) once."""
    home = tmp_path_factory.mktemp("gen_home")
    meshes = tmp_path_factory.mktemp("gen_meshes")
    old = os.environ.get("DEPTHGRASP_HOME")
    os.environ["DEPTHGRASP_HOME"] = str(home)
    try:
        from shared.objects.catalogue import Catalogue

        cat = Catalogue()
        box = trimesh.creation.box(extents=(0.05, 0.035, 0.09))
        box.export(meshes / "genbox.stl")
        cyl = trimesh.creation.cylinder(radius=0.022, height=0.1, sections=32)
        cyl.apply_translation((0.01, 0.0, 0.02))  # the object frame need not be centred
        cyl.export(meshes / "gencyl.stl")
        cat.add(meshes / "genbox.stl", name="genbox", split="gen")
        cat.add(meshes / "gencyl.stl", name="gencyl", split="gen")
        # plan once (the cache makes every later create_store cheap)
        from shared.generation.coordinator import create_store

        create_store(_spec(), str(tmp_path_factory.mktemp("warm") / "warm.zarr"))
    finally:
        if old is None:
            os.environ.pop("DEPTHGRASP_HOME", None)
        else:
            os.environ["DEPTHGRASP_HOME"] = old
    return home


@pytest.fixture
def home(planned_home, monkeypatch):
    monkeypatch.setenv("DEPTHGRASP_HOME", str(planned_home))
    return planned_home


def _spec(**kw) -> DatasetSpec:
    base = dict(objects="genbox,gencyl", samples_per_object=8, shard_size=8, grasps_per_object=GRASPS,
                seed=11)
    base.update(kw)
    return DatasetSpec(**base)


def _all_arrays(url: str) -> dict:
    store = SampleStore(url)
    return {name: np.asarray(store.array(name)[...]) for name in store.array_names}


def test_two_shards_bit_identical_with_1_and_2_workers_and_any_order(home, store_url_factory):
    spec = _spec()
    a, b, c = store_url_factory("w1"), store_url_factory("w2"), store_url_factory("rev")
    s1 = generate_local(spec, a, workers=1, progress=False)
    s2 = generate_local(spec, b, workers=2, progress=False)
    assert s1["num_shards"] == s2["num_shards"] == 2 and s1["generated"] == 16
    from shared.generation.coordinator import create_store

    create_store(spec, c)
    assert [generate_shard(c, i).skipped for i in (1, 0, 1)] == [False, False, True]
    A, B, C = _all_arrays(a), _all_arrays(b), _all_arrays(c)
    assert set(A) >= set(schema.REQUIRED_ARRAYS)
    for name in A:
        assert A[name].tobytes() == B[name].tobytes(), name
        assert A[name].tobytes() == C[name].tobytes(), name
    assert verify_store(a, expect_samples=16).ok and verify_store(b, expect_samples=16).ok
    # a different seed gives different data
    d = store_url_factory("seed")
    generate_local(_spec(seed=12), d, workers=1, progress=False)
    assert _all_arrays(d)[schema.DEPTH].tobytes() != A[schema.DEPTH].tobytes()
    # resuming a complete store is a no-op, a different spec on the same URL is refused
    assert generate_local(spec, a, workers=1, progress=False)["generated"] == 0
    with pytest.raises(StoreError, match="another spec"):
        generate_local(_spec(samples_per_object=9), a, workers=1, progress=False)


def test_depth_back_projects_onto_posed_mesh_and_labels_lie_at_the_object(home, tmp_path):
    url = str(tmp_path / "geom.zarr")
    generate_local(_spec(samples_per_object=6, shard_size=4, k_best=3), url, workers=1, progress=False)
    store = SampleStore(url)
    from shared.objects.catalogue import Catalogue

    models = {o["index"]: Catalogue().load(o["id"]) for o in store.objects}
    data = store.read(np.arange(store.num_samples))
    cam = store.camera
    phi = np.asarray(store.attrs["phi"])
    for k in range(store.num_samples):
        oi = int(data["object_index"][k])
        assert oi == k // 6
        mesh = models[oi].mesh
        T_cam_obj = data["object_pose"][k].astype(float)
        pts = cam.backproject(data["depth"][k])
        assert len(pts) >= 150
        _, dist, _ = trimesh.proximity.closest_point(mesh, transform_points(invert(T_cam_obj), pts))
        assert dist.max() < 0.002, (k, dist.max())
        # the label is one of the object's planned grasps moved with the object ...
        planned = store.planned_grasps(oi)
        in_obj = invert(T_cam_obj) @ data["grasp_pose"][k].astype(float)
        err = np.abs(planned - in_obj).reshape(len(planned), -1).max(axis=1)
        j = int(np.argmin(err))
        assert err[j] < 1e-4
        # ... the best one by the penalty, whose value is stored
        pen = penalties(np.einsum("ij,njk->nik", T_cam_obj, planned), phi)
        assert pen[j] == pytest.approx(pen.min(), abs=1e-4)
        assert data["penalty"][k] == pytest.approx(pen.min(), abs=1e-4)
        kp = data["kbest_penalty"][k]
        assert np.all(np.diff(kp[np.isfinite(kp)]) >= -1e-6) and kp[0] == pytest.approx(data["penalty"][k])
        # ... and its GCP is at the posed object: between the jaws, near the surface
        gcp_obj = in_obj[:3, 3]
        _, d_gcp, _ = trimesh.proximity.closest_point(mesh, gcp_obj[None])
        inside = mesh.contains(gcp_obj[None])[0]
        assert inside or d_gcp[0] < 0.02, (k, d_gcp[0])
        np.testing.assert_allclose(data["grasp"][k][:3], data["grasp_pose"][k][:3, 3], atol=1e-6)


def _cli(*args, env=None):
    return [sys.executable, "-c", "from services.cli.main import main; main()", *args]


@pytest.mark.slow
def test_kill_mid_shard_then_resume_gives_a_verified_store(home, store_url_factory):
    url = store_url_factory("killed")
    n_per_object, shard = 48, 24  # 4 shards of 24 samples
    args = ["generate", "--objects", "genbox,gencyl", "--samples-per-object", str(n_per_object), "--out", url,
            "--shard-size", str(shard), "--grasps-per-object", str(GRASPS), "--seed", "11", "--no-progress"]
    env = dict(os.environ)
    proc = subprocess.Popen(_cli(*args), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    location = StoreLocation.parse(url)
    fs = location.filesystem()
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if fs.exists(location.join(schema.marker_key(0))):
                break
            time.sleep(0.02)
            fs.invalidate_cache()
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGKILL)  # in the middle of shard 1
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    fs.invalidate_cache()
    done = SampleStore(url).completed_shards()
    assert 0 in done and len(done) < 4, done
    bad = verify_store(url)
    assert not bad.ok and any("incomplete" in p for p in bad.problems)
    ok = subprocess.run(_cli(*args, "--json"), env=env, capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    summary = json.loads(ok.stdout)
    assert summary["generated"] == 2 * n_per_object - shard * len(done)
    res = subprocess.run(_cli("store", "verify", url, "--expect", str(2 * n_per_object), "--json"),
                         env=env, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    assert json.loads(res.stdout)["verified_samples"] == 2 * n_per_object
    # the resumed store equals one generated without interruption
    ref = store_url_factory("reference")
    generate_local(_spec(samples_per_object=n_per_object, shard_size=shard), ref, workers=1, progress=False)
    A, B = _all_arrays(url), _all_arrays(ref)
    for name in A:
        assert A[name].tobytes() == B[name].tobytes(), name


def test_cli_generate_info_preview_and_errors(home, tmp_path):
    from typer.testing import CliRunner

    from services.cli.main import build_app

    runner = CliRunner()
    app = build_app()
    url = str(tmp_path / "cli.zarr")
    r = runner.invoke(app, ["generate", "--objects", "genbox,gencyl", "--samples-per-object", "5",
                            "--out", url, "--shard-size", "4", "--grasps-per-object", str(GRASPS),
                            "--seed", "11", "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["num_samples"] == 10
    r = runner.invoke(app, ["store", "info", url, "--json"])
    info = json.loads(r.stdout)
    assert info["num_samples"] == 10 and info["num_shards"] == 3 and info["finalized"]
    assert [o["name"] for o in info["objects"]] == ["genbox", "gencyl"]
    png = tmp_path / "preview.png"
    r = runner.invoke(app, ["store", "preview", url, "--png", str(png), "--count", "6"])
    assert r.exit_code == 0, r.output
    from PIL import Image

    with Image.open(png) as im:
        assert im.size[0] > 300 and im.size[1] > 200
    r = runner.invoke(app, ["store", "verify", url, "--expect", "10"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["store", "verify", str(tmp_path / "nothing")])
    assert r.exit_code == 1


def test_cli_bad_input_exits_2(home, tmp_path, monkeypatch, capsys):
    from services.cli.main import main

    base = ["depthgrasp", "generate", "--samples-per-object", "2", "--out", str(tmp_path / "x.zarr")]
    for extra, message in ((["--objects", "no-such-object-xyz"], "no object"),
                           (["--objects", "genbox", "--out", "gs://bucket/x"], "scheme"),
                           (["--objects", "genbox", "--renderer", "povray"], "renderer"),
                           (["--objects", "genbox", "--shard-size", "0"], "shard-size")):
        monkeypatch.setattr(sys, "argv", base + extra)
        with pytest.raises(SystemExit) as exc:
            main()
        err = capsys.readouterr().err
        assert exc.value.code == 2, (extra, err)
        assert message in err.lower(), err


def test_dataset_spec_validation_and_seeds():
    from shared.errors import InvalidInput
    from shared.generation.spec import shard_seed_sequence

    spec = _spec()
    assert DatasetSpec.from_json_dict(spec.to_json_dict()) == spec
    np.testing.assert_array_equal(spec.phi_matrix()[:3, 3], [0, 0, 0.42])
    bad_phi = np.eye(4)
    bad_phi[0, 0] = 2.0
    for kw in ({"phi": bad_phi.tolist()}, {"phi": [[1, 0], [0, 1]]}, {"samples_per_object": 0},
               {"shard_size": 0}, {"renderer": "povray"}, {"theta": -1.0}):
        with pytest.raises((InvalidInput, ValueError)):
            _spec(**kw)
    a = np.random.default_rng(shard_seed_sequence(1, 0)).random(4)
    b = np.random.default_rng(shard_seed_sequence(1, 1)).random(4)
    c = np.random.default_rng(shard_seed_sequence(2, 0)).random(4)
    assert not np.array_equal(a, b) and not np.array_equal(a, c)
    np.testing.assert_array_equal(a, np.random.default_rng(shard_seed_sequence(1, 0)).random(4))
