"""Grasp policies: the heuristic's frame, candidate variations, labels from the full mesh, and ranking."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.geometry.camera import CameraIntrinsics
from shared.hands import load_hand
from shared.objects.mesh_import import import_mesh
from shared.policies.candidates import (
    CandidateGrid,
    apply_params,
    candidates_from_seeds,
    grid_params,
    random_params,
)
from shared.policies.heuristic import HeuristicPredictor, heuristic_pose
from shared.policies.ranking import RankedPolicy, RankingConfig, WeightedScorer


def _bar_points(angle: float, n: int = 400, seed: int = 0) -> np.ndarray:
    """Points of a 12 x 3 cm bar in a plane 0.42 m away, long axis at ``angle`` in the image plane."""
    rng = np.random.default_rng(seed)
    local = np.column_stack([rng.uniform(-0.06, 0.06, n), rng.uniform(-0.015, 0.015, n), np.zeros(n)])
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return local @ R.T + [0.01, -0.02, 0.42]


class _TableScorer:
    """Scores from a fixed table (one value per pose, keyed by the pose's [0, 3] entry); records its calls."""

    def __init__(self, values: np.ndarray):
        self.values, self.calls = np.asarray(values, dtype=float), []

    def score(self, depth, poses):
        index = np.asarray(poses)[:, 0, 3].astype(int)
        self.calls.append(index)
        return self.values[index]


@given(st.lists(st.sampled_from([-np.inf, -2.5, 0.0, 1.0, 7.25]), min_size=1, max_size=40),
       st.lists(st.floats(-50, 50), min_size=40, max_size=40))
@settings(max_examples=50, deadline=None)
def test_weighted_scorer_skips_ruled_out_poses_and_keeps_the_sums(first, second):
    n = len(first)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = np.arange(n)
    a, b = _TableScorer(first), _TableScorer(second[:n])
    total = WeightedScorer((a, b), (1.0, 3.0)).score(np.zeros((4, 4)), poses)
    full = np.asarray(first) + 3.0 * np.asarray(second[:n])
    np.testing.assert_array_equal(total, full)
    finite = np.flatnonzero(np.isfinite(first))
    assert not b.calls or np.array_equal(b.calls[0], finite)  # the second scorer saw only the live poses
    assert finite.size or not b.calls


@given(st.floats(0.0, np.pi))
@settings(max_examples=25, deadline=None)
def test_heuristic_closes_across_the_minor_axis(angle):
    points = _bar_points(angle)
    T = heuristic_pose(points)
    long_axis = np.array([np.cos(angle), np.sin(angle), 0.0])
    assert abs(T[:3, 1] @ long_axis) < 0.05  # closing axis (GCP y) across the bar
    np.testing.assert_allclose(T[:3, 2], [0, 0, 1], atol=1e-9)  # approach along the optical axis
    np.testing.assert_allclose(T[:3, 3], points.mean(axis=0), atol=1e-12)  # at the centroid
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)


def test_heuristic_predictor_on_a_rendered_bar():
    camera = CameraIntrinsics()
    depth = np.zeros((200, 200), np.float32)
    depth[90:110, 60:140] = 0.42  # a horizontal bar
    g = HeuristicPredictor().predict(depth)
    assert g.shape == (6,)
    T = heuristic_pose(camera.backproject(depth))
    assert abs(T[1, 1]) > 0.99  # closes along the image's vertical axis, across the bar


@given(st.integers(0, 2**31 - 1))
@settings(max_examples=20, deadline=None)
def test_candidates_are_rigid_and_keep_their_meaning(seed):
    rng = np.random.default_rng(seed)
    params = random_params(16, rng)
    T_seed = heuristic_pose(_bar_points(rng.uniform(0, np.pi)))
    C = apply_params(T_seed, params)
    R = C[:, :3, :3]
    eye = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), eye, atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    tilt = np.arccos(np.clip(np.einsum("i,ni->n", T_seed[:3, 2], R[:, :, 2]), -1, 1))
    np.testing.assert_allclose(tilt, params[:, 1], atol=1e-6)  # the approach tilts by exactly `tilt`
    offset = C[:, :3, 3] - T_seed[:3, 3]
    np.testing.assert_allclose(np.einsum("ni,ni->n", offset, R[:, :, 2]), params[:, 3], atol=1e-9)


def test_grid_has_every_combination_once():
    grid = CandidateGrid(psi_steps=6, tilts_deg=(20.0, 40.0), azimuths=3, depths_m=(0.0, 0.01))
    P = grid_params(grid)
    assert P.shape == (6 * (1 + 2 * 3) * 2, 6)
    assert len(np.unique(np.round(P, 9), axis=0)) == len(P)
    assert np.all(P[:, 0] < np.pi) and np.all(P[:, 4:] == 0)
    seeds = np.stack([np.eye(4), np.eye(4)])
    assert candidates_from_seeds(seeds, P).shape == (2 * len(P), 4, 4)


@pytest.fixture(scope="module")
def panda():
    return load_hand("panda")


class _PreferAxis:
    """A test scorer: prefers candidates whose closing axis is the image's vertical axis and untilted."""

    def score(self, depth, poses):
        return np.abs(poses[:, 1, 1]) + poses[:, 2, 2]


