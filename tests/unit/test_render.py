"""Depth rendering: exact intrinsics, metric depth, back-projection onto the posed mesh, poses, noise."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import invert, make_pose, random_rotation, transform_points
from shared.rendering import get_renderer
from shared.rendering.base import opengl_projection, zbuffer_to_depth
from shared.rendering.noise import NoiseConfig, apply_noise, edge_mask, kinect_axial_sigma
from shared.rendering.poses import PoseSamplerConfig, TableConfig, in_view, sample_object_pose, table_pose
from shared.rendering.pybullet_renderer import PyBulletRenderer, connection

CAM = CameraIntrinsics()


def _surface_distance(mesh, T_cam_obj, depth, cam=CAM):
    pts = cam.backproject(depth)
    _, dist, _ = trimesh.proximity.closest_point(mesh, transform_points(invert(T_cam_obj), pts))
    return pts, dist


@pytest.mark.parametrize("mesh", [trimesh.creation.box(extents=(0.10, 0.06, 0.04)),
                                  trimesh.creation.capsule(height=0.08, radius=0.025, count=(24, 24)),
                                  trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48)],
                         ids=["box", "capsule", "cylinder"])
def test_rendered_depth_back_projects_onto_the_posed_mesh(mesh):
    rng = np.random.default_rng(0)
    renderer = PyBulletRenderer(CAM)
    for _ in range(4):
        T = make_pose(random_rotation(rng), [rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03),
                                             rng.uniform(0.37, 0.47)])
        depth = renderer.render(mesh, T)
        assert depth.dtype == np.float32 and depth.shape == (CAM.height, CAM.width)
        pts, dist = _surface_distance(mesh, T, depth)
        assert len(pts) > 500
        assert dist.max() < 0.002, dist.max()
        assert np.median(dist) < 2e-4
        assert np.all(depth[depth > 0] > 0.3) and np.all(depth[depth > 0] < 0.6)


def _rect(u0, u1, v0, v1):
    """(H, W) bool: pixel centres strictly inside the rectangle (pixel coordinates)."""
    u = np.arange(CAM.width)[None, :]
    v = np.arange(CAM.height)[:, None]
    return (u > u0) & (u < u1) & (v > v0) & (v < v1)


def test_background_is_zero_and_silhouette_matches_the_camera_model():
    # a 10 cm square facing the camera: pixel centres inside its projection are covered, others are 0
    square = trimesh.creation.box(extents=(0.1, 0.1, 1e-4))
    renderer = PyBulletRenderer(CAM)
    for x in np.linspace(0.0, 0.004, 5):
        T = make_pose(np.eye(3), [x, -0.6 * x, 0.42])
        depth = renderer.render(square, T)
        z = 0.42 - 5e-5
        u0, u1 = CAM.fx * (x - 0.05) / z + CAM.cx, CAM.fx * (x + 0.05) / z + CAM.cx
        v0, v1 = CAM.fy * (-0.6 * x - 0.05) / z + CAM.cy, CAM.fy * (-0.6 * x + 0.05) / z + CAM.cy
        inside = _rect(u0 + 0.1, u1 - 0.1, v0 + 0.1, v1 - 0.1)
        outside = ~_rect(u0 - 0.1, u1 + 0.1, v0 - 0.1, v1 + 0.1)
        assert np.all(depth[inside] > 0)
        assert np.all(depth[outside] == 0)
        np.testing.assert_allclose(depth[inside], z, atol=2e-5)


def test_pybullet_and_raycast_backends_agree():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    T = make_pose(random_rotation(np.random.default_rng(5)), [0.01, -0.02, 0.4])
    cam = CameraIntrinsics.from_fov(64, 48, 45.0)
    a = get_renderer("pybullet", cam).render(mesh, T)
    b = get_renderer("raycast", cam).render(mesh, T)
    both = (a > 0) & (b > 0)
    assert both.sum() > 0.97 * max((a > 0).sum(), (b > 0).sum())
    assert np.abs(a[both] - b[both]).max() < 1e-4
    with pytest.raises(InvalidInput):
        get_renderer("povray")


def test_non_square_off_centre_intrinsics_are_honoured():
    cam = CameraIntrinsics(80, 60, 70.0, 75.0, 43.2, 27.9)
    mesh = trimesh.creation.box(extents=(0.08, 0.05, 0.05))
    T = make_pose(random_rotation(np.random.default_rng(6)), [0.02, 0.01, 0.45])
    depth = PyBulletRenderer(cam).render(mesh, T)
    _, dist = _surface_distance(mesh, T, depth, cam)
    assert len(dist) > 100 and dist.max() < 0.002


def test_one_connection_per_process_reused_and_bodies_cached():
    mesh = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    r1, r2 = PyBulletRenderer(CAM), PyBulletRenderer(CameraIntrinsics.from_fov(32, 32, 45))
    r1.render(mesh, make_pose(np.eye(3), [0, 0, 0.4]))
    conn = connection()
    n_bodies = len(conn.bodies)
    r2.render(mesh, make_pose(np.eye(3), [0, 0, 0.4]))
    assert connection() is conn and len(conn.bodies) == n_bodies
    other = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
    small = r1.render(other, make_pose(np.eye(3), [0, 0, 0.4]))
    big = r1.render(mesh, make_pose(np.eye(3), [0, 0, 0.4]))
    assert 0 < (small > 0).sum() < (big > 0).sum()  # the other body is parked out of view


def test_zbuffer_conversion_formula():
    near, far = 0.05, 5.0
    z = np.array([[0.1, 0.42, 2.0]])
    buf = (far - far * near / z) / (far - near)
    np.testing.assert_allclose(zbuffer_to_depth(buf, near, far), z, rtol=1e-6)
    assert zbuffer_to_depth(np.ones((2, 2)), near, far).sum() == 0


@given(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1), st.floats(0.2, 1.0))
@settings(max_examples=50, deadline=None)
def test_projection_matrix_maps_points_to_camera_pixels(x, y, z):
    cam = CameraIntrinsics(120, 90, 100.0, 110.0, 61.3, 40.7)
    P = opengl_projection(cam)
    clip = P @ np.array([x, -y, -z, 1.0])  # GL eye = optical with y, z negated
    ndc = clip[:3] / clip[3]
    u = (ndc[0] + 1) / 2 * cam.width - 0.5
    v = (1 - ndc[1]) / 2 * cam.height - 0.5
    np.testing.assert_allclose([u, v], cam.project(np.array([[x, y, z]]))[0], atol=1e-9)


def test_pose_sampler_keeps_object_in_view_and_in_range():
    mesh = trimesh.creation.box(extents=(0.15, 0.05, 0.03))
    hull = mesh.convex_hull.vertices
    cfg = PoseSamplerConfig()
    rng = np.random.default_rng(7)
    zs = []
    for _ in range(200):
        T = sample_object_pose(hull, np.zeros(3), CAM, cfg, rng)
        assert in_view(transform_points(T, hull), CAM, cfg.margin_px)
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
        zs.append(T[2, 3])
    zs = np.array(zs)
    assert zs.min() >= 0.37 - 1e-9 and zs.max() <= 0.47 + 1e-9 and zs.std() > 0.02
    with pytest.raises(InvalidInput, match="in view"):
        sample_object_pose(trimesh.creation.box(extents=(1, 1, 1)).vertices, np.zeros(3), CAM, cfg, rng)


def test_pose_sampler_rotations_are_uniform():
    rng = np.random.default_rng(8)
    Rs = np.stack([sample_object_pose(np.zeros((1, 3)), np.zeros(3), CAM, PoseSamplerConfig(), rng)[:3, :3]
                   for _ in range(2000)])
    # E[R] = 0 for the uniform (Haar) distribution; the z axis is uniform on the sphere
    assert np.abs(Rs.mean(axis=0)).max() < 0.06
    assert abs(np.mean(Rs[:, 2, 2] > 0) - 0.5) < 0.05


def test_table_plane_is_rendered_under_the_object():
    mesh = trimesh.creation.box(extents=(0.06, 0.06, 0.06))
    T = make_pose(np.eye(3), [0, 0, 0.42])
    T_table = table_pose(transform_points(T, mesh.vertices), TableConfig(enabled=True, elevation_deg=45))
    r = PyBulletRenderer(CAM)
    alone, with_table = r.render(mesh, T), r.render(mesh, T, T_table)
    assert (with_table > 0).sum() > (alone > 0).sum() + 1000
    up = T_table[:3, 2]
    pts = CAM.backproject(with_table)
    assert np.all(pts @ up >= T_table[:3, 3] @ up - 1e-3)  # nothing below the table


def test_noise_models():
    rng = np.random.default_rng(9)
    depth = np.zeros((60, 60), dtype=np.float32)
    depth[10:50, 10:50] = 0.6
    assert np.array_equal(apply_noise(depth, NoiseConfig(), rng), depth)  # off by default
    noisy = apply_noise(depth, NoiseConfig(axial=True), rng)
    err = (noisy - depth)[depth > 0]
    assert abs(err.std() - kinect_axial_sigma(0.6)) < 0.15 * kinect_axial_sigma(0.6)
    assert np.all(noisy[depth == 0] == 0)
    q = apply_noise(depth + 0.0004, NoiseConfig(quantization=0.001), rng)
    np.testing.assert_allclose(q[depth > 0], 0.6, atol=1e-6)
    d = apply_noise(depth, NoiseConfig(dropout=0.5), rng)
    assert 0.4 < (d[depth > 0] == 0).mean() < 0.6
    edges = edge_mask(depth, 0.01)
    assert edges.sum() == 4 * 40 - 4
    e = apply_noise(depth, NoiseConfig(edge_dropout=1.0), rng)
    assert np.all(e[edges] == 0) and np.all(e[(depth > 0) & ~edges] == 0.6)


def test_one_kinect_noise_preset_for_generation_and_training():
    from shared.generation.spec import NOISE_PRESET, spec_from_options
    from shared.rendering.noise import KINECT_NOISE, NoiseConfig
    from training.config import AugmentConfig

    assert AugmentConfig().sensor == KINECT_NOISE == NoiseConfig(**NOISE_PRESET)
    assert spec_from_options("rnd-000", 1, noise=True).noise == KINECT_NOISE
