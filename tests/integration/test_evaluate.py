"""The Table I harness: an oracle network that returns a planned force-closure grasp scores high, and the
real pipeline with a registered LiteNet yields well-formed rows."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import pose_to_pos_rpy
from shared.grasping.cache import planned_grasps
from shared.hands import load_hand
from shared.inference.zcomp import Z_TARGET_M
from shared.objects.mesh_import import import_mesh
from shared.rendering.poses import PoseSamplerConfig
from shared.rendering.pybullet_renderer import PyBulletRenderer
from shared.rendering.views import render_view
from training.evaluate import evaluate_objects, evaluate_sample, format_table


class OracleNet:
    """Knows the object's pose: predicts a planned grasp in the Z-compensated camera frame."""

    image_size = 200
    model_id = "oracle"
    record = None

    def __init__(self, T_cam_gcp: np.ndarray, shift: float):
        self.g = pose_to_pos_rpy(T_cam_gcp)
        self.g[2] -= shift

    def predict(self, depth):
        return self.g


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "box.stl"
    trimesh.creation.box((0.05, 0.04, 0.07)).export(path)
    return import_mesh(path, name="eval-box")


def test_oracle_grasps_score_as_force_closure(box):
    hand = load_hand("panda")
    grasps = planned_grasps(box, hand, planner="antipodal", count=20, seed=0)
    camera = CameraIntrinsics()
    renderer = PyBulletRenderer(camera)
    rng = np.random.default_rng(0)
    outcomes = []
    for i in range(4):
        depth, T_cam_obj = render_view(box, box.mesh.convex_hull.vertices, renderer, PoseSamplerConfig(), rng)
        shift = float(depth[depth > 0].mean()) - Z_TARGET_M
        oracle = OracleNet(T_cam_obj @ grasps[i].pose, shift)
        outcomes.append(evaluate_sample(box, hand, oracle, depth, T_cam_obj, camera, 30, rng))
    assert sum(o.valid for o in outcomes) >= 3, outcomes
    assert sum(o.force_closure for o in outcomes) >= 3, outcomes
    assert np.mean([o.robust_fc for o in outcomes]) > 0.3
    assert all(o.quality > 0 for o in outcomes if o.force_closure)


def test_rows_from_a_registered_network(box, tmp_path):
    from tests.integration.test_api_support import register_lite
    from training.predictor import load_predictor
    from training.registry import ModelRegistry

    root = tmp_path / "models"
    model_id = register_lite(root, seed=1, label_mean=(0.0, 0.0, 0.42, 0.0, 0.0, 0.0))
    predictor = load_predictor(model_id, ModelRegistry(str(root)))
    rows = evaluate_objects([box], load_hand("panda"), predictor, samples_per_object=3, robust_n=10, seed=2)
    (row,) = rows
    assert row.samples == 3
    assert 0 <= row.force_closure_pct <= row.valid_pct <= 100
    assert 0 <= row.average_force_closure_pct <= 100 and 0 <= row.avpp_necessary_pct <= 100
    assert "eval-box" in format_table(rows)
    with pytest.raises(Exception, match="samples_per_object"):
        evaluate_objects([box], load_hand("panda"), predictor, samples_per_object=0)