def test_ranked_policy_picks_the_best_scored_candidate(panda):
    depth = np.zeros((200, 200), np.float32)
    depth[70:130, 85:115] = 0.42  # a vertical bar: the heuristic closes along image x
    policy = RankedPolicy(_PreferAxis(), panda, CameraIntrinsics(), config=RankingConfig(top_k=4))
    choice = policy.choose(depth)
    assert abs(choice.T[1, 1]) > 0.99 and choice.T[2, 2] > 0.999
    assert choice.num_candidates == len(grid_params(CandidateGrid()))
    assert policy.predict(depth).shape == (6,)


def test_labels_find_force_closure_on_a_box(tmp_path, panda):
    from shared.inference.pipeline import prepare_network_input
    from shared.policies.labels import label_candidates
    from shared.rendering import get_renderer
    from shared.rendering.poses import PoseSamplerConfig
    from shared.rendering.views import render_view

    path = tmp_path / "box.stl"
    trimesh.creation.box((0.04, 0.04, 0.04)).export(path)
    obj = import_mesh(path, name="label-cube")
    camera = CameraIntrinsics()
    renderer = get_renderer("pybullet", camera)
    rng = np.random.default_rng(0)
    hull = np.asarray(obj.mesh.convex_hull.vertices)
    fc = []
    grid = CandidateGrid(psi_steps=12, tilts_deg=(20.0,), azimuths=2, depths_m=(0.01,))
    for _ in range(3):
        depth, T_cam_obj = render_view(obj, hull, renderer, PoseSamplerConfig(), rng)
        prepared = prepare_network_input(depth, camera, None, True, 200)
        seed = heuristic_pose(prepared.camera.backproject(prepared.network_input))
        cands = apply_params(seed, grid_params(grid))
        labels = label_candidates(obj, panda, T_cam_obj, prepared, cands)
        assert labels["avpp_pose"].shape == cands.shape and labels["valid"].dtype == bool
        assert not np.any(labels["force_closure"] & ~labels["valid"])
        fc.append(labels["force_closure"].any())
    # a randomly turned 4 cm cube always has a face pair within 36 degrees of the image plane: jaws
    # closing at 0 or +-20 degrees elevation reach it within the 19-degree friction cone
    assert sum(fc) >= 2


def test_silhouette_scorer_prefers_antipodal_jaws_and_rejects_wide_ones():
    from shared.geometry.pose import make_pose
    from shared.policies.antipodal import SilhouetteScorer

    camera = CameraIntrinsics()
    depth = np.zeros((200, 200), np.float32)
    depth[86:114, 60:140] = 0.42  # 14 x 5 cm plate facing the camera (1.74 mm per pixel)
    scorer = SilhouetteScorer(camera)

    def closing(angle: float, z: float = 0.425) -> np.ndarray:
        y = np.array([np.cos(angle), np.sin(angle), 0.0])
        zz = np.array([0.0, 0.0, 1.0])
        return make_pose(np.stack([np.cross(y, zz), y, zz], axis=1), np.array([0.0, 0.0, z]))

    s = scorer.score(depth, np.stack([closing(np.pi / 2), closing(np.pi / 2 + 0.2), closing(np.pi / 2 + 0.5),
                                      closing(0.0), closing(np.pi / 2, z=0.46)]))
    assert s[0] > s[1] > s[2] > -np.inf  # further off the walls' normals: worse
    assert s[3] == -np.inf  # 14 cm along the closing axis: wider than the 8 cm opening
    assert s[4] < s[0]  # GCP 4 cm behind the outline's depth


class _SharpAndBroad:
    """A test scorer over the closing axis's image angle ``a`` (mod pi) of untilted poses: a sharp peak
    (30 within 1 degree of 0, i.e. closing along image x) and a broad plateau (10 within 25 degrees of 90)."""

    def score(self, depth, poses):
        a = np.degrees(np.arctan2(poses[:, 1, 1], poses[:, 0, 1])) % 180.0
        untilted = poses[:, 2, 2] > 0.999
        sharp = np.minimum(a, 180.0 - a) < 1.0
        broad = np.abs(a - 90.0) < 25.0
        return np.where(untilted & sharp, 30.0, np.where(broad, 10.0, -10.0))


def test_robust_copies_choose_the_grasp_that_survives_displacement(panda):
    depth = np.zeros((200, 200), np.float32)
    depth[70:130, 85:115] = 0.42  # a vertical bar: the heuristic closes along image x (the sharp peak)
    plain = RankedPolicy(_SharpAndBroad(), panda, CameraIntrinsics(), config=RankingConfig(top_k=48))
    robust = RankedPolicy(_SharpAndBroad(), panda, CameraIntrinsics(),
                          config=RankingConfig(top_k=48, robust_copies=16, face_below=5.0))
    a_plain, a_robust = plain.choose(depth), robust.choose(depth)
    assert a_plain.score == 30.0 and abs(a_plain.T[0, 1]) > 0.999
    assert a_robust.score == 10.0 and abs(a_robust.T[1, 1]) > 0.9  # the plateau, closing along image y
