"""Face grasps: normals of the depth image, dominant faces, and the grasp that closes across a thin box."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import make_pose
from shared.hands import load_hand
from shared.policies.faces import (
    FaceConfig,
    best_face_grasp,
    depth_normals,
    dominant_faces,
    face_grasps,
    face_radius,
    face_thickness,
    plane_normal,
)
from shared.policies.ranking import RankedPolicy, RankingConfig


@pytest.fixture(scope="module")
def panda():
    return load_hand("panda")


def _plane_depth(camera: CameraIntrinsics, normal: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Depth (H, W) m of the plane through ``point`` with unit ``normal``, seen by ``camera``."""
    v, u = np.mgrid[0:camera.height, 0:camera.width]
    rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones(u.shape)], axis=-1)
    t = (point @ normal) / (rays @ normal)
    return (t * rays[..., 2]).astype(np.float32)


@given(st.floats(0.0, 35.0), st.floats(0.0, 2 * np.pi))  # at 40 degrees the far side steps > 2 cm per 6 px
@settings(max_examples=20, deadline=None)
def test_normals_of_a_tilted_plane(tilt_deg, azimuth):
    camera = CameraIntrinsics()
    t = np.deg2rad(tilt_deg)
    normal = -np.array([np.sin(t) * np.cos(azimuth), np.sin(t) * np.sin(azimuth), np.cos(t)])  # to camera
    depth = _plane_depth(camera, normal, np.array([0.0, 0.0, 0.5]))
    X, n, ok = depth_normals(depth, camera)
    assert ok[30:170, 30:170].all()
    assert np.degrees(np.arccos(np.clip(n[ok] @ normal, -1, 1))).max() < 0.5
    z = depth[100, 100]
    expected = [(100 - camera.cx) * z / camera.fx, (100 - camera.cy) * z / camera.fy, z]
    np.testing.assert_allclose(X[100, 100], expected)


