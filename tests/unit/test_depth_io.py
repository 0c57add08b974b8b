"""Decoding depth uploads: 16-bit PNG and float32 .npy, and every rejection path."""

from __future__ import annotations

import io
import struct
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.inference.depth_io import DepthLimits, decode_depth_upload, encode_png16
from shared.inference.intrinsics import intrinsics_for_image, parse_numbers


def png_bytes(arr: np.ndarray, mode: str | None = None) -> bytes:
    buf = io.BytesIO()
    (Image.fromarray(arr, mode) if mode else Image.fromarray(arr)).save(buf, format="PNG")
    return buf.getvalue()


def npy_bytes(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def fake_png_header(width: int, height: int, bit_depth: int = 16, colour: int = 0) -> bytes:
    """A PNG signature and IHDR chunk only (no pixel data), as a bomb's header looks."""
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, colour, 0, 0, 0)
    chunk = struct.pack(">I", 13) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    return b"\x89PNG\r\n\x1a\n" + chunk


def test_png16_millimetres_round_trip():
    mm = np.array([[0, 420, 1000], [65535, 1, 300]], dtype=np.uint16)
    depth = decode_depth_upload(png_bytes(mm), "d.png")
    assert depth.dtype == np.float32 and depth.shape == (2, 3)
    np.testing.assert_allclose(depth, mm / 1000.0, rtol=1e-6)
    assert depth[0, 0] == 0.0


def test_png16_tum_scale():
    raw = np.full((4, 5), 2100, dtype=np.uint16)
    depth = decode_depth_upload(png_bytes(raw), "tum.png", depth_scale=5000)
    np.testing.assert_allclose(depth, 0.42, rtol=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 30), st.integers(1, 30), st.sampled_from([1000.0, 5000.0]), st.integers(0, 999))
def test_encode_decode_png16_property(w, h, scale, seed):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.1, 65535 / scale, size=(h, w))
    depth[rng.random((h, w)) < 0.2] = 0
    out = decode_depth_upload(encode_png16(depth, scale), "x.png", depth_scale=scale)
    assert out.shape == (h, w)
    assert np.all(np.abs(out - depth) <= 0.5 / scale + 2e-7 * depth)  # rounding + float32 resolution
    assert np.array_equal(out == 0, np.round(depth * scale) == 0)


def test_npy_float32_metres():
    arr = np.array([[0.0, 0.42], [0.5, 1.25]], dtype=np.float32)
    out = decode_depth_upload(npy_bytes(arr), "d.npy")
    np.testing.assert_array_equal(out, arr)
    out64 = decode_depth_upload(npy_bytes(arr.astype(np.float64)), "d.npy")
    np.testing.assert_allclose(out64, arr)


@pytest.mark.parametrize(
    "data, needle",
    [
        (b"", "empty"),
        (b"hello world", "expected a single-channel 16-bit PNG"),
        (b"\xff\xd8\xff\xe0" + b"0" * 100, "JPEG"),
        (png_bytes(np.zeros((5, 5), np.uint8)), "8-bit"),
        (png_bytes(np.zeros((5, 5, 3), np.uint8)), "RGB"),
        (png_bytes(np.zeros((5, 5, 4), np.uint8)), "RGBA"),
        (png_bytes(np.zeros((5, 5), np.uint8), "P"), "palette"),
        (png_bytes(np.zeros((5, 5), bool)), "1-bit"),
        (png_bytes(np.full((40, 40), 500, np.uint16))[:60], "truncated"),
        (fake_png_header(0, 10), "zero size"),
        (fake_png_header(100_000, 100_000), "larger than the limit"),
        (fake_png_header(9000, 10), "larger than the limit"),
        (npy_bytes(np.array([[np.nan, 0.4]], np.float32)), "NaN"),
        (npy_bytes(np.array([[np.inf, 0.4]], np.float32)), "NaN or infinite"),
        (npy_bytes(np.array([[-0.1, 0.4]], np.float32)), "negative"),
        (npy_bytes(np.zeros((3, 3), np.uint16)), "float32"),
        (npy_bytes(np.zeros((2, 3, 3), np.float32)), "2-D"),
        (npy_bytes(np.zeros((0, 3), np.float32)), "zero size"),
        (npy_bytes(np.zeros((4, 4), np.float32))[:-10], "truncated"),
        (npy_bytes(np.array(["a"], dtype=object))[:80], "npy"),
    ],
)
def test_rejections(data, needle):
    with pytest.raises(InvalidInput) as err:
        decode_depth_upload(data, "upload")
    assert needle.lower() in err.value.message.lower(), err.value.message


