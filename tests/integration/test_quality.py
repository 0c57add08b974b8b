"""The grasp-quality network: labelled candidates from a generated object, training, the ranked policy as
a predictor of the inference pipeline, and the rule that evaluation objects never train."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.hands import load_hand
from shared.objects.mesh_import import import_mesh
from shared.policies.candidates import CandidateGrid
from training.quality.data import QualityDataConfig, check_training_objects, object_views, write_part
from training.quality.train import (
    QualityTrainConfig,
    load_quality,
    load_quality_data,
    ranking_metrics,
    train_quality,
)


@pytest.fixture(scope="module")
def quality_data(tmp_path_factory):
    """Two tiny parts (a box and a cylinder, 3 views x 24 grid candidates each)."""
    from shared.rendering.base import get_renderer

    root = tmp_path_factory.mktemp("quality")
    meshes = {"q-box": trimesh.creation.box((0.05, 0.03, 0.07)),
              "q-cyl": trimesh.creation.cylinder(radius=0.025, height=0.08, sections=24)}
    config = QualityDataConfig(objects=tuple(meshes), views_per_object=3, candidates_per_view=24,
                               p_network_seed=0.0, grid=CandidateGrid(psi_steps=8, depths_m=(0.0, 0.01)))
    hand, renderer = load_hand("panda"), get_renderer("pybullet", CameraIntrinsics())
    for i, (name, mesh) in enumerate(meshes.items()):
        mesh.export(root / f"{name}.stl")
        obj = import_mesh(root / f"{name}.stl", name=name)
        rows = {k: [] for k in ("depth", "view_object", "T_cam_obj", "cand_view", "cand_pose", "avpp_pose",
                                "valid", "fc")}
        object_views(obj, i, hand, renderer, None, config, rows)
        write_part(rows, config, root / "data" / f"part-{i:04d}",
                   {"part": i, "objects": [name], "views": len(rows["depth"])})
    return root / "data"


def test_parts_hold_consistent_labels(quality_data):
    data = load_quality_data([quality_data])
    assert data.depth.shape == (6, 200, 200) and data.pose.shape == (6 * 24, 4, 4)
    assert data.fc.any() and not data.fc.all()
    assert set(np.unique(data.view)) == set(range(6))
    # AVPP only moves a candidate back along its own approach axis
    delta = data.avpp_pose[:, :3, 3] - data.pose[:, :3, 3]
    along = np.einsum("ni,ni->n", delta, data.pose[:, :3, 2])
    assert np.all(along <= 1e-6)
    np.testing.assert_allclose(np.linalg.norm(delta, axis=1), -along, atol=1e-5)


def test_training_writes_a_loadable_scorer_and_a_ranked_predictor(quality_data, tmp_path):
    config = QualityTrainConfig(data=(str(quality_data),), epochs=1, batch_size=32, threads=1,
                                val_every_nth_object=2)
    record = train_quality(config, tmp_path / "q", progress=lambda _s: None)
    assert record["hand"] == "panda" and record["objects"] == ["q-box", "q-cyl"]
    assert 0.0 <= record["metrics"]["top1_fc"] <= record["metrics"]["any_fc"] <= 1.0
    net, saved = load_quality(tmp_path / "q")
    assert saved == json.loads((tmp_path / "q" / "quality.json").read_text())

    from shared.inference.pipeline import GraspOptions, grasp_from_depth
    from training.quality.policy import load_ranked_predictor

    policy = load_ranked_predictor(tmp_path / "q", None)
    data = load_quality_data([quality_data])
    depth = data.depth[0]
    camera = CameraIntrinsics()
    result = grasp_from_depth(depth, GraspOptions(fx=camera.fx, fy=camera.fy, cx=camera.cx, cy=camera.cy),
                              policy, load_hand("panda"))
    assert result.model == "ranked" and result.hand == "panda"
    assert np.isfinite(result.T_cam_gcp).all() and result.avpp.collision_free


def test_ranking_metrics_on_known_scores():
    from training.quality.train import QualityData

    fc = np.array([True, False, False, False, True, False])
    data = QualityData(np.zeros((2, 2, 2), np.float32), np.zeros(2, int), np.array([0, 0, 0, 1, 1, 1]),
                       np.zeros((6, 4, 4)), np.zeros((6, 4, 4)), fc, "panda")
    perfect = ranking_metrics(np.array([3.0, 1, 0, 0, 2, 1]), data)
    assert perfect["auc"] == 1.0 and perfect["top1_fc"] == 1.0 and perfect["any_fc"] == 1.0
    wrong = ranking_metrics(np.array([0.0, 1, 2, 0, 0, 1]), data)
    assert wrong["top1_fc"] == 0.0 and wrong["random_fc"] == pytest.approx(1 / 3)


def test_evaluation_objects_never_make_quality_data(tmp_path, ycb_dir):
    from shared.objects.catalogue import Catalogue

    catalogue = Catalogue()
    ycb = catalogue.add(next(iter(sorted(ycb_dir.glob("*.obj")))), name="ycb-probe", split="test")
    with pytest.raises(InvalidInput, match="training objects only"):
        check_training_objects(("rnd-100", ycb.id))
    check_training_objects(("rnd-100", "rnd-101"))


def test_bundled_quality_network_trained_on_built_in_objects_only(ycb_dir):
    from shared.objects.builtin import builtin_entries
    from training.predictor import PRETRAINED_DIR

    path = PRETRAINED_DIR / "quality.json"
    if not path.is_file():
        pytest.skip("no bundled quality network in training/pretrained/")
    objects = set(json.loads(path.read_text())["objects"])
    train_ids = {e.id for e in builtin_entries() if e.split == "train"}
    assert objects and objects <= train_ids
    ycb_names = {p.stem for p in ycb_dir.glob("*.obj")}
    assert not objects & ycb_names



def test_demo_evaluates_objects_the_bundled_networks_never_saw():
    from services.cli.demo import EVAL_OBJECTS, QUERY_OBJECT
    from training.predictor import PRETRAINED_DIR

    path = PRETRAINED_DIR / "quality.json"
    if not path.is_file():
        pytest.skip("no bundled quality network in training/pretrained/")
    trained = set(json.loads(path.read_text())["objects"])
    shown = set(EVAL_OBJECTS.split(",")) | {QUERY_OBJECT}
    assert not shown & trained
    regression_objects = {f"rnd-{i:03d}" for i in range(81)}  # lite-panda-bundle-v2's training objects
    assert not shown & regression_objects


def test_quality_outputs_never_overwrite_foreign_files(tmp_path, quality_data):
    from training.quality.data import _check_output
    from training.quality.train import QualityNet, save_quality

    config = QualityDataConfig(objects=("rnd-100",))
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "thesis.txt").write_text("mine")
    with pytest.raises(InvalidInput, match="no quality dataset"):
        _check_output(thesis, config)
    with pytest.raises(InvalidInput, match="not a part"):
        write_part({}, config, thesis, {})
    assert (thesis / "thesis.txt").read_text() == "mine"
    ours = tmp_path / "ours"
    ours.mkdir()
    (ours / "config.json").write_text(json.dumps({"format": "depthgrasp-quality-data-1", **config.to_dict()}))
    _check_output(ours, config)  # the same dataset: resumed
    with pytest.raises(InvalidInput, match="another config"):
        _check_output(ours, QualityDataConfig(objects=("rnd-101",)))
    (thesis / "quality.pt").write_text("my own weights")
    with pytest.raises(InvalidInput, match="not overwritten"):
        save_quality(QualityNet(), {"kind": "grasp-quality"}, thesis)
    assert (thesis / "quality.pt").read_text() == "my own weights"
    save_quality(QualityNet(), {"kind": "grasp-quality"}, tmp_path / "model")
    save_quality(QualityNet(), {"kind": "grasp-quality"}, tmp_path / "model")  # ours: replaced