def test_dominant_faces_split_two_planes_largest_first():
    a, b = np.array([0.0, 0.6, -0.8]), np.array([0.0, -0.8, -0.6])
    rng = np.random.default_rng(0)
    normals = np.concatenate([np.tile(a, (700, 1)), np.tile(b, (300, 1))]) + rng.normal(0, 0.01, (1000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    faces = dominant_faces(normals, FaceConfig())
    assert len(faces) == 2
    assert faces[0][0] @ a > 0.999 and faces[1][0] @ b > 0.999
    assert abs(faces[0][1] - 0.7) < 0.01 and faces[0][2][:700].all()


def test_no_face_in_an_empty_image_and_none_when_too_thick():
    camera = CameraIntrinsics()
    assert best_face_grasp(np.zeros((200, 200), np.float32), camera) is None
    assert len(face_grasps(np.zeros((200, 200), np.float32), camera).poses) == 0
    # a steep roof: each face is 0.3 m deep along its own normal, far beyond the 80 mm opening
    v, u = np.mgrid[0:200, 0:200]
    depth = (0.5 + 0.004 * np.abs(u - 100)).astype(np.float32)
    assert best_face_grasp(depth, camera) is None
    assert best_face_grasp(depth, camera, FaceConfig(max_extent_m=1.0)) is not None


def _box_view(tmp_path, panda_thin_axis_tilt_deg: float, size=(0.14, 0.12, 0.04), at=(0.01, -0.01, 0.5)):
    """A box of ``size`` (m; default 14 x 12 x 4 cm) at ``at`` (m, camera frame), its thin (third) axis
    tilted about the camera's x axis from the optical axis; the object, depth, T_cam_obj and camera."""
    from shared.objects.mesh_import import import_mesh
    from shared.rendering import get_renderer

    path = tmp_path / "plate.stl"
    trimesh.creation.box(size).export(path)
    obj = import_mesh(path, name="face-plate")
    t = np.deg2rad(panda_thin_axis_tilt_deg)
    R = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    T_cam_obj = make_pose(R, at)
    camera = CameraIntrinsics()
    depth = get_renderer("pybullet", camera).render(obj, T_cam_obj)
    return obj, depth, T_cam_obj, camera


def test_face_grasp_closes_across_a_wide_thin_box_and_holds(tmp_path, panda):
    from shared.inference.pipeline import prepare_network_input
    from shared.policies.labels import label_candidates

    obj, depth, T_cam_obj, camera = _box_view(tmp_path, 25.0)
    prepared = prepare_network_input(depth, camera, None, True, 200)
    T = best_face_grasp(prepared.network_input, prepared.camera)
    assert T is not None
    thin_axis = T_cam_obj[:3, 2]  # the box's 4 cm axis in the camera frame
    assert abs(T[:3, 1] @ thin_axis) > 0.98  # jaws close along it
    assert T[2, 2] > 0.3  # the approach leans towards the viewing direction
    labels = label_candidates(obj, panda, T_cam_obj, prepared, T[None])
    assert labels["valid"][0] and labels["force_closure"][0]


def test_no_face_grasp_on_a_lumpy_ball_too_big_for_the_jaws(tmp_path):
    from shared.objects.mesh_import import import_mesh
    from shared.rendering import get_renderer

    mesh = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    d = mesh.vertices
    mesh.vertices = d * (0.045 * (1 + 0.07 * np.sin(6 * d[:, 0]) * np.sin(6 * d[:, 1] + 1.0)))[:, None]
    path = tmp_path / "lumpy.stl"
    mesh.export(path)
    obj = import_mesh(path, name="lumpy-ball")
    camera = CameraIntrinsics()
    depth = get_renderer("pybullet", camera).render(obj, make_pose(np.eye(3), [0.0, 0.0, 0.45]))
    grasps = face_grasps(depth, camera)
    assert len(grasps.poses) and (grasps.spreads > FaceConfig().curved_spread_deg).all()  # curved patches
    assert best_face_grasp(depth, camera) is None  # twice the visible half is wider than the opening


class _RulesOutAll:
    def score(self, depth, poses):
        return np.full(len(poses), -np.inf)


def test_ranked_policy_falls_back_to_the_face_grasp(tmp_path, panda):
    from shared.inference.pipeline import prepare_network_input

    _, depth, _, camera = _box_view(tmp_path, 25.0)
    x = prepare_network_input(depth, camera, None, True, 200).network_input
    cam = CameraIntrinsics()
    never = RankedPolicy(_RulesOutAll(), panda, cam, config=RankingConfig(top_k=2)).choose(x)
    assert never.seed == 0
    config = RankingConfig(top_k=2, face_below=0.0)
    fallback = RankedPolicy(_RulesOutAll(), panda, cam, config=config).choose(x)
    assert fallback.seed == -1 and not np.isfinite(fallback.score)
    np.testing.assert_array_equal(fallback.T, best_face_grasp(x, cam))


@given(st.floats(0.0015, 0.003), st.floats(1.0, 1.3))
@settings(max_examples=25, deadline=None)
def test_balanced_jaws_move_the_gcp_behind_the_face_by_half_the_scaled_extent(slope, margin):
    camera = CameraIntrinsics()
    v, u = np.mgrid[0:200, 0:200]
    depth = (0.45 + slope * np.abs(u - 100)).astype(np.float32)  # a roof: two faces deep along their normals
    plain = face_grasps(depth, camera)
    balanced = face_grasps(depth, camera, FaceConfig(balance_margin=margin))
    assert len(plain.poses) and len(balanced.poses) == len(plain.poses)
    extent = plain.extents[0]
    assert 0.5 * margin * extent > 0.03  # thick enough for the balance to move the GCP
    offset = (plain.poses[0][:3, 3] - balanced.poses[0][:3, 3]) @ plain.normals[0]
    np.testing.assert_allclose(offset, 0.5 * margin * extent - 0.03, atol=1e-9)
    assert np.array_equal(face_grasps(depth, camera, FaceConfig(balance_margin=None)).poses, plain.poses)


class _Confident:
    def score(self, depth, poses):
        return np.full(len(poses), 20.0)


def test_flat_faces_fallback_takes_a_flat_face_whatever_the_ranked_score(tmp_path, panda):
    from shared.inference.pipeline import prepare_network_input

    _, depth, _, camera = _box_view(tmp_path, 25.0)
    x = prepare_network_input(depth, camera, None, True, 200).network_input
    cam = CameraIntrinsics()
    config = RankingConfig(top_k=2, face_below=5.0, fallbacks=("flat_faces", "faces"), flat_face_below=1e9)
    flat = RankedPolicy(_Confident(), panda, cam, config=config).choose(x)
    assert flat.seed == -4 and flat.score == 20.0
    np.testing.assert_array_equal(flat.T, best_face_grasp(x, cam))
    kept = RankedPolicy(_Confident(), panda, cam, config=RankingConfig(top_k=2, face_below=5.0)).choose(x)
    assert kept.seed == 0
    # a rounded surface has no flat face: the ranked choice stays
    v, u = np.mgrid[0:200, 0:200]
    r2 = ((u - 100.0) ** 2 + (v - 100.0) ** 2) / 60.0 ** 2
    dome = np.where(r2 < 1, 0.45 - 0.03 * np.sqrt(np.clip(1 - r2, 0, 1)), 0).astype(np.float32)
    assert RankedPolicy(_Confident(), panda, cam, config=config).choose(dome).seed == 0
    assert best_face_grasp(dome, cam, FaceConfig(max_spread_deg=2.0)) is None


@given(st.floats(0.0, 0.05), st.floats(0.005, 0.03))
@settings(max_examples=25, deadline=None)
def test_thin_inward_puts_the_gcp_half_the_estimated_thickness_behind_the_face(extent, floor):
    camera = CameraIntrinsics()
    v, u = np.mgrid[0:200, 0:200]
    depth = (0.45 + extent / 100.0 * np.abs(u - 100)).astype(np.float32)  # a roof rising ``extent`` per side
    plain = face_grasps(depth, camera)
    thin = face_grasps(depth, camera, FaceConfig(thin_inward_m=floor))
    assert len(plain.poses) and len(thin.poses) == len(plain.poses)
    thickness = face_thickness(plain.extents, plain.spreads)
    for k in range(len(plain.poses)):
        inward = min(0.03, max(floor, 0.5 * thickness[k]))
        offset = (thin.poses[k][:3, 3] - plain.poses[k][:3, 3]) @ plain.normals[k]
        np.testing.assert_allclose(offset, 0.03 - inward, atol=1e-9)  # nearer the face by the difference


def test_thin_inward_face_grasp_holds_a_plate_seen_face_on(tmp_path, panda):
    from shared.inference.pipeline import prepare_network_input
    from shared.policies.labels import label_candidates

    # 12 mm: thinner than the 30 mm default inward
    obj, depth, T_cam_obj, camera = _box_view(tmp_path, 20.0, (0.12, 0.09, 0.012), (0.0, 0.0, 0.5))
    prepared = prepare_network_input(depth, camera, None, True, 200)
    x, cam = prepared.network_input, prepared.camera
    plain, thin = best_face_grasp(x, cam), best_face_grasp(x, cam, FaceConfig(thin_inward_m=0.01))
    assert plain is not None and thin is not None
    labels = label_candidates(obj, panda, T_cam_obj, prepared, np.stack([plain, thin]))
    assert not labels["force_closure"][0]  # the back jaw closes in the air behind the plate
    assert labels["valid"][1] and labels["force_closure"][1]


def test_a_low_thin_inward_floor_holds_a_plate_thinner_than_twice_the_floor(tmp_path, panda):
    """A 5 mm plate: with a 10 mm floor the GCP sits behind the plate, where the back jaw (which closes no
    further than the GCP) never reaches it; with the bundled 3 mm floor, half the estimated thickness puts it
    inside the plate and both jaws hold (ninth session: generated plates 37 -> 56 % FC for the face grasp)."""
    from shared.inference.pipeline import prepare_network_input
    from shared.policies.labels import label_candidates

    obj, depth, T_cam_obj, camera = _box_view(tmp_path, 25.0, (0.12, 0.09, 0.005), (0.0, 0.0, 0.5))
    prepared = prepare_network_input(depth, camera, None, True, 200)
    x, cam = prepared.network_input, prepared.camera
    poses = [best_face_grasp(x, cam, FaceConfig(thin_inward_m=floor)) for floor in (0.01, 0.003)]
    assert poses[0] is not None and poses[1] is not None
    labels = label_candidates(obj, panda, T_cam_obj, prepared, np.stack(poses))
    assert not labels["force_closure"][0]
    assert labels["valid"][1] and labels["force_closure"][1]


@given(st.floats(0.0, np.pi), st.floats(0.0, 2 * np.pi), st.integers(0, 2**31 - 1))
@settings(max_examples=30, deadline=None)
def test_plane_normal_of_noisy_points_on_a_plane(polar, azimuth, seed):
    rng = np.random.default_rng(seed)
    normal = np.array([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)])
    e1 = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    uv = rng.uniform(-0.05, 0.05, (300, 2))
    points = uv[:, :1] * e1 + uv[:, 1:] * e2 + rng.normal(0.0, 1e-4, (300, 1)) * normal + [0.0, 0.0, 0.5]
    towards = normal + rng.normal(0.0, 0.2, 3)  # a rough guess on the normal's side
    towards /= np.linalg.norm(towards)
    if towards @ normal <= 0.1:
        towards = normal
    fitted = plane_normal(points, towards)
    assert np.degrees(np.arccos(np.clip(fitted @ normal, -1.0, 1.0))) < 1.0  # the side of ``towards``
    line = np.linspace(0.0, 0.1, 50)[:, None] * e1 + rng.normal(0.0, 1e-5, (50, 3))
    np.testing.assert_array_equal(plane_normal(line, towards), towards)  # no plane: the guess
    np.testing.assert_array_equal(plane_normal(points[:2], towards), towards)


def test_plane_normal_keeps_the_mean_normal_for_parallel_facets_at_two_depths():
    """Two parallel facets 20 mm apart side by side (one normal cluster of a stepped object): their common
    least-squares plane is tilted 20 degrees; with ``max_rms_m`` the fit is refused and the guess stays."""
    x, y = np.meshgrid(np.linspace(-0.04, 0.04, 40), np.linspace(-0.02, 0.02, 20))
    points = np.stack([x.ravel(), y.ravel(), np.where(x.ravel() > 0, 0.52, 0.50)], axis=1)
    towards = np.array([0.0, 0.0, -1.0])
    tilted = plane_normal(points, towards)
    assert np.degrees(np.arccos(tilted @ towards)) > 10.0
    np.testing.assert_array_equal(plane_normal(points, towards, max_rms_m=0.0005), towards)
    flat = points.copy()
    flat[:, 2] = 0.5
    np.testing.assert_allclose(plane_normal(flat, towards, max_rms_m=0.0005), towards, atol=1e-9)


def test_plane_fit_holds_a_plate_whose_rim_tilts_the_mean_normal(tmp_path, panda):
    """A 10 mm plate tilted 70 degrees from the camera: the rim pixels tilt the mean of the face's pixel
    normals 14 degrees off the plate (and its visible extent along it to 21 mm), so the face grasp closes
    askew and slips; the normal of the plane fitted to the face's points is the plate's, and the grasp holds
    (tenth session)."""
    from shared.inference.pipeline import prepare_network_input
    from shared.policies.labels import label_candidates

    obj, depth, T_cam_obj, camera = _box_view(tmp_path, 70.0, (0.12, 0.09, 0.01), (0.0, 0.0, 0.5))
    R = T_cam_obj[:3, :3]
    plate = R[:, 2] if R[2, 2] < 0 else -R[:, 2]  # the plate's normal, towards the camera
    angles = [np.degrees(np.arccos(np.clip(face_grasps(depth, camera, FaceConfig(plane_fit=fit)).normals[0]
                                           @ plate, -1.0, 1.0))) for fit in (False, True)]
    assert angles[0] > 8.0 and angles[1] < 1.0
    prepared = prepare_network_input(depth, camera, None, True, 200)
    x, cam = prepared.network_input, prepared.camera
    poses = [best_face_grasp(x, cam, FaceConfig(thin_inward_m=0.003, plane_fit=fit)) for fit in (False, True)]
    assert poses[0] is not None and poses[1] is not None
    labels = label_candidates(obj, panda, T_cam_obj, prepared, np.stack(poses))
    assert not labels["force_closure"][0]
    assert labels["valid"][1] and labels["force_closure"][1]


@given(st.floats(0.01, 0.2), st.floats(0.0, np.pi), st.floats(0.0, np.pi), st.integers(0, 2**31 - 1))
@settings(max_examples=30, deadline=None)
def test_face_radius_of_a_cylinder_patch_is_its_radius_and_of_a_plane_huge(radius, polar, spin, seed):
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-np.deg2rad(12.0), np.deg2rad(12.0), 400)  # a face: normals within 12 degrees
    along = rng.uniform(-0.04, 0.04, 400)
    local = np.stack([radius * np.sin(theta), along, radius * (np.cos(theta) - 1.0)], axis=1)  # normal +z
    c, s_ = np.cos(polar), np.sin(polar)
    spin_R = np.array([[np.cos(spin), -np.sin(spin), 0], [np.sin(spin), np.cos(spin), 0], [0, 0, 1]])
    R = np.array([[1, 0, 0], [0, c, -s_], [0, s_, c]]) @ spin_R
    points = local @ R.T + [0.0, 0.0, 0.5]
    normal = R @ [0.0, 0.0, 1.0]
    assert face_radius(points, normal) == pytest.approx(radius, rel=0.05)
    flat = np.stack([rng.uniform(-0.02, 0.02, 400), along, rng.normal(0.0, 1e-5, 400)], axis=1)
    assert face_radius(flat @ R.T, normal) > 5.0  # 10 um of noise on a 40 x 80 mm plane


