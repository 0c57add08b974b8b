"""Ground-truth grasp selection: the paper's penalty, its invariances, argmin and k best."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.errors import InvalidInput
from shared.geometry.pose import axis_angle_difference, invert, make_pose, random_rotation
from shared.samples.selection import (
    OMEGA,
    THETA,
    default_phi,
    grasps_in_camera,
    penalties,
    select_grasp,
    select_k_best,
)

seeds = st.integers(0, 2**32 - 1)


def _random_poses(rng, n):
    return make_pose(random_rotation(rng, n), rng.uniform(-0.3, 0.6, (n, 3)))


def _grasps_and_phi(seed, n):
    """The generator of ``seed`` and, drawn from it in this order, ``n`` grasp poses and a Phi pose."""
    rng = np.random.default_rng(seed)
    G = _random_poses(rng, n)
    return rng, G, _random_poses(rng, 1)[0]


def test_paper_values_and_default_phi():
    assert THETA == 0.04 and OMEGA == pytest.approx(math.pi / 16)
    phi = default_phi()
    np.testing.assert_array_equal(phi[:3, :3], np.eye(3))
    np.testing.assert_array_equal(phi[:3, 3], [0, 0, 0.42])


def test_known_penalties():
    phi = default_phi()
    shifted = phi.copy()
    shifted[0, 3] += 0.04  # 40 mm
    turned = phi @ make_pose(np.array([[1, 0, 0], [0, math.cos(math.pi / 16), -math.sin(math.pi / 16)],
                                       [0, math.sin(math.pi / 16), math.cos(math.pi / 16)]]), np.zeros(3))
    np.testing.assert_allclose(penalties(np.stack([phi, shifted, turned]), phi), [0.0, 1.0, 1.0], atol=1e-7)


@given(seeds)
@settings(max_examples=40, deadline=None)
def test_penalty_matches_definition(seed):
    rng, G, phi = _grasps_and_phi(seed, 20)
    theta, omega = rng.uniform(0.01, 0.1), rng.uniform(0.05, 1.0)
    _, angle = axis_angle_difference(np.broadcast_to(phi, G.shape), G)
    expected = np.linalg.norm(G[:, :3, 3] - phi[:3, 3], axis=1) / theta + angle / omega
    np.testing.assert_allclose(penalties(G, phi, theta, omega), expected, atol=1e-6)


@given(seeds)
@settings(max_examples=40, deadline=None)
def test_penalty_is_invariant_to_moving_grasps_and_phi_together(seed):
    rng, G, phi = _grasps_and_phi(seed, 15)
    T = _random_poses(rng, 1)[0]
    np.testing.assert_allclose(penalties(grasps_in_camera(T, G), T @ phi), penalties(G, phi), atol=1e-6)


@given(seeds)
@settings(max_examples=40, deadline=None)
def test_selected_grasp_is_the_argmin_and_k_best_are_sorted(seed):
    rng = np.random.default_rng(seed)
    G = _random_poses(rng, 30)
    phi = default_phi()
    i, p = select_grasp(G, phi)
    pen = penalties(G, phi)
    assert p == pytest.approx(pen.min()) and pen[i] == pytest.approx(p)
    idx, kp = select_k_best(G, 5, phi)
    assert idx[0] == i and np.all(np.diff(kp) >= 0) and len(set(idx.tolist())) == 5
    assert np.all(kp <= np.sort(pen)[4] + 1e-12)
    idx, kp = select_k_best(G, 100, phi)
    assert len(idx) == 30


@given(seeds)
@settings(max_examples=30, deadline=None)
def test_grasp_equal_to_phi_in_camera_frame_is_selected(seed):
    rng = np.random.default_rng(seed)
    T_cam_obj = _random_poses(rng, 1)[0]
    G_obj = _random_poses(rng, 25)
    j = int(rng.integers(0, 25))
    G_obj[j] = invert(T_cam_obj) @ default_phi()  # this grasp lands exactly on Phi
    i, p = select_grasp(grasps_in_camera(T_cam_obj, G_obj))
    assert i == j and p == pytest.approx(0.0, abs=1e-6)


def test_grasps_in_camera_composes_poses():
    rng = np.random.default_rng(3)
    T, G = _random_poses(rng, 1)[0], _random_poses(rng, 4)
    np.testing.assert_allclose(grasps_in_camera(T, G), np.stack([T @ g for g in G]))


def test_bad_input():
    with pytest.raises(InvalidInput, match="no grasps"):
        select_grasp(np.zeros((0, 4, 4)))
    with pytest.raises(InvalidInput):
        penalties(np.zeros((3, 3, 3)), default_phi())
    with pytest.raises(InvalidInput):
        penalties(np.tile(np.eye(4), (2, 1, 1)), default_phi(), theta=0.0)
    with pytest.raises(InvalidInput):
        select_k_best(np.tile(np.eye(4), (2, 1, 1)), 0)
