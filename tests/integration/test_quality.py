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
from shared.progress import events_to
from training.quality.data import (
    _FIELDS,
    QualityDataConfig,
    check_training_objects,
    object_views,
    write_part,
)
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
    from shared.rendering import get_renderer

    root = tmp_path_factory.mktemp("quality")
    meshes = {"q-box": trimesh.creation.box((0.05, 0.03, 0.07)),
              "q-cyl": trimesh.creation.cylinder(radius=0.025, height=0.08, sections=24)}
    config = QualityDataConfig(objects=tuple(meshes), views_per_object=3, candidates_per_view=24,
                               p_network_seed=0.0, grid=CandidateGrid(psi_steps=8, depths_m=(0.0, 0.01)),
                               robust_n=6)
    hand, renderer = load_hand("panda"), get_renderer("pybullet", CameraIntrinsics())
    for i, (name, mesh) in enumerate(meshes.items()):
        mesh.export(root / f"{name}.stl")
        obj = import_mesh(root / f"{name}.stl", name=name)
        rows = {k: [] for k in _FIELDS}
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
    # robustness labels exist exactly for the force-closure candidates, as shares
    assert np.array_equal(np.isfinite(data.robust), data.fc)
    assert np.all((data.robust[data.fc] >= 0) & (data.robust[data.fc] <= 1))
    target = data.target(0.5)
    assert np.all(target[~data.fc] == 0) and np.all((target[data.fc] >= 0.5) & (target[data.fc] <= 1))


def test_robust_labels_match_the_judge_on_the_same_copies(quality_data):
    """A robustness label is robust_force_closure's rate for the candidate's pose after AVPP."""
    from training.quality.data import robust_labels

    labels = {"force_closure": np.array([False, True]), "avpp_pose": np.stack([np.eye(4), np.eye(4)])}

    class Prepared:  # network frame = camera frame, no Z shift
        shift = 0.0

        class resampled:
            @staticmethod
            def to_camera(P):
                return P

    mesh = trimesh.creation.box((0.04, 0.06, 0.08))
    obj = _obj_from(mesh, quality_data.parent)
    T_cam_obj = np.eye(4)
    out = robust_labels(obj, load_hand("panda"), T_cam_obj, Prepared, labels, 12, np.random.default_rng(3))
    from shared.grasping.robustness import robust_force_closure

    ref = robust_force_closure(obj, load_hand("panda"), np.eye(4), n=12, rng=np.random.default_rng(3),
                               quality=False).fraction_fc_of_valid
    assert ref > 0  # the pose holds on some copies, so an equal label is not a trivial zero
    assert np.isnan(out[0]) and out[1] == pytest.approx(ref)
    none = robust_labels(obj, load_hand("panda"), T_cam_obj, Prepared, labels, 0, np.random.default_rng(3))
    assert np.isnan(none).all()


def _obj_from(mesh, folder):
    path = folder / "robust-box.stl"
    mesh.export(path)
    return import_mesh(path, name="robust-box")


def test_training_writes_a_loadable_scorer_and_a_ranked_predictor(quality_data, tmp_path):
    config = QualityTrainConfig(data=(str(quality_data),), epochs=1, batch_size=32, threads=1,
                                val_every_nth_object=2)
    events: list[dict] = []
    record = train_quality(config, tmp_path / "q", progress=events_to(events.append))
    assert record["hand"] == "panda" and record["objects"] == ["q-box", "q-cyl"]
    # shared.progress: one report per epoch (epochs done of all, no stage), the epoch's metrics as info
    assert events == [{"event": None, "done": 1, "total": 1, **record["history"][0]}]
    assert 0.0 <= record["metrics"]["top1_fc"] <= record["metrics"]["any_fc"] <= 1.0
    # fine-tuning from those weights towards robust targets
    tuned = train_quality(QualityTrainConfig(data=(str(quality_data),), epochs=1, batch_size=32, threads=1,
                                             val_every_nth_object=2, robust_weight=0.5,
                                             init=str(tmp_path / "q" / "quality.pt")),
                          tmp_path / "q2")
    assert tuned["config"]["init"] == "q/quality.pt" and tuned["config"]["robust_weight"] == 0.5
    assert tuned["init_record"]["objects"] == record["objects"] == tuned["objects"]
    assert 0.0 <= tuned["metrics"]["top1_robust"] <= tuned["metrics"]["top1_fc"]
    with pytest.raises(InvalidInput, match="width"):
        train_quality(QualityTrainConfig(data=(str(quality_data),), epochs=1, width=8,
                                         init=str(tmp_path / "q" / "quality.pt")), tmp_path / "q3")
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


def test_listwise_loss_with_binary_targets_is_the_softmax_mass_on_positives():
    import torch

    from training.quality.train import _loss

    logits = torch.tensor([0.3, -1.0, 2.0, 0.5, 0.1])
    view = np.array([0, 0, 0, 1, 1])
    fc = np.array([1.0, 0.0, 1.0, 0.0, 0.0], dtype=np.float32)
    bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, torch.from_numpy(fc))
    mass = torch.softmax(logits[:3], 0)[[0, 2]].sum()
    assert float(_loss(logits, fc, view, 0.5)) == pytest.approx(float(bce - 0.5 * torch.log(mass)), rel=1e-6)
    soft = np.array([0.5, 0.0, 1.0, 0.0, 0.0], dtype=np.float32)  # weights 0.5 and 1 of the best
    bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, torch.from_numpy(soft))
    p = torch.softmax(logits[:3], 0)
    assert float(_loss(logits, soft, view, 1.0)) == pytest.approx(
        float(bce - torch.log(0.5 * p[0] + p[2])), rel=1e-6)


