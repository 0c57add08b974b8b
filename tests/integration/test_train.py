"""Training end to end on tiny real stores: data split and Z-compensation, overfitting, resume after a kill,
the CLI and the Celery task's function, and S3 stores/registries."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from shared.errors import InvalidInput, NotFound, StoreError
from shared.progress import events_to
from shared.store import schema
from shared.store.reader import SampleStore
from tests.integration.test_train_support import write_tiny_store
from training.config import TrainConfig
from training.data import StoreDataset, make_loader, split_objects
from training.registry import CHECKPOINT, ModelRegistry
from training.train import evaluate, train

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def tiny_store(tmp_path_factory) -> str:
    """6 objects x 16 samples, shards of 16, interleaved objects."""
    return write_tiny_store(str(tmp_path_factory.mktemp("stores") / "tiny.zarr"), 16, 16, rotate="tabletop")


@pytest.fixture(scope="module")
def box_store(tmp_path_factory) -> str:
    """64 samples of the four asymmetric boxes (labels are a function of the image)."""
    return write_tiny_store(
        str(tmp_path_factory.mktemp("stores") / "boxes.zarr"),
        16,
        16,
        num_objects=4,
        rotate="tabletop",
        seed=1,
    )


def small_config(url, tmp_path, **kw) -> TrainConfig:
    base = dict(
        data=[url],
        arch="lite",
        net_kwargs={"width": 8},
        epochs=2,
        batch_size=16,
        threads=1,
        out=str(tmp_path / "models"),
        val_fraction=0.34,
    )
    base.update(kw)
    return TrainConfig.build(**base)


def test_split_is_by_object_and_deterministic(tiny_store):
    train_ds = StoreDataset([tiny_store], "train", val_fraction=0.34, split_seed=3)
    val_ds = StoreDataset([tiny_store], "val", val_fraction=0.34, split_seed=3)
    assert set(train_ds.object_split.train).isdisjoint(val_ds.object_split.val)
    assert len(val_ds.object_split.val) == 2 and len(train_ds.object_split.train) == 4
    assert len(train_ds) == 64 and len(val_ds) == 32
    store = SampleStore(tiny_store)
    ids = [o["id"] for o in store.objects]
    obj_index = np.asarray(store.array(schema.OBJECT_INDEX)[...])
    for plan in val_ds.plans:
        start, _ = store.shard_bounds(plan.shard)
        assert {ids[i] for i in obj_index[start + plan.keep]} <= set(val_ds.object_split.val)
    assert split_objects(ids, 0.34, 3) == val_ds.object_split
    assert split_objects(ids, 0.0, 3).val == ()
    assert len(split_objects(["a", "b"], 0.01, 0).val) == 1  # a positive fraction holds out at least one


def test_samples_are_z_compensated_like_inference(tiny_store):
    ds = StoreDataset([tiny_store], "all", shuffle=False)
    store = SampleStore(tiny_store)
    raw = store.read_shard(0)
    for i, (depth, grasp) in enumerate(ds):
        if i >= 16:
            break
        d = depth.numpy()[0]
        assert d.dtype == np.float32 and d.shape == (200, 200)
        assert d[d > 0].mean() == pytest.approx(0.42, abs=1e-5)
        assert ((d > 0) == (raw[schema.DEPTH][i] > 0)).all()
        shift = raw[schema.DEPTH][i][raw[schema.DEPTH][i] > 0].mean() - 0.42
        g = grasp.numpy()
        assert g[2] == pytest.approx(raw[schema.GRASP][i][2] - shift, abs=1e-5)
        np.testing.assert_allclose(g[[0, 1, 3, 4, 5]], raw[schema.GRASP][i][[0, 1, 3, 4, 5]])


def _keys(ds_iter):
    return [(round(float(g[0]), 6), round(float(g[1]), 6), round(float(g[5]), 6)) for _, g in ds_iter]


def test_shuffle_is_seeded_per_epoch_and_workers_read_disjoint_shards(tiny_store):
    ds = StoreDataset([tiny_store], "train", val_fraction=0.34, seed=5, shuffle_shards=2)
    ds.set_epoch(0)
    a = _keys(ds)
    b = _keys(ds)
    ds.set_epoch(1)
    c = _keys(ds)
    assert a == b and a != c and sorted(a) == sorted(c) and len(set(a)) == 64
    # two forkserver workers, stores opened lazily in each: same samples, none twice
    loader = make_loader(ds, batch_size=8, workers=2)
    got = [k for depth, grasp in loader for k in _keys(zip(depth, grasp, strict=True))]
    assert sorted(got) == sorted(c)


def test_noise_augmentation_changes_train_samples_only(tiny_store):
    from training.config import AugmentConfig

    noisy = StoreDataset([tiny_store], "all", shuffle=False, noise=AugmentConfig(probability=1.0))
    clean = StoreDataset([tiny_store], "all", shuffle=False)
    (d_noisy, g_noisy), (d_clean, g_clean) = next(iter(noisy)), next(iter(clean))
    assert not torch.equal(d_noisy, d_clean)
    assert g_noisy[2] != g_clean[2]  # the label's z follows the noisy image's Z-compensation shift
    assert float(d_noisy[d_noisy > 0].mean()) == pytest.approx(0.42, abs=1e-5)  # Z-comp after the noise
    assert StoreDataset([tiny_store], "val", noise=AugmentConfig()).noise is None


def test_train_registers_a_model_with_metrics(tiny_store, tmp_path):
    events = []
    result = train(small_config(tiny_store, tmp_path), progress=events_to(events.append))
    kinds = [e["event"] for e in events]
    assert kinds[0] == "start" and kinds[-1] == "done" and kinds.count("epoch") == 2
    rec = ModelRegistry(tmp_path / "models").get(result.model_id)
    assert rec.status == "complete" and rec.epochs_done == 2 and rec.arch == "lite"
    for key in ("val_pos_mm", "val_rot_deg", "val_loss", "baseline_pos_mm", "train_samples_per_s"):
        assert np.isfinite(rec.metrics[key]), key
    assert rec.datasets[0]["url"] == tiny_store and rec.config["net_kwargs"] == {"width": 8}
    assert rec.split["val_samples"] == 32 and rec.code_version.startswith("0.1.0")
    log = (tmp_path / "models" / result.model_id / "log.csv").read_text().splitlines()
    assert len(log) == 3 and "val_pos_mm" in log[0]
    assert not list((tmp_path / "models" / result.model_id).glob(".*tmp"))
    ckpt = ModelRegistry(tmp_path / "models").load_torch(result.model_id, CHECKPOINT)
    assert ckpt["epoch"] == 2 and ckpt["config"]["arch"] == "lite"
    assert ckpt["datasets"][0]["url"] == tiny_store and ckpt["code_version"] == rec.code_version


@pytest.mark.slow
def test_lite_overfits_64_samples(box_store, tmp_path):
    """Must-show: the lite network drives the loss down by at least 10x on 64 samples."""
    cfg = small_config(
        box_store,
        tmp_path,
        net_kwargs={"width": 8},
        epochs=20,
        batch_size=8,
        val_fraction=0.0,
        lr=1e-3,
        threads=1,
    )
    t0 = time.perf_counter()
    result = train(cfg)
    elapsed = time.perf_counter() - t0
    net, rec = ModelRegistry(cfg.out).load(result.model_id)
    ds = StoreDataset([box_store], "all", shuffle=False)
    final = evaluate(net, make_loader(ds, 64), cfg, "cpu", torch.tensor(rec.label_mean))
    # the loss at the start: the initial network predicts the mean label (output bias initialisation)
    first = result.history[0]["train_loss"]
    mean = torch.tensor(rec.label_mean)
    labels = torch.stack([g for _, g in ds])
    from training.loss import paper_loss

    initial = float(paper_loss(mean.expand_as(labels), labels))
    print(
        f"overfit: initial {initial:.2f}, first epoch {first:.2f}, final eval {final['val_loss']:.3f}, "
        f"{elapsed:.1f} s"
    )
    assert final["val_loss"] <= initial / 10
    assert result.history[-1]["train_loss"] <= first / 10


def _wait_for_checkpoint(path: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if path.exists():
            return
        if proc.poll() is not None:
            raise AssertionError(f"training exited early: {proc.stdout.read()}")
        time.sleep(0.02)
    raise AssertionError("no checkpoint appeared")


@pytest.mark.slow
def test_resume_after_kill_continues_from_the_last_checkpoint(tiny_store, tmp_path):
    """Must-show: kill a training process, resume, and end exactly where an uninterrupted run ends."""
    epochs = 8
    kw = dict(epochs=epochs, model_id="killed", lr_schedule="cosine")
    cfg = small_config(tiny_store, tmp_path, **kw)
    cfg_file = tmp_path / "cfg.json"
    cfg_file.write_text(cfg.model_dump_json())
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, "-m", "training.train", str(cfg_file)],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    ckpt_path = tmp_path / "models" / "killed" / CHECKPOINT
    try:
        _wait_for_checkpoint(ckpt_path, proc)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    reg = ModelRegistry(cfg.out)
    killed_at = reg.load_torch("killed", CHECKPOINT)
    done = int(killed_at["epoch"])
    assert 1 <= done < epochs, "the run finished before it could be killed"
    assert reg.get("killed").status == "running"

    events = []
    resumed = train(cfg.model_copy(update={"resume": True}), progress=events_to(events.append))
    assert events[0]["start_epoch"] == done
    assert [int(e["epoch"]) for e in events if e["event"] == "epoch"] == list(range(done + 1, epochs + 1))
    assert [int(h["epoch"]) for h in resumed.history] == list(range(1, epochs + 1))

    reference = train(cfg.model_copy(update={"model_id": "uninterrupted"}))
    a, _ = reg.load("killed")
    b, _ = reg.load("uninterrupted")
    for (k, va), (_, vb) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        torch.testing.assert_close(va, vb, rtol=0, atol=1e-6, msg=k)
    # the optimizer state carried across the kill: Adam's step count covers every epoch
    opt = reg.load_torch("killed", CHECKPOINT)["optimizer"]
    steps = int(reg.load_torch("killed", CHECKPOINT)["global_step"])
    assert int(next(iter(opt["state"].values()))["step"]) == steps
    assert reference.history[-1]["train_loss"] == pytest.approx(resumed.history[-1]["train_loss"], rel=1e-5)
    assert len((tmp_path / "models" / "killed" / "log.csv").read_text().splitlines()) == epochs + 1


def test_resume_errors(tiny_store, tmp_path):
    with pytest.raises(NotFound, match="nothing to resume"):
        train(small_config(tiny_store, tmp_path, resume=True))
    with pytest.raises(NotFound, match="no checkpoint"):
        train(small_config(tiny_store, tmp_path, resume=True, model_id="nope"))
    train(small_config(tiny_store, tmp_path, epochs=1, model_id="m1"))
    with pytest.raises(InvalidInput, match="already exists"):
        train(small_config(tiny_store, tmp_path, epochs=1, model_id="m1"))
    with pytest.raises(InvalidInput, match="arch"):
        train(small_config(tiny_store, tmp_path, epochs=2, model_id="m1", resume=True, arch="paper"))
    # more epochs on a finished run: continues from its last checkpoint
    more = train(small_config(tiny_store, tmp_path, epochs=2, model_id="m1", resume=True))
    assert [int(h["epoch"]) for h in more.history] == [1, 2]


def test_bad_data_is_a_clear_error(tmp_path):
    with pytest.raises(NotFound, match="no sample store"):
        train(small_config(str(tmp_path / "missing.zarr"), tmp_path))
    with pytest.raises(InvalidInput, match="epochs"):
        TrainConfig.build(data=["x"], epochs=0)
    with pytest.raises(InvalidInput, match="data"):
        TrainConfig.build(data=[])


def test_incomplete_store_is_rejected_or_read_as_far_as_complete(tmp_path):
    from shared.store.location import StoreLocation
    from shared.store.writer import create_store_arrays

    loc = StoreLocation.parse(str(tmp_path / "empty.zarr"))
    create_store_arrays(loc, {"num_samples": 4, "shard_size": 2, "objects": [], "camera": {}}, 200, 200)
    with pytest.raises(StoreError, match="no complete shard"):
        StoreDataset([loc.url])


def _cli(argv, capsys):
    from services.cli.main import main

    old = sys.argv
    sys.argv = ["depthgrasp", *argv]
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = exc.code or 0
    finally:
        sys.argv = old
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_train_models_list_show_export(tiny_store, tmp_path, capsys):
    root = str(tmp_path / "reg")
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"net_kwargs": {"width": 8}, "threads": 1, "val_fraction": 0.34}))
    code, out, err = _cli(
        [
            "train",
            "--data",
            tiny_store,
            "--arch",
            "lite",
            "--epochs",
            "1",
            "--batch-size",
            "16",
            "--out",
            root,
            "--seed",
            "1",
            "--config",
            str(cfg),
            "--json",
        ],
        capsys,
    )
    assert code == 0, err
    model_id = json.loads(out)["model_id"]
    code, out, _ = _cli(["models", "list", "--root", root, "--json"], capsys)
    assert code == 0 and [r["id"] for r in json.loads(out)] == [model_id]
    code, out, _ = _cli(["models", "show", model_id, "--root", root], capsys)
    assert code == 0 and json.loads(out)["config"]["seed"] == 1
    code, _, err = _cli(
        ["models", "export", model_id, "--onnx", str(tmp_path / "m.onnx"), "--root", root], capsys
    )
    assert code == 0 and (tmp_path / "m.onnx").stat().st_size > 0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--data", "{missing}", "--epochs", "1"], "no sample store"),
        (["train", "--data", "{store}", "--arch", "resnet"], "arch"),
        (["train", "--data", "{store}", "--epochs", "0"], "epochs"),
        (["train", "--epochs", "1"], "--data"),
        (["models", "show", "nope"], "no model"),
        (["models", "export", "nope", "--onnx", "x.onnx"], "no model"),
    ],
)
def test_cli_bad_input_exits_2(argv, message, tiny_store, tmp_path, capsys):
    argv = [a.format(missing=str(tmp_path / "missing.zarr"), store=tiny_store) for a in argv]
    code, out, err = _cli(argv, capsys)
    assert code == 2
    assert message in (out + err)


def test_celery_task_function_runs_and_resumes_a_redelivery(tiny_store, tmp_path):
    from training.jobs import run_training_job

    cfg = small_config(tiny_store, tmp_path, epochs=1).model_dump(mode="json")
    cfg.pop("model_id")
    events = []
    first = run_training_job(cfg, events_to(events.append), job_id="abc123")
    assert first["model_id"] == "lite-task-abc123" and events[-1]["event"] == "done"
    # the same task delivered again (acks_late after a worker loss) resumes instead of failing
    cfg["epochs"] = 2
    again = run_training_job(cfg, None, job_id="abc123")
    assert again["model_id"] == "lite-task-abc123"
    assert ModelRegistry(cfg["out"]).get("lite-task-abc123").epochs_done == 2


@pytest.mark.s3
def test_train_from_s3_store_into_s3_registry(s3_store_env, tmp_path):
    bucket = s3_store_env["bucket"]
    url = write_tiny_store(f"s3://{bucket}/train-test/{os.getpid()}/tiny.zarr", 8, 8, num_objects=3)
    cfg = small_config(
        url,
        tmp_path,
        epochs=1,
        out=f"s3://{bucket}/train-test/{os.getpid()}/models",
        workers=1,
        val_fraction=0.34,
    )
    result = train(cfg)
    reg = ModelRegistry(cfg.out)
    assert [r.id for r in reg.list()] == [result.model_id]
    net, rec = reg.load(result.model_id)
    assert rec.status == "complete" and rec.datasets[0]["url"] == url


def test_centroid_targets_round_trip_through_the_predictor(tiny_store, tmp_path):
    from shared.inference.anchor import position_offset
    from training.nets import output_to_grasp
    from training.predictor import load_predictor

    plain = StoreDataset([tiny_store], "all", shuffle=False)
    centred = StoreDataset([tiny_store], "all", shuffle=False, position="centroid")
    for i, ((d0, g0), (d1, g1)) in enumerate(zip(plain, centred, strict=False)):
        if i >= 8:
            break
        assert torch.equal(d0, d1)
        offset = position_offset(d1.numpy()[0], centred.camera, "centroid")
        assert abs(offset[:2]).max() > 0 and offset[2] == 0
        np.testing.assert_allclose(g1.numpy()[:3] + offset, g0.numpy()[:3], atol=1e-6)
        np.testing.assert_array_equal(g1.numpy()[3:], g0.numpy()[3:])
    with pytest.raises(InvalidInput, match="jaw_symmetric needs rotation"):
        small_config(tiny_store, tmp_path, jaw_symmetric=True)
    result = train(small_config(tiny_store, tmp_path, epochs=1, rotation="6d", position="centroid",
                                jaw_symmetric=True))
    rec = ModelRegistry(tmp_path / "models").get(result.model_id)
    assert rec.config["position"] == "centroid" and rec.config["jaw_symmetric"] is True
    predictor = load_predictor(result.model_id, ModelRegistry(tmp_path / "models"))
    depth = d1.numpy()[0]
    with torch.no_grad():
        raw = output_to_grasp(predictor.net(torch.from_numpy(depth[None, None])), "6d").numpy()[0]
    got = predictor.predict(depth)
    offset = position_offset(depth, predictor.camera, "centroid")
    np.testing.assert_allclose(got[:3] - raw[:3], offset, atol=1e-6)
    np.testing.assert_allclose(got[3:], raw[3:], atol=1e-6)