def test_a_flat_radius_keeps_a_plate_with_spread_normals_flat(tmp_path):
    """A 6 mm plate at 60 degrees: its rim pixels spread the face's normals past ``curved_spread_deg``, so it
    counts as curved and its thickness doubles; its points' radius of curvature is metres, so with
    ``flat_radius_m`` it stays flat and the thickness is its visible extent (tenth session)."""
    _, depth, _, camera = _box_view(tmp_path, 60.0, (0.12, 0.09, 0.006), (0.0, 0.0, 0.5))
    plain = face_grasps(depth, camera, FaceConfig(plane_fit=True))
    flat = face_grasps(depth, camera, FaceConfig(plane_fit=True, flat_radius_m=0.5))
    assert plain.spreads[0] > FaceConfig().curved_spread_deg and np.isinf(plain.radii).all()
    assert flat.radii[0] > 0.5
    assert face_thickness(plain.extents, plain.spreads)[0] == pytest.approx(2 * plain.extents[0])
    config = FaceConfig(flat_radius_m=0.5)
    assert face_thickness(flat.extents, flat.spreads, config, flat.radii)[0] == pytest.approx(flat.extents[0])
    assert flat.extents[0] == pytest.approx(0.006, abs=0.002)


def test_on_face_centres_the_jaws_on_the_face_not_off_a_bent_object():
    camera = CameraIntrinsics()
    v, u = np.mgrid[0:200, 0:200]
    r = np.hypot(u - 100.0, v - 100.0)
    ring = (r > 40) & (r < 52) & (u > 96)  # a flat "C" seen face-on: its centroid lies in the gap
    depth = np.where(ring, 0.45, 0.0).astype(np.float32)
    plain = face_grasps(depth, camera, FaceConfig(reach_m=1.0))  # no move along the approach
    centred = face_grasps(depth, camera, FaceConfig(reach_m=1.0, on_face=True))

    def on_object(T):
        p = T[:3, 3] + 0.03 * T[:3, 1]  # back on the face plane, along the closing axis (towards the camera)
        col, row = camera.fx * p[0] / p[2] + camera.cx, camera.fy * p[1] / p[2] + camera.cy
        return bool(ring[int(round(row)), int(round(col))])

    assert len(plain.poses) and not on_object(plain.poses[0])
    assert on_object(centred.poses[0])
    np.testing.assert_allclose(centred.poses[0][:3, :3], plain.poses[0][:3, :3])  # the same axes
