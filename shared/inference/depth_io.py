"""Decoding of uploaded depth images (PNG 16-bit or float32 ``.npy``) into metres.

Accepted inputs:

* a single-channel **16-bit PNG** (colour type 0, bit depth 16) holding depth in
  ``depth_scale`` units per metre (1000 = millimetres: RealSense, Kinect, ROS
  16UC1, Open3D; 5000 = TUM RGB-D; 4000 = L515); 0 means invalid;
* a 2-D floating-point **.npy** array in metres (float32 preferred; float16/64 are
  cast); 0 means invalid, NaN / inf / negative values are rejected.

The format is taken from the file's magic bytes, not from its name. Image
dimensions are read from the header and checked against :class:`DepthLimits`
**before** any pixel data is decoded (decompression-bomb protection). Every
rejection raises :class:`shared.errors.InvalidInput` with a message that says
what was expected.
"""

from __future__ import annotations

import io
import struct
import warnings
from dataclasses import dataclass

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
NPY_MAGIC = b"\x93NUMPY"
DEFAULT_DEPTH_SCALE = 1000.0
MAX_DEPTH_M = 100.0  # anything farther is a unit mistake (millimetres sent as metres, a wrong depth_scale)
DEPTH_SCALE_RANGE = (0.01, 1e6)

_PNG_COLOUR_TYPES = {0: "greyscale", 2: "RGB", 3: "palette", 4: "greyscale+alpha", 6: "RGBA"}
_EXPECTED = (
    "a single-channel 16-bit PNG (depth_scale units per metre, 0 = invalid) or a float32 .npy in metres"
)


# The largest frame of common depth cameras: Zivid 2 1944 x 1200 (2.33 Mpx); RealSense D4xx 1280 x 720,
# Azure Kinect 1024 x 1024 and Kinect v2 512 x 424 are smaller. A request at the cap adds about 40 MiB
# to the server (bench/results/hardening.md), so the cap bounds its memory (the network sees 200 x 200).
DEFAULT_MAX_PIXELS = 2_400_000
DEFAULT_MAX_SIDE = 4096


@dataclass(frozen=True)
class DepthLimits:
    """Bounds on an uploaded depth image: ``max_pixels`` = width * height, ``max_side`` in pixels."""

    max_pixels: int = DEFAULT_MAX_PIXELS
    max_side: int = DEFAULT_MAX_SIDE


def detect_format(data: bytes, filename: str | None = None) -> str:
    """Return ``"png"`` or ``"npy"`` from the magic bytes of ``data``; InvalidInput otherwise."""
    if not data:
        raise InvalidInput(f"the depth upload is empty: expected {_EXPECTED}")
    if data.startswith(PNG_SIGNATURE):
        return "png"
    if data.startswith(NPY_MAGIC):
        return "npy"
    name = f" ({filename!r})" if filename else ""
    kind = _sniff(data)
    raise InvalidInput(f"unsupported depth file{name}{kind}: expected {_EXPECTED}")


def _sniff(data: bytes) -> str:
    if data[:3] == b"\xff\xd8\xff":
        return " is a JPEG (lossy, 8-bit)"
    if data[:4] in (b"II*\x00", b"MM\x00*"):
        return " is a TIFF"
    if data[:6] in (b"GIF87a", b"GIF89a"):
        return " is a GIF"
    if data[:2] == b"BM":
        return " is a BMP"
    if data[:4] == b"PK\x03\x04":
        return " is a zip archive (.npz?)"
    return ""


def _check_dims(width: int, height: int, limits: DepthLimits) -> None:
    if width <= 0 or height <= 0:
        raise InvalidInput(f"depth image has zero size ({width} x {height}); expected at least 1 x 1 pixels")
    if width > limits.max_side or height > limits.max_side or width * height > limits.max_pixels:
        raise InvalidInput(
            f"depth image is {width} x {height} pixels, larger than the limit of {limits.max_pixels} pixels "
            f"(at most {limits.max_side} per side)"
        )


