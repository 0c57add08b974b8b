"""Model registry, predictor loading and ONNX export (no sample store needed)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from shared.errors import InvalidInput, NotFound, StoreError
from training import predictor as predictor_mod
from training.nets import build_net, count_parameters
from training.predictor import export_onnx, load_predictor
from training.registry import CHECKPOINT, MODEL, ModelRecord, ModelRegistry, new_model_id


@pytest.fixture(autouse=True)
def no_bundled_model(tmp_path, monkeypatch):
    """Hide training/pretrained/ so these tests see only their own registry."""
    monkeypatch.setattr(predictor_mod, "PRETRAINED_DIR", tmp_path / "no-pretrained")


def register(
    registry: ModelRegistry,
    arch="lite",
    status="complete",
    created="2026-01-01T00:00:00+00:00",
    seed=0,
    rotation="rpy",
    **kw,
):
    torch.manual_seed(seed)
    net = build_net(arch, rotation=rotation, **kw)
    rec = ModelRecord(
        id=new_model_id(arch),
        arch=arch,
        net_kwargs=kw,
        num_parameters=count_parameters(net),
        status=status,
        created=created,
        metrics={"val_pos_mm": 12.5},
        rotation=rotation,
    )
    registry.save_record(rec)
    registry.save_model(rec, net.state_dict())
    return rec, net


def test_records_round_trip_and_list_in_creation_order(tmp_path):
    reg = ModelRegistry(tmp_path / "models")
    late, _ = register(reg, created="2026-02-01T00:00:00+00:00", width=8)
    early, _ = register(reg, created="2026-01-01T00:00:00+00:00", width=8)
    running, _ = register(reg, status="running", created="2026-03-01T00:00:00+00:00", width=8)
    assert [r.id for r in reg.list()] == [early.id, late.id, running.id]
    assert [r.id for r in reg.list("complete")] == [early.id, late.id]
    assert reg.newest().id == late.id
    got = reg.get(early.id)
    assert got.metrics == {"val_pos_mm": 12.5} and got.net_kwargs == {"width": 8} and got.updated
    # a second registry object on the same folder sees the same models
    assert [r.id for r in ModelRegistry(tmp_path / "models").list()] == [early.id, late.id, running.id]


def test_load_returns_the_same_weights(tmp_path):
    reg = ModelRegistry(tmp_path)
    rec, net = register(reg, width=8)
    loaded, record = reg.load(rec.id)
    assert record.id == rec.id and not loaded.training
    for (k, a), (_, b) in zip(net.state_dict().items(), loaded.state_dict().items(), strict=True):
        assert torch.equal(a, b), k


def test_writes_are_atomic_and_leave_no_temporaries(tmp_path):
    reg = ModelRegistry(tmp_path)
    rec, _ = register(reg, width=8)
    reg.write_bytes(rec.id, "notes.txt", b"one")
    reg.write_bytes(rec.id, "notes.txt", b"two")
    assert reg.read_bytes(rec.id, "notes.txt") == b"two"
    assert sorted(p.name for p in (tmp_path / rec.id).iterdir()) == ["model.pt", "notes.txt", "record.json"]


def test_missing_and_corrupt_models(tmp_path):
    reg = ModelRegistry(tmp_path)
    with pytest.raises(NotFound, match="no model 'nope'"):
        reg.get("nope")
    with pytest.raises(NotFound):
        reg.load("nope")
    with pytest.raises(InvalidInput):
        reg.get("../etc")
    rec, _ = register(reg, width=8)
    (tmp_path / rec.id / "record.json").write_text("{not json")
    with pytest.raises(StoreError, match="corrupt"):
        reg.get(rec.id)
    assert reg.list() == []  # a corrupt record is skipped, not a crash
    rec2 = ModelRecord(id="no-weights", arch="lite")
    reg.save_record(rec2)
    with pytest.raises(NotFound, match="no weights"):
        reg.load("no-weights")


def test_weights_that_do_not_fit_are_a_clear_error(tmp_path):
    reg = ModelRegistry(tmp_path)
    rec, net = register(reg, width=8)
    reg.save_record(rec.model_copy(update={"net_kwargs": {"width": 16}}))
    with pytest.raises(StoreError, match="do not fit"):
        reg.load(rec.id)


def test_load_predictor_newest_and_not_found(tmp_path):
    reg = ModelRegistry(tmp_path)
    with pytest.raises(NotFound, match="no trained model"):
        load_predictor(None, reg)
    register(reg, created="2026-01-01T00:00:00+00:00", width=8)
    newer, _ = register(reg, created="2026-02-01T00:00:00+00:00", width=8, seed=1)
    register(reg, status="running", created="2026-03-01T00:00:00+00:00", width=8)
    p = load_predictor(None, reg)
    assert p.record.id == newer.id
    depth = np.zeros((200, 200), np.float32)
    depth[80:120, 80:120] = 0.42
    g = p.predict(depth)
    assert g.shape == (6,) and np.isfinite(g).all()
    batch = p.predict_batch(np.stack([depth, depth]))
    np.testing.assert_allclose(batch[0], g, atol=1e-6)
    with pytest.raises(InvalidInput, match="200 x 200"):
        p.predict(np.zeros((100, 120), np.float32))
    bad = depth.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InvalidInput, match="NaN"):
        p.predict(bad)


def test_bundled_pretrained_model_is_preferred(tmp_path, monkeypatch):
    reg = ModelRegistry(tmp_path / "reg")
    register(reg, width=8)
    folder = tmp_path / "pretrained"
    folder.mkdir()
    torch.manual_seed(3)
    net = build_net("lite", width=8)
    rec = ModelRecord(id="bundled-lite", arch="lite", net_kwargs={"width": 8}, status="complete")
    torch.save(
        {"arch": "lite", "net_kwargs": {"width": 8}, "rotation": "rpy", "state_dict": net.state_dict()},
        folder / MODEL,
    )
    (folder / "record.json").write_text(json.dumps(rec.model_dump(mode="json")))
    monkeypatch.setattr(predictor_mod, "PRETRAINED_DIR", folder)
    assert load_predictor(None, reg).record.id == "bundled-lite"
    assert load_predictor("pretrained", reg).record.id == "bundled-lite"


@pytest.mark.parametrize("kw", [{"width": 8}, {"width": 8, "rotation": "6d"}])
def test_onnx_export_matches_pytorch(tmp_path, kw):
    import onnxruntime as ort

    reg = ModelRegistry(tmp_path / "reg")
    rec, net = register(reg, **kw)
    path = export_onnx(rec.id, tmp_path / "out" / "m.onnx", reg)
    rng = np.random.default_rng(0)
    depth = np.zeros((3, 1, 200, 200), np.float32)
    depth[:, :, 60:140, 70:150] = 0.42 + rng.normal(0, 0.02, (3, 1, 80, 80)).astype(np.float32)
    got = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"depth": depth})[0]
    loaded, _ = reg.load(rec.id)
    with torch.no_grad():
        want = loaded(torch.from_numpy(depth)).numpy()
    assert got.shape == want.shape == (3, net.output_dim)
    np.testing.assert_allclose(got, want, atol=1e-4)
    with pytest.raises(InvalidInput, match=".onnx"):
        export_onnx(rec.id, tmp_path / "m.txt", reg)


@pytest.mark.slow
def test_paper_net_onnx_export_matches_pytorch(tmp_path):
    """The paper's LRN and 'SAME' pooling (-inf padding) survive the export."""
    import onnxruntime as ort

    reg = ModelRegistry(tmp_path / "reg")
    rec, _ = register(reg, arch="paper")
    path = export_onnx(rec.id, tmp_path / "paper.onnx", reg)
    depth = np.full((2, 1, 200, 200), 0.0, np.float32)
    depth[:, :, 50:150, 50:150] = 0.42
    depth[1, :, 90:110, 60:100] = 0.40
    got = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"]).run(None, {"depth": depth})[0]
    loaded, _ = reg.load(rec.id)
    with torch.no_grad():
        want = loaded(torch.from_numpy(depth)).numpy()
    np.testing.assert_allclose(got, want, atol=1e-4)