def test_evaluation_objects_never_make_quality_data(tmp_path, ycb_dir):
    from shared.objects.catalogue import Catalogue

    catalogue = Catalogue()
    ycb = catalogue.add(next(iter(sorted(ycb_dir.glob("*.obj")))), name="ycb-probe", split="test")
    with pytest.raises(InvalidInput, match="training objects only"):
        check_training_objects(("rnd-100", ycb.id))
    check_training_objects(("rnd-100", "rnd-101"))


#: the objects that chose the policy (bench/results/quality-validation/), never training objects: generated
#: sets by prefix, and the built-in rnd-000 .. rnd-099
HELD_OUT_PREFIXES = ("pval", "pval2", "pval3", "parts", "parts2", "parts3", "plates", "arcs", "slabs")


def _assert_built_in_or_generated(objects: set[str], ycb_dir) -> None:
    """Every one of ``objects`` is a built-in training object or a `quality primitives` object (generated
    shapes of any kind, named ``usr-PREFIX-KIND-NNNN``), none is in a held-out validation set and none is
    named as a YCB evaluation object."""
    import re

    from shared.objects.builtin import builtin_entries
    from training.quality.primitives import ALL_KINDS

    train_ids = {e.id for e in builtin_entries() if e.split == "train"}
    generated = re.compile(rf"usr-([a-z0-9]+)-({'|'.join(ALL_KINDS)})-\d{{4}}")
    assert objects and all(o in train_ids or generated.fullmatch(o) for o in objects)
    prefixes = {m.group(1) for o in objects if (m := generated.fullmatch(o))}
    assert not prefixes & set(HELD_OUT_PREFIXES)
    assert not [o for o in objects if re.fullmatch(r"rnd-0\d\d", o)]
    ycb_names = {p.stem for p in ycb_dir.glob("*.obj")}
    assert not {o.removeprefix("usr-") for o in objects} & ycb_names


def test_bundled_quality_network_trained_on_built_in_objects_only(ycb_dir):
    from training.predictor import PRETRAINED_DIR

    path = PRETRAINED_DIR / "quality.json"
    if not path.is_file():
        pytest.skip("no bundled quality network in training/pretrained/")
    record = json.loads(path.read_text())
    objects = set(record["objects"])
    _assert_built_in_or_generated(objects, ycb_dir)
    assert set(record.get("init_record", {}).get("objects", [])) <= objects  # fine-tuned: its lineage too


def test_bundled_regression_network_trained_on_built_in_or_generated_objects_only(ycb_dir):
    from training.predictor import PRETRAINED_DIR

    path = PRETRAINED_DIR / "record.json"
    if not path.is_file():
        pytest.skip("no bundled regression network in training/pretrained/")
    split = json.loads(path.read_text())["split"]
    _assert_built_in_or_generated(set(split["train_objects"]) | set(split["val_objects"]), ycb_dir)


def test_demo_evaluates_objects_the_bundled_networks_never_saw():
    from services.cli.demo import EVAL_OBJECTS, QUERY_OBJECT
    from training.predictor import PRETRAINED_DIR

    path = PRETRAINED_DIR / "quality.json"
    if not path.is_file():
        pytest.skip("no bundled quality network in training/pretrained/")
    trained = set(json.loads(path.read_text())["objects"])
    shown = set(EVAL_OBJECTS.split(",")) | {QUERY_OBJECT}
    assert not shown & trained
    split = json.loads((PRETRAINED_DIR / "record.json").read_text())["split"]
    assert not shown & (set(split["train_objects"]) | set(split["val_objects"]))  # the regression's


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


def test_source_parts_label_the_policys_fallback_grasps_after_the_sampled_candidates(tmp_path, monkeypatch):
    """With ``source_parts`` a view also labels every face grasp and the best part grasps of its depth,
    after its sampled candidates, so that the quality network sees the sources the policy may return."""
    from shared.rendering import get_renderer
    from training.quality import data as D

    mesh = trimesh.creation.box((0.05, 0.03, 0.07))
    mesh.export(tmp_path / "q-src.stl")
    obj = import_mesh(tmp_path / "q-src.stl", name="q-src")
    base = QualityDataConfig(objects=("q-src",), views_per_object=1, candidates_per_view=8,
                             p_network_seed=0.0, seed=5)
    with_sources = QualityDataConfig(**{**base.__dict__, "source_parts": 3})
    made: list[np.ndarray] = []
    original = D.source_grasps
    monkeypatch.setattr(D, "source_grasps", lambda *a: made.append(original(*a)) or made[-1])
    hand, renderer = load_hand("panda"), get_renderer("pybullet", CameraIntrinsics())
    rows = [{k: [] for k in _FIELDS} for _ in range(2)]
    object_views(obj, 0, hand, renderer, None, base, rows[0])
    assert not made  # off by default
    object_views(obj, 0, hand, renderer, None, with_sources, rows[1])
    (extra,) = made
    assert len(extra) >= 1 and extra.shape[1:] == (4, 4)
    poses = np.asarray(rows[1]["cand_pose"])
    assert len(poses) == 8 + len(extra)
    np.testing.assert_allclose(poses[:8], np.asarray(rows[0]["cand_pose"]))  # the same sampled candidates
    np.testing.assert_allclose(poses[8:], extra)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", extra[:, :3, :3], extra[:, :3, :3]),
                               np.broadcast_to(np.eye(3), (len(extra), 3, 3)), atol=1e-6)
    assert len(rows[1]["fc"]) == len(poses) and len(rows[1]["robust"]) == len(poses)
    assert np.asarray(rows[1]["valid"])[8:].any()  # the fallbacks reach the object
