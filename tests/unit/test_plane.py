"""Support-plane fit and scene segmentation on rendered tabletop scenes (object on a table, tilted camera)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.inference.plane import PlaneConfig, find_support_plane, plane_from_table, ransac_plane
from shared.inference.scene import ObjectPick, segment_scene
from shared.inference.segmentation import SegmentationConfig, TableSpec
from shared.rendering.pybullet_renderer import PyBulletRenderer
from shared.rendering.tabletop import render_tabletop

CAM = CameraIntrinsics(320, 240, 300.0, 300.0, 159.5, 119.5)


def _box(extents=(0.06, 0.04, 0.08)):
    return trimesh.creation.box(extents=extents)


@pytest.mark.parametrize("tilt", [0.0, 35.0, 70.0])
def test_plane_found_and_object_kept_at_any_tilt(tilt):
    scene = render_tabletop(_box(), PyBulletRenderer(CAM), tilt, np.random.default_rng(int(tilt)))
    seg = segment_scene(scene.depth, CAM)
    assert seg.plane is not None and seg.plane.source == "fitted"
    # the fitted plane is the table: its normal is the table's up axis, its offset the camera's height
    up = scene.T_cam_table[:3, 2]
    assert np.degrees(np.arccos(np.clip(seg.plane.normal @ up, -1, 1))) < 1.0
    assert seg.plane.tilt_deg() == pytest.approx(tilt, abs=1.0)
    assert seg.plane.offset == pytest.approx(scene.height_above_table(np.zeros((1, 3)))[0], abs=0.003)
    alone, kept = scene.object_depth > 0, seg.depth > 0
    assert (kept & ~alone).sum() == 0  # nothing of the table is kept
    assert (kept & alone).sum() >= 0.8 * alone.sum()  # the object is, less a band at its foot
    assert seg.warnings == []


def test_object_only_image_has_no_support_plane():
    """A rendered object alone (training-style): its faces are neither large nor at the border."""
    T = np.eye(4)
    T[:3, 3] = (0.0, 0.0, 0.42)
    depth = PyBulletRenderer(CameraIntrinsics()).render(_box((0.12, 0.1, 0.05)), T)
    assert find_support_plane(depth, CameraIntrinsics()) is None
    seg = segment_scene(depth, CameraIntrinsics())
    assert seg.plane is None and seg.pixels == int((depth > 0).sum())


def test_ransac_is_reproducible_with_a_generator():
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-1, 1, (500, 2)), 0.5 + 0.001 * rng.standard_normal(500)]
    a = ransac_plane(pts, np.random.default_rng(3))
    b = ransac_plane(pts, np.random.default_rng(3))
    np.testing.assert_array_equal(a[0], b[0])
    assert abs(a[0] @ [0, 0, -1]) > 0.999 and a[1] == pytest.approx(0.5, abs=0.002)


def test_known_table_skips_the_fit():
    scene = render_tabletop(_box(), PyBulletRenderer(CAM), 45.0, np.random.default_rng(1))
    table = TableSpec(height=0.0, T_table_cam=scene.T_table_cam)
    seg = segment_scene(scene.depth, CAM, table, plane_config=PlaneConfig(enabled=False))
    assert seg.plane is not None and seg.plane.source == "request"
    np.testing.assert_allclose(seg.plane.normal, plane_from_table(scene.T_table_cam, 0.0).normal)
    assert (seg.depth > 0).sum() >= 0.8 * (scene.object_depth > 0).sum()


def _two_boxes_scene():
    """Two boxes on the table, one left and one right of the image centre."""
    from shared.geometry.pose import invert, make_pose
    from shared.rendering.tabletop import camera_pose

    T_world_cam = camera_pose(np.array([0.0, 0.0, 0.03]), 0.6, 40.0)
    T_cam_world = invert(T_world_cam)
    scene = trimesh.util.concatenate([_box().apply_translation((0, -0.12, 0.04)),
                                      _box().apply_translation((0, 0.12, 0.04))])
    depth = PyBulletRenderer(CAM).render(scene, T_cam_world @ make_pose(np.eye(3), [0, 0, 0]), T_cam_world)
    return depth


def test_roi_and_seed_pixel_pick_the_object():
    depth = _two_boxes_scene()
    left = segment_scene(depth, CAM, pick=ObjectPick(roi=(0, 0, 160, 240)))
    right = segment_scene(depth, CAM, pick=ObjectPick(roi=(160, 0, 320, 240)))
    assert np.nonzero(left.depth)[1].mean() < 160 < np.nonzero(right.depth)[1].mean()
    v, u = np.argwhere(right.depth > 0)[0]
    seeded = segment_scene(depth, CAM, pick=ObjectPick(seed_pixel=(int(u), int(v))))
    np.testing.assert_array_equal(seeded.depth > 0, right.depth > 0)
    with pytest.raises(InvalidInput, match="roi"):
        ObjectPick(roi=(10, 10, 5, 20)).check(320, 240)


def test_unsegmentable_images_are_refused():
    # a wavy surface filling the image: no plane to remove, one depth cluster everywhere, no table given
    h, w = 60, 80
    cam = CameraIntrinsics(w, h, 70, 70, 39.5, 29.5)
    v, u = np.mgrid[:h, :w]
    depth = (0.5 + 0.05 * np.sin(u / 8) * np.cos(v / 8)).astype(np.float32)
    with pytest.raises(InvalidInput, match="could not isolate"):
        segment_scene(depth, cam)
    # the same with segmentation off keeps every pixel (the user's choice)
    assert segment_scene(depth, cam, config=SegmentationConfig(cluster=False)).pixels == h * w


def test_borderline_cluster_warns():
    h, w = 60, 80
    cam = CameraIntrinsics(w, h, 70, 70, 39.5, 29.5)
    depth = np.zeros((h, w), np.float32)
    depth[0:30, 10:60] = 0.5  # touches the top border, 31 % of the image
    seg = segment_scene(depth, cam)
    assert any("border" in m for m in seg.warnings) and any("covers" in m for m in seg.warnings)


def test_plane_removal_survives_depth_noise():
    """Kinect-like axial noise, 1 mm quantisation and dropout: the table still goes, the object stays."""
    from shared.rendering.noise import NoiseConfig, apply_noise

    rng = np.random.default_rng(4)
    scene = render_tabletop(_box(), PyBulletRenderer(CAM), 50.0, rng)
    noisy = apply_noise(scene.depth, NoiseConfig(axial=True, quantization=0.001, dropout=0.02,
                                                 edge_dropout=0.3), rng)
    seg = segment_scene(noisy, CAM)
    assert seg.plane is not None and seg.plane.tilt_deg() == pytest.approx(50.0, abs=1.0)
    alone, kept = scene.object_depth > 0, seg.depth > 0
    assert (kept & alone).sum() / (kept | alone).sum() > 0.8
