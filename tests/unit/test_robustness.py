"""Batched closing of displaced copies (parallel jaws) against the copy-by-copy reference path."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shared.geometry.pose import make_pose
from shared.grasping.batch_closing import ClosingStats, cell_value, close_copies
from shared.grasping.closing import close_hand
from shared.grasping.config import EvalConfig
from shared.grasping.robustness import (
    _copies_batched,
    _copies_one_by_one,
    perturbed_poses,
    robust_force_closure,
    robust_force_closure_reference,
)
from shared.grasping.sweep import linear_fingers
from shared.hands import load_hand
from tests.unit.test_grasping import _model

CFG = EvalConfig(ows_samples=30)


@pytest.fixture(scope="module")
def panda():
    return load_hand("panda")


def _objects():
    box = trimesh.creation.box((0.05, 0.04, 0.1))
    cyl = trimesh.creation.cylinder(0.025, 0.1, sections=48)
    bumpy = trimesh.creation.icosphere(3, 0.03)
    bumpy.vertices *= 1.0 + 0.08 * np.sin(40 * bumpy.vertices[:, :1])  # many small features
    rot = trimesh.creation.box((0.03, 0.06, 0.02))
    rot.apply_transform(trimesh.transformations.rotation_matrix(0.4, [1, 1, 0]))
    return [_model(m, name) for m, name in [(box, "box"), (cyl, "cyl"), (bumpy, "bumpy"), (rot, "rot")]]


GRASPS = [
    make_pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 0.02])),
    make_pose(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]), np.array([-0.005, 0.0, 0.01])),
]


def test_cell_value_matches_close_hand_arithmetic():
    for n, b in [(8, 6), (10, 5), (3, 2)]:
        for c in range(0, n << b, 7):
            assert cell_value(c, n, b) == pytest.approx(c / (n << b), abs=1e-15)
        assert cell_value(n << b, n, b) == 1.0


def test_linear_fingers_detects_parallel_jaw_only(panda):
    assert linear_fingers(panda) is not None
    assert linear_fingers(load_hand("three_finger")) is None


@pytest.mark.parametrize("obj", _objects(), ids=lambda o: o.name)
def test_batched_closing_and_fc_agree_with_reference(panda, obj):
    fingers = linear_fingers(panda)
    co = obj.collision_object()
    for k, T in enumerate(GRASPS):
        poses = perturbed_poses(T, 60, 0.01, np.deg2rad(5), np.random.default_rng(k))
        stats = ClosingStats()
        valid, t, touching = close_copies(obj, panda, fingers, poses, CFG, co, stats)
        ref = [close_hand(obj, panda, P, CFG, co) for P in poses]
        np.testing.assert_array_equal(valid, [r.valid for r in ref])
        np.testing.assert_array_equal(touching, np.array([r.touching for r in ref]))
        np.testing.assert_array_equal(t, np.array([r.t for r in ref]))  # bit for bit
        for quality in (False, True):
            a = _copies_batched(obj, panda, fingers, poses, CFG, co, quality)
            b = _copies_one_by_one(obj, panda, poses, CFG, co, quality)
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(x, y)


def test_public_result_matches_reference_and_fraction_of_valid(panda):
    obj = _objects()[1]
    args = dict(n=40, config=CFG, quality=False)
    new = robust_force_closure(obj, panda, GRASPS[0], rng=np.random.default_rng(3), **args)
    old = robust_force_closure_reference(obj, panda, GRASPS[0], rng=np.random.default_rng(3), **args)
    assert (new.fraction_fc, new.fraction_valid) == (old.fraction_fc, old.fraction_valid)
    assert new.fraction_fc_of_valid == pytest.approx(new.fraction_fc / new.fraction_valid)
    assert new.fraction_fc <= new.fraction_fc_of_valid <= 1.0
    far = robust_force_closure(
        obj,
        panda,
        make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, -0.09]),
        n=5,
        sigma_position=0.0,
        sigma_rotation=0.0,
        rng=np.random.default_rng(0),
        config=CFG,
        quality=False,
    )  # the palm sits inside the object: no copy is collision-free
    assert far.fraction_valid == 0.0 and far.fraction_fc_of_valid == 0.0


def test_three_finger_still_evaluates():
    hand = load_hand("three_finger")
    obj = _model(trimesh.creation.icosphere(2, 0.03), "sphere")
    r = robust_force_closure(
        obj,
        hand,
        make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0]),
        n=6,
        rng=np.random.default_rng(0),
        config=CFG,
        quality=False,
    )
    assert 0.0 <= r.fraction_fc <= r.fraction_fc_of_valid <= 1.0 and r.n == 6


@pytest.mark.parametrize("obj", _objects(), ids=lambda o: o.name)
def test_batched_contacts_match_find_contacts_bit_for_bit(panda, obj):
    from shared.grasping.contacts import find_contacts, find_contacts_batch

    co = obj.collision_object()
    for k, T in enumerate(GRASPS):
        poses = perturbed_poses(T, 40, 0.01, np.deg2rad(5), np.random.default_rng(10 + k))
        closings = [close_hand(obj, panda, P, CFG, co) for P in poses]
        batch = find_contacts_batch(obj, panda, poses, closings, CFG)
        assert sum(len(c) > 0 for c in batch) > 0
        for P, closing, got in zip(poses, closings, batch, strict=True):
            ref = find_contacts(obj, panda, P, closing, CFG)
            np.testing.assert_array_equal(got.points, ref.points)
            np.testing.assert_array_equal(got.normals, ref.normals)
            assert got.links == ref.links


def test_grouped_ray_casts_and_prism_vertices_match_one_by_one():
    from shared.grasping.raycast import (
        cast_ray_groups,
        cast_rays,
        mesh_query,
        points_in_box_frame,
        points_in_boxes_frame,
    )

    rng = np.random.default_rng(5)
    mesh = _objects()[2].mesh
    q = mesh_query(mesh)
    G, R = 30, 16
    T = perturbed_poses(make_pose(np.eye(3), [0.0, 0.0, -0.05]), G, 0.02, 0.8, rng)
    origins = T[:, None, :3, 3] + rng.uniform(-0.01, 0.01, (G, R, 3))
    d = T[:, :3, 2]
    for facing in ("front", "back", "any"):
        dist, face = cast_ray_groups(q, origins, d, 0.08, facing)
        assert np.isfinite(dist).any()
        for g in range(G):
            dg, fg = cast_rays(q, origins[g], d[g], 0.08, facing)
            np.testing.assert_array_equal(dist[g], dg)
            np.testing.assert_array_equal(face[g], fg)
    lo, hi = np.array([-0.02, -0.01, 0.03]), np.array([0.02, 0.01, 0.05])
    gi, idx, local = points_in_boxes_frame(q, T, lo, hi)
    assert idx.size > 0
    for g in range(G):
        i1, l1 = points_in_box_frame(q, T[g], lo, hi)
        np.testing.assert_array_equal(idx[gi == g], i1)
        np.testing.assert_array_equal(local[gi == g], l1)


def test_batched_path_matches_reference_on_a_dense_mesh_with_many_copies(panda):
    """150 copies on a 5,120-face bumpy sphere: the culling grids choose their cells from samples of
    the boxes (more than 96 boxes per pass), and the result stays the reference's bit for bit."""
    mesh = trimesh.creation.icosphere(4, 0.03)
    mesh.vertices *= 1.0 + 0.05 * np.sin(25 * mesh.vertices[:, :1]) * np.cos(31 * mesh.vertices[:, 1:2])
    obj = _model(mesh, "dense_bumpy")
    co = obj.collision_object()
    fingers = linear_fingers(panda)
    poses = perturbed_poses(GRASPS[0], 150, 0.01, np.deg2rad(5), np.random.default_rng(7))
    a = _copies_batched(obj, panda, fingers, poses, CFG, co, False)
    b = _copies_one_by_one(obj, panda, poses, CFG, co, False)
    assert a[0].sum() > 50 and a[1].sum() > 0  # many valid copies, some force closure
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