def png_header(data: bytes) -> tuple[int, int, int, int]:
    """Parse the IHDR chunk of a PNG: returns ``(width, height, bit_depth, colour_type)``."""
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise InvalidInput("PNG is truncated or malformed: no IHDR header chunk")
    width, height, bit_depth, colour_type = struct.unpack(">IIBB", data[16:26])
    return width, height, bit_depth, colour_type


def check_upload_header(data: bytes, limits: DepthLimits = DepthLimits()) -> None:
    """Refuse (InvalidInput) an upload whose PNG or ``.npy`` header declares more pixels than ``limits``.

    Reads only the header (microseconds, no pixel is decoded), so a server can refuse a large image
    before queueing any work for it. Anything else (unknown format, truncated or malformed header, a
    non-2-D array) passes: the decoder rejects it with the precise reason.
    """
    if data.startswith(PNG_SIGNATURE) and len(data) >= 33 and data[12:16] == b"IHDR":
        width, height, _, _ = png_header(data)
    elif data.startswith(NPY_MAGIC):
        try:
            shape, _, _ = _npy_header(io.BytesIO(data))
        except Exception:  # the decoder reports the unreadable header
            return
        if len(shape) != 2:
            return
        height, width = shape
    else:
        return
    if width > 0 and height > 0:
        _check_dims(width, height, limits)


def _npy_header(buf: io.BytesIO):
    """``(shape, fortran_order, dtype)`` of the ``.npy`` in ``buf`` (positioned at its start)."""
    version = np.lib.format.read_magic(buf)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(buf)
    return np.lib.format.read_array_header_2_0(buf)


def decode_png(data: bytes, depth_scale: float = DEFAULT_DEPTH_SCALE, limits: DepthLimits = DepthLimits()):
    """16-bit single-channel PNG bytes -> depth (H, W) float32 metres (0 = invalid)."""
    width, height, bit_depth, colour_type = png_header(data)
    if colour_type != 0 or bit_depth != 16:
        kind = _PNG_COLOUR_TYPES.get(colour_type, f"colour type {colour_type}")
        raise InvalidInput(
            f"PNG is {bit_depth}-bit {kind}; expected a single-channel 16-bit greyscale depth PNG "
            f"(e.g. ROS 16UC1, depth_scale units per metre)"
        )
    _check_dims(width, height, limits)
    idat = data.find(b"IDAT")
    if b"acTL" in data[: idat if idat >= 0 else len(data)]:
        raise InvalidInput("PNG is animated (APNG, several frames); expected a single depth image")

    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            img = Image.open(io.BytesIO(data), formats=["PNG"])
            if getattr(img, "n_frames", 1) != 1:
                raise InvalidInput("PNG has several frames; expected a single depth image")
            img.load()
    except InvalidInput:
        raise
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
        raise InvalidInput(f"PNG rejected as a decompression bomb: {exc}") from None
    except Exception as exc:  # PIL raises OSError, SyntaxError, ValueError, zlib.error ... on corrupt data
        raise InvalidInput(f"PNG cannot be decoded (truncated or corrupt): {exc}") from None
    arr = np.asarray(img)
    # Pillow opens 16-bit greyscale as "I;16" (uint16) from 10.3 on, "I" (int32) before: accept both.
    if arr.dtype.kind not in "ui" or arr.ndim != 2:
        raise InvalidInput(f"PNG decoded to {arr.dtype} {arr.shape}; expected a 2-D 16-bit image")
    if arr.shape != (height, width):
        raise InvalidInput(f"PNG decoded to shape {arr.shape}, header says {height} x {width}")
    return (arr.astype(np.float32) / np.float32(depth_scale)).astype(np.float32)


