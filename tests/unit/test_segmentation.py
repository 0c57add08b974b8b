"""Segmentation: table removal by height and nearest depth cluster, on rendered depth images."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import invert, make_pose
from shared.inference.segmentation import TableSpec, depth_clusters, segment_object
from shared.rendering.pybullet_renderer import PyBulletRenderer

CAM = CameraIntrinsics()


def _scene(elevation_deg=45.0, distance=0.5):
    """A 6 cm box standing on a table, seen by a camera pitched ``elevation_deg`` below horizontal."""
    e = math.radians(elevation_deg)
    up = np.array([0.0, -math.cos(e), -math.sin(e)])  # world up in the optical frame
    x = np.array([1.0, 0.0, 0.0])
    y = np.cross(up, x)
    R_cam_table = np.stack([x, y, up], axis=1)
    T_cam_table = make_pose(R_cam_table, np.array([0.0, 0.0, distance]) - 0.03 * up)
    box = trimesh.creation.box(extents=(0.06, 0.06, 0.06))
    T_cam_obj = T_cam_table @ make_pose(np.eye(3), [0, 0, 0.03])
    renderer = PyBulletRenderer(CAM)
    scene = renderer.render(box, T_cam_obj, T_cam_table)
    alone = renderer.render(box, T_cam_obj)
    return scene, alone, T_cam_table


def test_table_removed_by_transform():
    scene, alone, T_cam_table = _scene()
    assert (scene > 0).sum() > 3 * (alone > 0).sum()  # the table fills most of the view
    seg = segment_object(scene, CAM, TableSpec(height=0.0, T_table_cam=invert(T_cam_table)))
    obj, ref = seg > 0, alone > 0
    iou = (obj & ref).sum() / (obj | ref).sum()
    assert iou > 0.9, iou
    np.testing.assert_allclose(seg[obj & ref], scene[obj & ref])


def test_table_removed_by_camera_frame_height():
    # A level camera (elevation 0): the table top lies 3 cm below the optical centre, i.e. at height
    # -0.03 m along the camera's up axis (optical -y).
    scene, alone, T_cam_table = _scene(elevation_deg=0.0, distance=0.5)
    table_up = T_cam_table[:3, 3] @ np.array([0.0, -1.0, 0.0])
    seg = segment_object(scene, CAM, TableSpec(height=float(table_up)))
    obj, ref = seg > 0, alone > 0
    assert (obj & ref).sum() / (obj | ref).sum() > 0.9


def test_nearest_cluster_wins_over_background():
    depth = np.zeros((50, 60), np.float32)
    depth[:, :] = 1.5  # a wall behind
    depth[10:30, 10:30] = 0.45  # the object
    depth[35:37, 40:42] = 0.30  # a speck (4 pixels, 0.1 cm^2) nearer than the object
    seg = segment_object(depth, CameraIntrinsics(60, 50, 60, 60, 29.5, 24.5))
    assert np.array_equal(seg > 0, depth == 0.45)


def test_small_object_before_a_large_wall_is_kept():
    cam = CameraIntrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
    depth = np.full((480, 640), 1.2, np.float32)  # 300,000 wall pixels
    depth[200:240, 300:330] = 0.5  # 1,200 object pixels (about 4 x 3 cm)
    seg = segment_object(depth, cam)
    assert np.array_equal(seg > 0, depth == 0.5)


def test_occluding_part_stays_with_its_object_background_goes():
    depth = np.full((60, 60), 0.90, np.float32)  # a wall 45 cm behind the object
    depth[10:50, 10:40] = 0.45  # the object's body
    depth[20:40, 35:50] = 0.42  # a handle 3 cm in front of it, overlapping the body's edge
    seg = segment_object(depth, CameraIntrinsics(60, 60, 60, 60, 29.5, 29.5))
    assert np.array_equal(seg > 0, (depth > 0) & (depth < 0.5))


def test_clusters_split_at_depth_jumps_only():
    depth = np.zeros((10, 10), np.float32)
    depth[:, :5] = np.linspace(0.40, 0.41, 5)[None, :]
    depth[:, 5:] = 0.60
    count, labels = depth_clusters(depth)
    assert count == 2
    assert len(np.unique(labels[:, :5])) == 1 and len(np.unique(labels[:, 5:])) == 1


def test_single_object_image_kept_whole():
    _, alone, _ = _scene()
    seg = segment_object(alone, CAM)
    assert np.array_equal(seg > 0, alone > 0)


@pytest.mark.parametrize("table", [None, TableSpec(height=10.0)])
def test_no_object_pixels_rejected(table):
    depth = np.zeros((20, 20), np.float32)
    if table is not None:
        depth[5:10, 5:10] = 0.5
    with pytest.raises(InvalidInput, match="no valid|above the table"):
        segment_object(depth, CameraIntrinsics(20, 20, 20, 20, 9.5, 9.5), table)


def test_bad_table_transform_rejected():
    with pytest.raises(InvalidInput, match="rigid"):
        TableSpec(T_table_cam=np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(InvalidInput, match="4 x 4"):
        TableSpec(T_table_cam=np.eye(3))
    with pytest.raises(InvalidInput, match="rigid"):  # a reflection
        TableSpec(T_table_cam=np.diag([1.0, 1.0, -1.0, 1.0]))
    tilted = np.eye(4)
    tilted[:3, :3] += 4e-4  # hand-typed numbers: R^T R within 1e-3 of I passes
    assert TableSpec(T_table_cam=tilted).T_table_cam.dtype == np.float64
