"""Resampling any camera to the network's 200 x 200 training camera, checked against direct renders."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import invert, make_pose, random_rotation, transform_points
from shared.inference.resample import resample_to_network, rotation_onto, warp_depth
from shared.rendering.pybullet_renderer import PyBulletRenderer

TRAIN = CameraIntrinsics()
KINECT = CameraIntrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)


def _object():
    return trimesh.creation.capsule(height=0.08, radius=0.03)


@pytest.mark.parametrize("camera", [KINECT, CameraIntrinsics(320, 240, 300.0, 310.0, 150.0, 125.0)])
def test_resampled_view_matches_a_render_of_the_virtual_camera(camera):
    rng = np.random.default_rng(3)
    T_cam_obj = make_pose(random_rotation(rng), [0.12, -0.06, 0.55])  # off-centre
    depth = PyBulletRenderer(camera).render(_object(), T_cam_obj)
    res = resample_to_network(depth, camera)
    assert res.depth.shape == (200, 200) and not res.identity
    # the virtual camera looks at the object: render it directly with the training intrinsics
    expected = PyBulletRenderer(TRAIN).render(_object(), invert(res.T_cam_V) @ T_cam_obj)
    a, b = res.depth > 0, expected > 0
    assert (a & b).sum() / (a | b).sum() > 0.9
    assert np.median(np.abs(res.depth[a & b] - expected[a & b])) < 1e-3
    # and the object is centred in the network's view
    v, u = np.nonzero(a)
    assert abs(u.mean() - 99.5) < 12 and abs(v.mean() - 99.5) < 12


def test_training_camera_passes_through_unchanged():
    depth = PyBulletRenderer(TRAIN).render(_object(), make_pose(np.eye(3), [0.02, 0.0, 0.42]))
    res = resample_to_network(depth, TRAIN)
    assert res.identity
    np.testing.assert_array_equal(res.depth, depth)
    np.testing.assert_array_equal(res.R_cam_V, np.eye(3))


@settings(max_examples=30, deadline=None)
@given(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.integers(0, 999))
def test_grasp_maps_back_by_the_virtual_rotation(dx, dy, seed):
    """A pose known in the camera frame, expressed in V, maps back exactly (round trip)."""
    R = rotation_onto([dx, dy, 1.0])
    d = np.array([dx, dy, 1.0])
    np.testing.assert_allclose(R @ [0, 0, 1], d / np.linalg.norm(d), atol=1e-12)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    rng = np.random.default_rng(seed)
    T_cam_g = make_pose(random_rotation(rng), rng.uniform(-0.2, 0.2, 3) + [0, 0, 0.5])
    T_cam_V = make_pose(R, np.zeros(3))
    T_V_g = invert(T_cam_V) @ T_cam_g
    np.testing.assert_allclose(T_cam_V @ T_V_g, T_cam_g, atol=1e-12)


def test_warp_points_lie_on_the_source_surface():
    """Every valid virtual pixel, back-projected and rotated into C, is a point of the source image."""
    T_cam_obj = make_pose(np.eye(3), [-0.1, 0.05, 0.6])
    depth = PyBulletRenderer(KINECT).render(_object(), T_cam_obj)
    res = resample_to_network(depth, KINECT)
    pts_V = TRAIN.backproject(res.depth)
    pts_C = transform_points(res.T_cam_V, pts_V)
    uv = np.rint(KINECT.project(pts_C)).astype(int)
    z_src = depth[uv[:, 1], uv[:, 0]]
    assert np.all(z_src > 0)
    assert np.max(np.abs(z_src - pts_C[:, 2])) < 2e-3


def test_never_mode_keeps_orientation():
    depth = np.full((480, 640), 0.5, np.float32)
    out = warp_depth(depth, KINECT, TRAIN, np.eye(3))
    assert out.shape == (200, 200)
    np.testing.assert_allclose(out[out > 0], 0.5, atol=1e-6)
    res = resample_to_network(depth, KINECT, mode="never")
    assert np.array_equal(res.R_cam_V, np.eye(3))


def test_object_outside_the_view_and_empty_rejected():
    with pytest.raises(InvalidInput, match="no valid"):
        resample_to_network(np.zeros((480, 640), np.float32), KINECT)
    with pytest.raises(InvalidInput):
        resample_to_network(np.zeros((10, 10), np.float32), KINECT)