def test_bundle_model_becomes_the_default(tmp_path, monkeypatch):
    from training.predictor import bundle_model

    reg = ModelRegistry(tmp_path / "reg")
    old, _ = register(reg, created="2026-01-01T00:00:00+00:00", width=8)
    register(reg, created="2026-02-01T00:00:00+00:00", width=8)
    folder = tmp_path / "bundle"
    monkeypatch.setattr(predictor_mod, "PRETRAINED_DIR", folder)
    assert bundle_model(old.id, reg) == folder
    assert load_predictor(None, reg).record.id == old.id
    running = ModelRecord(id="unfinished", arch="lite")
    reg.save_record(running)
    with pytest.raises(InvalidInput, match="not finished"):
        bundle_model("unfinished", reg)


def test_checkpoint_only_model_loads(tmp_path):
    reg = ModelRegistry(tmp_path)
    torch.manual_seed(0)
    net = build_net("lite", width=8)
    rec = ModelRecord(id="in-progress", arch="lite", net_kwargs={"width": 8})
    reg.save_record(rec)
    reg.save_torch(rec.id, CHECKPOINT, {"model": net.state_dict(), "epoch": 1})
    loaded, record = reg.load(rec.id)
    assert record.status == "running"
    assert torch.equal(loaded.state_dict()["head.0.weight"], net.state_dict()["head.0.weight"])
