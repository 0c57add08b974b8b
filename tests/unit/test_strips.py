"""Strip grasps: the approach along a face's normal, the jaws across its narrow side (a box on its edge)."""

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
    FaceGrasps,
    eligible_strips,
    face_grasps,
    pick_strip_grasp,
    strip_pose,
)
from shared.policies.ranking import FALLBACK_SEEDS, RankedPolicy, RankingConfig


@pytest.fixture(scope="module")
def panda():
    return load_hand("panda")


def _frame(tilt: float, azimuth: float, spin: float) -> np.ndarray:
    """Columns: a unit normal towards the camera (tilted ``tilt`` rad from -z) and two in-plane axes turned
    by ``spin`` rad."""
    n = -np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)])
    e1 = np.cross(n, [0.0, 1.0, 0.0]) if abs(n[1]) < 0.9 else np.cross(n, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    c, s = np.cos(spin), np.sin(spin)
    return np.stack([n, c * e1 + s * e2, -s * e1 + c * e2], axis=1)


@given(st.floats(0.0, 1.2), st.floats(0.0, 2 * np.pi), st.floats(0.0, np.pi), st.floats(0.02, 0.07),
       st.floats(1.3, 4.0), st.floats(0.0, 0.04))
@settings(max_examples=60, deadline=None)
def test_strip_pose_of_a_rectangle_closes_across_its_short_side(tilt, azimuth, spin, width, ratio, depth_m):
    frame = _frame(tilt, azimuth, spin)
    n, long_axis, short_axis = frame[:, 0], frame[:, 1], frame[:, 2]
    g = np.linspace(-0.5, 0.5, 21)
    a, b = np.meshgrid(g * width * ratio, g * width)
    centre = np.array([0.02, -0.01, 0.5])
    points = centre + a.reshape(-1, 1) * long_axis + b.reshape(-1, 1) * short_axis
    T, w = strip_pose(n, points, points, depth_m)
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
    assert np.linalg.det(T[:3, :3]) > 0.999
    assert abs(T[:3, 1] @ short_axis) > 0.9999  # the jaws close across the short side
    np.testing.assert_allclose(T[:3, 2], -n, atol=1e-9)  # the approach into the face
    assert abs(w - width) < 1e-9
    np.testing.assert_allclose(T[:3, 3], centre - depth_m * n, atol=1e-9)  # centred, depth_m behind


def _slab_view(tmp_path, dims=(0.05, 0.16, 0.2)):
    """A slab (thin along its x) seen on its 16 cm side face, that face tilted from the optical axis so that
    the thin axis leaves the image plane by 20 degrees; depth, T_cam_obj, camera and the object."""
    from shared.objects.mesh_import import import_mesh
    from shared.rendering import get_renderer

    path = tmp_path / "slab.stl"
    trimesh.creation.box(dims).export(path)
    obj = import_mesh(path, name="strip-slab")
    base = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # obj x, y, z -> cam x, -z, y
    t, u = np.deg2rad(20.0), np.deg2rad(15.0)
    Ry = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
    Rx = np.array([[1, 0, 0], [0, np.cos(u), -np.sin(u)], [0, np.sin(u), np.cos(u)]])
    T_cam_obj = make_pose(Rx @ Ry @ base, [0.01, 0.0, 0.55])
    camera = CameraIntrinsics()
    return get_renderer("pybullet", camera).render(obj, T_cam_obj), T_cam_obj, camera, obj


def test_strip_grasp_of_a_slab_on_its_side_closes_along_its_thin_axis_and_holds(tmp_path, panda):
    from shared.inference.pipeline import prepare_network_input
    from shared.policies.labels import label_candidates

    depth, T_cam_obj, camera, obj = _slab_view(tmp_path)
    prepared = prepare_network_input(depth, camera, None, True, 200)
    grasps = face_grasps(prepared.network_input, prepared.camera)
    T = pick_strip_grasp(grasps, FaceConfig())
    assert T is not None
    thin_axis, side_normal = T_cam_obj[:3, 0], T_cam_obj[:3, 1]
    assert abs(thin_axis[2]) > 0.3  # an approach along the viewing ray could not close along it
    assert np.degrees(np.arccos(min(1.0, abs(T[:3, 1] @ thin_axis)))) < 4.0
    assert np.degrees(np.arccos(min(1.0, -T[:3, 2] @ side_normal))) < 4.0
    assert abs(grasps.widths.min() - 0.05) < 0.006  # the visible width is the slab's thickness
    labels = label_candidates(obj, panda, T_cam_obj, prepared, T[None])
    assert labels["valid"][0] and labels["force_closure"][0]


def test_no_strip_grasp_when_every_face_is_wider_than_the_limit(tmp_path):
    depth, _, camera, _ = _slab_view(tmp_path, dims=(0.09, 0.16, 0.2))
    grasps = face_grasps(depth, camera)
    assert len(grasps.widths) and (grasps.widths > 0.08).all()
    assert pick_strip_grasp(grasps, FaceConfig()) is None
    assert pick_strip_grasp(grasps, FaceConfig(strip_max_width_m=1.0)) is not None
    flat_only = FaceConfig(strip_max_width_m=1.0, strip_max_spread_deg=float(grasps.spreads.min()) - 1e-6)
    assert pick_strip_grasp(grasps, flat_only) is None  # every face spreads more than that


class _RulesOutAll:
    def score(self, depth, poses):
        return np.full(len(poses), -np.inf)


def test_ranked_policy_falls_back_to_the_strip_grasp(tmp_path, panda):
    from shared.inference.pipeline import prepare_network_input

    depth, _, camera, _ = _slab_view(tmp_path)
    prepared = prepare_network_input(depth, camera, None, True, 200)
    config = RankingConfig(top_k=2, face_below=5.0, fallbacks=("strips",))
    policy = RankedPolicy(_RulesOutAll(), panda, prepared.camera, config=config)
    choice = policy.choose(prepared.network_input)
    assert choice.seed == FALLBACK_SEEDS["strips"]
    np.testing.assert_allclose(choice.T, pick_strip_grasp(face_grasps(prepared.network_input,
                                                                       prepared.camera)))


def test_a_curved_face_needs_a_narrower_strip_than_a_flat_one():
    """Three faces 65 mm wide along their strips: flat (little spread), curved (spread and a 40 mm radius),
    and spread but flat by its radius (a plate's rim). With ``strip_curved_max_width_m`` 60 mm only the
    curved one is refused; without it none is."""
    poses = np.stack([make_pose(np.eye(3), [0.0, 0.0, 0.5 + 0.01 * k]) for k in range(3)])
    grasps = FaceGrasps(poses, np.tile([0.0, 0.0, -1.0], (3, 1)), np.array([0.3, 0.5, 0.2]),
                        np.full(3, 0.03), np.array([1.0, 6.0, 5.0]), poses, np.full(3, 0.065),
                        np.array([np.inf, 0.04, 7.0]))
    plain = FaceConfig(flat_radius_m=0.5)
    assert len(eligible_strips(grasps, plain)) == 3
    curved = FaceConfig(flat_radius_m=0.5, strip_curved_max_width_m=0.06)
    kept = eligible_strips(grasps, curved)
    np.testing.assert_array_equal(kept, poses[[0, 2]])  # the most visible first: shares 0.3, 0.2