def test_animated_png_rejected():
    frames = [Image.fromarray(np.full((8, 8), v, np.uint16)) for v in (100, 200)]
    buf = io.BytesIO()
    try:
        frames[0].save(buf, format="PNG", save_all=True, append_images=frames[1:])
    except Exception as exc:  # pragma: no cover - Pillow build without APNG writing
        pytest.skip(f"Pillow cannot write APNG: {exc}")
    data = buf.getvalue()
    if b"acTL" not in data:
        pytest.skip("Pillow did not write an animated PNG for 16-bit frames")
    with pytest.raises(InvalidInput, match="animated|frames"):
        decode_depth_upload(data, "anim.png")


def test_bomb_rejected_before_decoding():
    # A real 16-bit PNG of 5000 x 4000 zeros compresses to a few kB: the header check must stop it.
    limits = DepthLimits(max_pixels=1_000_000, max_side=8192)
    data = png_bytes(np.zeros((4000, 5000), np.uint16))
    assert len(data) < 200_000
    with pytest.raises(InvalidInput, match="larger than the limit"):
        decode_depth_upload(data, "bomb.png", limits=limits)


def test_depth_beyond_100_m_is_a_unit_mistake():
    with pytest.raises(InvalidInput, match="check depth_scale"):
        decode_depth_upload(png_bytes(np.full((3, 3), 500, np.uint16)), "d.png", depth_scale=1.0)
    with pytest.raises(InvalidInput, match="must hold metres"):
        decode_depth_upload(npy_bytes(np.full((3, 3), 420.0, np.float32)), "d.npy")


def test_bad_depth_scale():
    data = png_bytes(np.ones((3, 3), np.uint16))
    for bad in (0, -1, float("nan"), float("inf"), 1e-300, 1e9):
        with pytest.raises(InvalidInput, match="depth_scale"):
            decode_depth_upload(data, "d.png", depth_scale=bad)


def test_size_must_match_camera():
    data = png_bytes(np.ones((48, 64), np.uint16))
    with pytest.raises(InvalidInput, match="64 x 48 pixels but the intrinsics are for 640 x 480"):
        decode_depth_upload(data, "d.png", camera=CameraIntrinsics(640, 480, 500, 500, 319.5, 239.5))


def test_intrinsics_from_fields_and_K():
    cam = intrinsics_for_image(640, 480, fx=600, fy=610, cx=320, cy=240)
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (640, 480, 600, 610, 320, 240)
    camK = intrinsics_for_image(640, 480, K="600, 0, 320, 0, 610, 240, 0, 0, 1")
    assert camK == cam
    assert intrinsics_for_image(640, 480, K=[600, 0, 320, 0, 610, 240, 0, 0, 1]) == cam
    assert intrinsics_for_image(640, 480, K="[600, 0, 320, 0, 610, 240, 0, 0, 1]") == cam


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({}, "missing"),
        ({"fx": 500, "fy": 500, "cx": 100}, "missing cy"),
        ({"fx": -500, "fy": 500, "cx": 100, "cy": 100}, "positive"),
        ({"fx": 0, "fy": 500, "cx": 100, "cy": 100}, "positive"),
        ({"fx": 1e-300, "fy": 500, "cx": 100, "cy": 100}, "outside"),
        ({"fx": 500, "fy": 1e300, "cx": 100, "cy": 100}, "outside"),
        ({"fx": 500, "fy": 500, "cx": 319.5, "cy": 239.5}, "do not match the image size"),
        ({"fx": float("nan"), "fy": 500, "cx": 100, "cy": 100}, "finite"),
        ({"K": "1 2 3"}, "9 numbers"),
        ({"K": "a b c d e f g h i"}, "9 numbers"),
        ({"K": "500 0 100 0 500 100 0 0 2"}, "[[fx, 0, cx]"),
        ({"K": "500 3 100 0 500 100 0 0 1"}, "skew"),
        ({"K": "500 0 100 0 500 100 0 0 1", "fx": 500}, "not both"),
    ],
)
def test_intrinsics_rejections(kwargs, needle):
    with pytest.raises(InvalidInput) as err:
        intrinsics_for_image(200, 200, **kwargs)
    assert needle in err.value.message, err.value.message


def test_parse_numbers_empty_is_none():
    assert parse_numbers("", 9, "K") is None
    assert parse_numbers(None, 9, "K") is None