def decode_npy(data: bytes, limits: DepthLimits = DepthLimits()) -> np.ndarray:
    """``.npy`` bytes holding a 2-D float array in metres -> depth (H, W) float32 metres."""
    try:
        shape, fortran, dtype = _npy_header(io.BytesIO(data))
    except Exception as exc:
        raise InvalidInput(f".npy header cannot be read: {exc}") from None
    if dtype.hasobject or dtype.kind != "f":
        raise InvalidInput(
            f".npy holds {dtype} data; expected float32 depth in metres (use a 16-bit PNG for integer depth)"
        )
    if len(shape) != 2:
        raise InvalidInput(f".npy array has shape {tuple(shape)}; expected a 2-D (height, width) depth image")
    height, width = shape
    _check_dims(width, height, limits)
    try:
        arr = np.load(io.BytesIO(data), allow_pickle=False)
    except Exception as exc:
        raise InvalidInput(f".npy cannot be decoded (truncated or corrupt): {exc}") from None
    arr = np.asarray(arr, dtype=np.float32)
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).sum())
        raise InvalidInput(
            f".npy depth has {bad} NaN or infinite values; expected finite metres with 0 = invalid"
        )
    if (arr < 0).any():
        raise InvalidInput(".npy depth has negative values; expected metres >= 0 with 0 = invalid")
    return np.ascontiguousarray(arr)


def check_depth_scale(depth_scale: float) -> float:
    """Validate ``depth_scale`` (units per metre): positive and finite."""
    try:
        value = float(depth_scale)
    except (TypeError, ValueError):
        raise InvalidInput(f"depth_scale must be a number, got {depth_scale!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise InvalidInput(
            f"depth_scale must be a positive number of units per metre (e.g. 1000), got {value}"
        )
    lo, hi = DEPTH_SCALE_RANGE
    if not lo <= value <= hi:
        raise InvalidInput(f"depth_scale {value} is outside [{lo:g}, {hi:g}] units per metre (1000 = mm)")
    return value


def decode_depth_upload(
    data: bytes,
    filename: str | None = None,
    depth_scale: float = DEFAULT_DEPTH_SCALE,
    camera: CameraIntrinsics | None = None,
    limits: DepthLimits = DepthLimits(),
) -> np.ndarray:
    """Decode an uploaded depth file into ``depth`` (H, W) float32 metres, 0 = invalid.

    ``depth_scale`` (units per metre) applies to PNGs only. With ``camera`` the image
    size must equal ``(camera.height, camera.width)``.
    """
    depth_scale = check_depth_scale(depth_scale)
    fmt = detect_format(data, filename)
    depth = decode_png(data, depth_scale, limits) if fmt == "png" else decode_npy(data, limits)
    far = float(depth.max(initial=0.0))
    if far > MAX_DEPTH_M:
        hint = "check depth_scale" if fmt == "png" else "the .npy must hold metres"
        raise InvalidInput(f"depth reaches {far:.4g} m, beyond {MAX_DEPTH_M:g} m: {hint}")
    if camera is not None and depth.shape != (camera.height, camera.width):
        raise InvalidInput(
            f"depth image is {depth.shape[1]} x {depth.shape[0]} pixels but the intrinsics are for "
            f"{camera.width} x {camera.height}"
        )
    return depth


def encode_png16(depth: np.ndarray, depth_scale: float = DEFAULT_DEPTH_SCALE) -> bytes:
    """Depth (H, W) float metres (0 = invalid) -> 16-bit PNG bytes in ``depth_scale`` units per metre.

    Values are rounded; depths beyond ``65535 / depth_scale`` metres raise InvalidInput.
    """
    from PIL import Image

    depth = np.asarray(depth, dtype=np.float64)
    scaled = np.round(np.where(np.isfinite(depth) & (depth > 0), depth, 0.0) * depth_scale)
    if scaled.max(initial=0) > 65535:
        raise InvalidInput(
            f"depth exceeds {65535 / depth_scale:.3f} m, too far for 16-bit at scale {depth_scale}"
        )
    buf = io.BytesIO()
    Image.fromarray(scaled.astype(np.uint16)).save(buf, format="PNG")
    return buf.getvalue()
