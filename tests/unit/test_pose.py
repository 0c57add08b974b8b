"""Pose maths (shared/geometry/pose.py): conversions, RPY convention, axis-angle difference, invert."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from shared.geometry.pose import (
    axis_angle_difference,
    invert,
    look_at,
    make_pose,
    not_rigid,
    pos_quat_to_pose,
    pos_rpy_to_pose,
    pose_to_pos_quat,
    pose_to_pos_rpy,
    random_rotation,
    rotation_angle_between,
    transform_points,
    transform_vectors,
)

finite = st.floats(-5.0, 5.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
angle = st.floats(-np.pi, np.pi, allow_nan=False)
seeds = st.integers(0, 2**32 - 1)


def Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _pose(seed: int, t: np.ndarray | None = None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return make_pose(random_rotation(rng), rng.normal(size=3) if t is None else t)


@given(roll=angle, pitch=angle, yaw=angle, t=vec3)
def test_rpy_convention_is_extrinsic_xyz(roll, pitch, yaw, t):
    """R = Rz(yaw) Ry(pitch) Rx(roll): rotate about fixed X, then fixed Y, then fixed Z."""
    T = pos_rpy_to_pose(np.array([*t, roll, pitch, yaw]))
    np.testing.assert_allclose(T[:3, :3], Rz(yaw) @ Ry(pitch) @ Rx(roll), atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], t)
    np.testing.assert_allclose(T[3], [0, 0, 0, 1])


def test_rpy_single_axes():
    np.testing.assert_allclose(
        pos_rpy_to_pose(np.array([0, 0, 0, np.pi / 2, 0, 0]))[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12
    )  # roll takes Y to Z
    np.testing.assert_allclose(
        pos_rpy_to_pose(np.array([0, 0, 0, 0, np.pi / 2, 0]))[:3, :3] @ [0, 0, 1], [1, 0, 0], atol=1e-12
    )  # pitch takes Z to X
    np.testing.assert_allclose(
        pos_rpy_to_pose(np.array([0, 0, 0, 0, 0, np.pi / 2]))[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12
    )  # yaw takes X to Y


@given(roll=angle, pitch=st.floats(-1.5, 1.5), yaw=angle, t=vec3)
def test_rpy_round_trip_away_from_gimbal_lock(roll, pitch, yaw, t):
    v = np.array([*t, roll, pitch, yaw])
    back = pose_to_pos_rpy(pos_rpy_to_pose(v))
    np.testing.assert_allclose(back[:3], t, atol=1e-12)
    # angles equal up to 2 pi wrapping (roll / yaw = +-pi are the same angle)
    np.testing.assert_allclose(np.angle(np.exp(1j * (back[3:] - v[3:]))), 0.0, atol=1e-9)


@given(seed=seeds)
def test_matrix_rpy_matrix_round_trip_everywhere(seed):
    T = _pose(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # scipy warns at gimbal lock; the matrix still matches
        v = pose_to_pos_rpy(T)
    assert v.shape == (6,)
    assert -np.pi / 2 - 1e-12 <= v[4] <= np.pi / 2 + 1e-12
    np.testing.assert_allclose(pos_rpy_to_pose(v), T, atol=1e-9)


def test_rpy_at_gimbal_lock_still_round_trips_the_matrix():
    for pitch in (np.pi / 2, -np.pi / 2):
        T = pos_rpy_to_pose(np.array([0.1, 0.2, 0.3, 0.4, pitch, -0.7]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            v = pose_to_pos_rpy(T)
        np.testing.assert_allclose(pos_rpy_to_pose(v), T, atol=1e-9)


@given(seed=seeds)
def test_matrix_quat_round_trip_and_scipy_order(seed):
    T = _pose(seed)
    pos, quat = pose_to_pos_quat(T)
    assert quat.shape == (4,) and quat[3] >= 0
    assert np.linalg.norm(quat) == pytest.approx(1.0)
    np.testing.assert_allclose(pos, T[:3, 3])
    np.testing.assert_allclose(pos_quat_to_pose(pos, quat), T, atol=1e-12)
    # x-y-z-w order: the same as scipy's, and -q is the same rotation
    np.testing.assert_allclose(Rotation.from_quat(quat).as_matrix(), T[:3, :3], atol=1e-12)
    np.testing.assert_allclose(pos_quat_to_pose(pos, -quat), T, atol=1e-12)
    # quat -> rpy -> quat through the matrices
    v = pose_to_pos_rpy(pos_quat_to_pose(pos, quat))
    _, quat2 = pose_to_pos_quat(pos_rpy_to_pose(v))
    assert abs(quat2 @ quat) == pytest.approx(1.0)


def test_quaternion_of_known_rotation():
    T = make_pose(Rz(np.pi / 2), [1.0, 2.0, 3.0])
    _, q = pose_to_pos_quat(T)
    np.testing.assert_allclose(q, [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)], atol=1e-12)


def test_batches_keep_their_leading_shape():
    rng = np.random.default_rng(0)
    R = random_rotation(rng, size=6).reshape(2, 3, 3, 3)
    T = make_pose(R, rng.normal(size=(2, 3, 3)))
    assert T.shape == (2, 3, 4, 4)
    pos, quat = pose_to_pos_quat(T)
    assert pos.shape == (2, 3, 3) and quat.shape == (2, 3, 4)
    np.testing.assert_allclose(pos_quat_to_pose(pos, quat), T, atol=1e-12)
    v = pose_to_pos_rpy(T)
    assert v.shape == (2, 3, 6)
    np.testing.assert_allclose(pos_rpy_to_pose(v), T, atol=1e-9)
    np.testing.assert_allclose(invert(T) @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-12)
    axis, ang = axis_angle_difference(T, T[:1])
    assert axis.shape == (2, 3, 3) and ang.shape == (2, 3)
    np.testing.assert_allclose(ang[0], 0.0, atol=1e-7)
    # make_pose broadcasts one rotation over many translations
    assert make_pose(np.eye(3), np.zeros((5, 3))).shape == (5, 4, 4)


@given(seed=seeds)
def test_invert(seed):
    T = _pose(seed)
    Ti = invert(T)
    np.testing.assert_allclose(T @ Ti, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(Ti @ T, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(Ti, np.linalg.inv(T), atol=1e-12)
    np.testing.assert_allclose(invert(Ti), T, atol=1e-12)


@given(seed=seeds)
def test_transform_points_and_vectors(seed):
    T = _pose(seed)
    pts = np.random.default_rng(seed).normal(size=(7, 3))
    homogeneous = (T @ np.c_[pts, np.ones(7)].T).T[:, :3]
    np.testing.assert_allclose(transform_points(T, pts), homogeneous, atol=1e-12)
    np.testing.assert_allclose(transform_points(invert(T), transform_points(T, pts)), pts, atol=1e-12)
    d = pts[1:] - pts[:-1]
    np.testing.assert_allclose(transform_vectors(T, d), np.diff(transform_points(T, pts), axis=0), atol=1e-12)


@given(seed_a=seeds, seed_b=seeds)
def test_axis_angle_difference_properties(seed_a, seed_b):
    Ta, Tb = _pose(seed_a), _pose(seed_b)
    axis, ang = axis_angle_difference(Ta, Tb)
    axis_ba, ang_ba = axis_angle_difference(Tb, Ta)
    assert 0.0 <= ang <= np.pi + 1e-12
    assert np.linalg.norm(axis) == pytest.approx(1.0)
    assume(ang > 1e-6)  # equal rotations: the axis is arbitrary
    # symmetric angle, and it agrees with the geodesic angle
    assert ang_ba == pytest.approx(ang, abs=1e-9)
    assert rotation_angle_between(Ta[:3, :3], Tb[:3, :3]) == pytest.approx(ang, abs=1e-6)
    # R_b = R_a Rot(axis, angle), axis in frame a
    np.testing.assert_allclose(
        Ta[:3, :3] @ Rotation.from_rotvec(axis * ang).as_matrix(), Tb[:3, :3], atol=1e-9
    )
    assume(ang < np.pi - 1e-3)  # at pi the axis sign is arbitrary
    # the reverse rotation is the same rotation seen from b, undone: axis_ba = -R_b^T R_a axis
    np.testing.assert_allclose(axis_ba, -(Tb[:3, :3].T @ Ta[:3, :3] @ axis), atol=1e-6)
    # translations do not matter
    _, ang_moved = axis_angle_difference(Ta, make_pose(Tb[:3, :3], Tb[:3, 3] + 1.0))
    assert ang_moved == pytest.approx(ang, abs=1e-12)


@given(seed=seeds)
def test_axis_angle_difference_of_equal_poses_is_zero(seed):
    T = _pose(seed)
    axis, ang = axis_angle_difference(T, T)
    assert ang == pytest.approx(0.0, abs=1e-7)
    assert np.linalg.norm(axis) == pytest.approx(1.0)


@settings(max_examples=60)
@given(seed=seeds, theta=st.floats(0.0, np.pi - 1e-6))
def test_axis_angle_difference_of_a_pure_rotation_is_its_angle(seed, theta):
    rng = np.random.default_rng(seed)
    k = rng.normal(size=3)
    k /= np.linalg.norm(k)
    Ta = _pose(seed)
    Tb = Ta @ make_pose(Rotation.from_rotvec(k * theta).as_matrix(), np.zeros(3))
    axis, ang = axis_angle_difference(Ta, Tb)
    assert ang == pytest.approx(theta, abs=1e-7)
    if theta > 1e-6:
        np.testing.assert_allclose(axis, k, atol=1e-6)


def test_random_rotation_is_a_rotation_and_uses_the_generator():
    R = random_rotation(np.random.default_rng(1), size=200)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(random_rotation(np.random.default_rng(1), size=200), R)
    # roughly uniform: the mean of a Haar-random rotation matrix is 0
    assert np.abs(R.mean(axis=0)).max() < 0.15
    assert random_rotation(np.random.default_rng(2)).shape == (3, 3)


@given(eye=vec3, target=vec3)
def test_look_at_points_z_at_the_target_optical_convention(eye, target):
    assume(np.linalg.norm(target - eye) > 1e-3)
    T = look_at(eye, target)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(T[:3, 3], eye)
    z = (target - eye) / np.linalg.norm(target - eye)
    np.testing.assert_allclose(R[:, 2], z, atol=1e-9)
    # optical frame: image "down" (+y) has no upward component, image "right" (+x) is horizontal
    if abs(z[2]) < 0.99:
        assert R[2, 1] <= 1e-9
        assert abs(R[2, 0]) < 1e-9


def test_look_at_horizontal_camera_sees_up_as_minus_y():
    T = look_at([0, 0, 0], [1, 0, 0])  # looking along +X, world up = +Z
    np.testing.assert_allclose(T[:3, 0], [0, -1, 0], atol=1e-12)  # image right = world -Y
    np.testing.assert_allclose(T[:3, 1], [0, 0, -1], atol=1e-12)  # image down = world -Z


def _batch_cases(rng: np.random.Generator, n: int = 600) -> np.ndarray:
    """Rigid poses, poses perturbed across the tolerances, reflections, non-finite and huge entries."""
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=int(rng.integers(1 << 30))).as_matrix()
    T[:, :3, 3] = rng.normal(size=(n, 3))
    near = T + rng.normal(size=T.shape) * (10.0 ** rng.uniform(-10, -4, n))[:, None, None]
    flipped = T.copy()
    flipped[::2, :3, 0] *= -1
    odd = near.copy()
    odd[::7, 0, 0] = np.nan
    odd[::11, 1, 1] = np.inf
    odd[::13] *= 1e200
    return np.concatenate([T, near, flipped, odd])


@pytest.mark.parametrize("tolerances", [{}, {"atol": 1e-3, "rtol": 0.0, "row_atol": 0.0}, {"atol": 1e-5},
                                        {"atol": 1e-3, "row_atol": 1e-6}])
def test_not_rigid_single_pose_path_agrees_with_the_batch(tolerances):
    """One (4, 4) pose takes a plain-Python path (AVPP checks a pose per call); it must say what the
    vectorised test (np.isclose, det) says on the same pose, across the tolerance edges."""
    cases = _batch_cases(np.random.default_rng(3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the huge entries overflow R^T R
        batch = not_rigid(cases, **tolerances)
        single = np.array([bool(not_rigid(T, **tolerances)) for T in cases])
    assert batch.any() and not batch.all()
    np.testing.assert_array_equal(single, batch)
