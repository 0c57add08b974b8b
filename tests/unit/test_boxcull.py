"""The column-grid box culling and the swept first-contact prediction built on it."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shared.geometry.pose import make_pose
from shared.grasping.batch_closing import ClosingStats, _FingerTest
from shared.grasping.boxcull import copy_box_pairs, motion_coordinates
from shared.grasping.raycast import mesh_query
from shared.grasping.robustness import perturbed_poses
from shared.grasping.sweep import linear_fingers, predict_first_contact
from shared.hands import load_hand
from tests.unit.test_grasping import _model


def _dense(points, M, o, lo, hi, pad):
    """Every (box, point) pair tested with the same elementwise arithmetic: the reference set."""
    C, V = len(M), len(points)
    lo, hi = np.broadcast_to(lo, (C, 3)), np.broadcast_to(hi, (C, 3))
    pad = np.broadcast_to(np.asarray(pad, dtype=float), (V,))
    ci, pi = (a.ravel() for a in np.meshgrid(np.arange(C), np.arange(V), indexing="ij"))
    Y = motion_coordinates(points[pi], M[ci], o[ci])
    ok = np.all((Y >= lo[ci] - pad[pi, None]) & (Y <= hi[ci] + pad[pi, None]), axis=1)
    return ci[ok], pi[ok], Y[ok]


def _sorted(pairs):
    ci, pi, Y = pairs
    k = np.lexsort((pi, ci))
    return ci[k], pi[k], Y[k]


def _frames(rng, C, sigma_rot):
    T = perturbed_poses(make_pose(np.eye(3), rng.normal(0, 0.01, 3)), C, 0.01, sigma_rot, rng)
    return np.swapaxes(T[:, :3, :3], 1, 2), T[:, :3, 3]


@pytest.mark.parametrize("case", range(16))
def test_copy_box_pairs_equals_dense_test(case):
    rng = np.random.default_rng(case)
    pts = rng.uniform(-0.05, 0.05, (2000, 3))
    M, o = _frames(rng, 40, np.deg2rad([0.0, 5.0, 30.0, 180.0][case % 4]))
    lo, hi = np.array([-0.01, -0.004, -0.02]), np.array([0.015, 0.006, 0.04])
    if case % 3 == 1:  # one box per copy
        lo = lo + rng.uniform(-0.003, 0.003, (40, 3))
        hi = hi + rng.uniform(-0.003, 0.003, (40, 3))
    if case % 3 == 2:  # thin boxes (segments) with a pad per point, as the face events use
        lo = rng.uniform(-0.01, 0.01, (40, 3))
        hi = lo + np.array([0.002, 0.001, 0.04])
    pad = rng.uniform(0, 0.004, len(pts)) if case % 2 else 0.0
    if case % 4 == 3:  # a heavy tail: the large pads are culled on their own
        pad = rng.exponential(0.001, len(pts))
    got, want = _sorted(copy_box_pairs(pts, M, o, lo, hi, pad)), _sorted(_dense(pts, M, o, lo, hi, pad))
    assert len(want[0]) > 0
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)


def test_copy_box_pairs_identical_copies_and_empty_input():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.05, 0.05, (500, 3))
    M, o = np.broadcast_to(np.eye(3), (5, 3, 3)).copy(), np.zeros((5, 3))  # axis-aligned, no tilt
    lo, hi = np.full(3, -0.02), np.full(3, 0.02)
    got, want = _sorted(copy_box_pairs(pts, M, o, lo, hi)), _sorted(_dense(pts, M, o, lo, hi, 0.0))
    for a, b in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)
    ci, pi, Y = copy_box_pairs(np.zeros((0, 3)), M, o, lo, hi)
    assert ci.size == pi.size == 0 and Y.shape == (0, 3)


@pytest.mark.parametrize("shape", ["box", "bumpy"])
def test_predicted_first_contact_is_a_real_contact(shape):
    """A prediction inside the closing is a contact the geometry has: just past it fcl finds a collision
    (the batched closing relies on predictions never being early)."""
    hand = load_hand("panda")
    mesh = trimesh.creation.box((0.05, 0.04, 0.1)) if shape == "box" else trimesh.creation.icosphere(3, 0.03)
    if shape == "bumpy":
        mesh.vertices *= 1.0 + 0.08 * np.sin(40 * mesh.vertices[:, :1])
    obj = _model(mesh, shape)
    poses = perturbed_poses(make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.02]), 40, 0.01,
                            np.deg2rad(5), np.random.default_rng(1))
    query, co = mesh_query(obj.mesh), obj.collision_object()
    inside = 0
    for finger in linear_fingers(hand):
        pred = predict_first_contact(query, obj.mesh, finger, poses)
        test = _FingerTest(hand, finger, co, ClosingStats())
        for P, t in zip(poses, pred, strict=True):
            if t < 1.0:
                inside += 1
                test.place(P)
                assert test(min(t + 1e-3, 1.0))
    assert inside > 0
