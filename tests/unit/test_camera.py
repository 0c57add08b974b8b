"""Pinhole camera (shared/geometry/camera.py): defaults, back-projection / projection, scaling, cropping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics


@st.composite
def cameras(draw):
    width = draw(st.integers(8, 320))
    height = draw(st.integers(8, 240))
    fx = draw(st.floats(20.0, 800.0))
    fy = draw(st.floats(20.0, 800.0))
    cx = draw(st.floats(-0.5, width - 0.5))
    cy = draw(st.floats(-0.5, height - 0.5))
    return CameraIntrinsics(width, height, fx, fy, cx, cy)


seeds = st.integers(0, 2**32 - 1)


def test_default_camera_is_200x200_with_45_degree_vertical_fov():
    cam = CameraIntrinsics()
    assert (cam.width, cam.height) == (200, 200)
    assert math.degrees(cam.vfov) == pytest.approx(45.0)
    assert cam.fx == cam.fy == pytest.approx(100 / math.tan(math.radians(22.5)))
    assert (cam.cx, cam.cy) == (99.5, 99.5)
    assert CameraIntrinsics.from_fov(200, 200, 45.0) == cam
    np.testing.assert_allclose(cam.K, [[cam.fx, 0, 99.5], [0, cam.fy, 99.5], [0, 0, 1]])
    assert CameraIntrinsics.from_K(200, 200, cam.K.ravel().tolist()) == cam
    assert CameraIntrinsics(**cam.to_dict()) == cam


def test_optical_frame_axes():
    """x right (growing u), y down (growing v), z forward."""
    cam = CameraIntrinsics()
    uv = cam.project(np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.0, 0.1, 1.0]]))
    np.testing.assert_allclose(uv[0], [cam.cx, cam.cy])
    assert uv[1, 0] > cam.cx and uv[1, 1] == pytest.approx(cam.cy)
    assert uv[2, 1] > cam.cy and uv[2, 0] == pytest.approx(cam.cx)
    # pixel row 0 (centre at v = 0) sees atan(cy / fy) above the axis; its top edge (v = -0.5) half the FOV
    top = cam.backproject(np.pad(np.ones((1, 1)), ((0, 199), (99, 100))))  # pixel (u=99, v=0)
    assert math.atan2(-top[0, 1], top[0, 2]) == pytest.approx(math.atan(cam.cy / cam.fy), abs=1e-12)
    assert math.atan((cam.cy + 0.5) / cam.fy) == pytest.approx(cam.vfov / 2, abs=1e-12)


@settings(max_examples=60)
@given(cam=cameras(), seed=seeds)
def test_backproject_then_project_returns_the_pixels(cam, seed):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.2, 2.0, (cam.height, cam.width)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.3] = 0.0  # invalid pixels are skipped
    depth[0, 0] = np.nan
    pts, pix = cam.backproject(depth, return_pixels=True)
    valid = np.isfinite(depth) & (depth > 0)
    assert len(pts) == valid.sum() and pts.shape == (valid.sum(), 3)
    np.testing.assert_allclose(pts[:, 2], depth[pix[:, 1], pix[:, 0]], rtol=1e-6)
    np.testing.assert_allclose(cam.project(pts), pix, atol=1e-6)
    np.testing.assert_array_equal(pts, cam.backproject(depth))


@settings(max_examples=60)
@given(cam=cameras(), seed=seeds)
def test_project_then_backproject_returns_the_points(cam, seed):
    rng = np.random.default_rng(seed)
    uv = rng.uniform(-0.5, [cam.width - 0.5, cam.height - 0.5], (50, 2))
    z = rng.uniform(0.1, 3.0, 50)
    sx, sy = (uv[:, 0] - cam.cx) / cam.fx, (uv[:, 1] - cam.cy) / cam.fy
    pts = np.stack([sx * z, sy * z, z], axis=1)
    np.testing.assert_allclose(cam.project(pts), uv, atol=1e-8)
    # pixel centres: the per-pixel ray slopes reproduce back-projection
    rx, ry = cam.pixel_rays()
    assert rx.shape == ry.shape == (cam.height, cam.width)
    depth = np.ones((cam.height, cam.width))
    back = cam.backproject(depth)
    np.testing.assert_allclose(back[:, 0], rx.ravel())
    np.testing.assert_allclose(back[:, 1], ry.ravel())


@settings(max_examples=60)
@given(cam=cameras(), factor=st.floats(0.2, 3.0), seed=seeds)
def test_scaled_intrinsics_follow_the_resized_image(cam, factor, seed):
    """A point lands on the same spot of the resized image: u' = (u + 0.5) W'/W - 0.5 (pixel centres)."""
    small = cam.scaled(factor)
    assert small.width == max(1, round(cam.width * factor)) and small.height == max(
        1, round(cam.height * factor)
    )
    sx, sy = small.width / cam.width, small.height / cam.height
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-0.3, 0.3, (20, 2)), rng.uniform(0.3, 2.0, 20)]
    uv, uv_small = cam.project(pts), small.project(pts)
    np.testing.assert_allclose(uv_small[:, 0], (uv[:, 0] + 0.5) * sx - 0.5, atol=1e-8)
    np.testing.assert_allclose(uv_small[:, 1], (uv[:, 1] + 0.5) * sy - 0.5, atol=1e-8)
    np.testing.assert_allclose(cam.scaled(1.0).K, cam.K, atol=1e-9)


def test_scaled_default_camera_to_network_sizes():
    cam = CameraIntrinsics()
    half = cam.scaled(0.5)
    assert (half.width, half.height, half.cx, half.cy) == (100, 100, 49.5, 49.5)
    assert half.vfov == pytest.approx(cam.vfov)
    odd = cam.scaled(1 / 3)  # 200 / 3 rounds to 67 pixels: scale by 67 / 200 exactly
    assert odd.width == 67 and odd.fx == pytest.approx(cam.fx * 67 / 200)
    assert odd.vfov == pytest.approx(cam.vfov)
    with pytest.raises(InvalidInput, match="scale factor"):
        cam.scaled(0.0)


@settings(max_examples=60)
@given(cam=cameras(), data=st.data())
def test_cropped_intrinsics_match_the_crop(cam, data):
    u0 = data.draw(st.integers(0, cam.width - 1))
    v0 = data.draw(st.integers(0, cam.height - 1))
    w = data.draw(st.integers(1, cam.width - u0))
    h = data.draw(st.integers(1, cam.height - v0))
    crop = cam.cropped(u0, v0, w, h)
    assert (crop.width, crop.height, crop.fx, crop.fy) == (w, h, cam.fx, cam.fy)
    depth = np.random.default_rng(u0 * 7 + v0).uniform(0.3, 1.5, (cam.height, cam.width))
    # the crop of the depth image back-projects to the same points as that window of the full image
    window = np.zeros_like(depth)
    window[v0 : v0 + h, u0 : u0 + w] = depth[v0 : v0 + h, u0 : u0 + w]
    np.testing.assert_allclose(
        crop.backproject(depth[v0 : v0 + h, u0 : u0 + w]), cam.backproject(window), atol=1e-12
    )


def test_bad_cameras_and_depth_shapes_are_clear_errors():
    with pytest.raises(InvalidInput, match="size must be positive"):
        CameraIntrinsics(0, 10)
    with pytest.raises(InvalidInput, match="fx"):
        CameraIntrinsics(10, 10, fx=-1.0)
    with pytest.raises(InvalidInput, match="cy"):
        CameraIntrinsics(10, 10, cy=float("nan"))
    for bad in (0.0, 180.0, -10.0, float("inf")):
        with pytest.raises(InvalidInput, match="field of view"):
            CameraIntrinsics.from_fov(64, 64, bad)
    with pytest.raises(InvalidInput, match="9 numbers"):
        CameraIntrinsics.from_K(64, 64, [1.0, 2.0, 3.0])
    with pytest.raises(InvalidInput, match="depth image is 20 x 10 but the camera is 200 x 200"):
        CameraIntrinsics().backproject(np.ones((10, 20)))
