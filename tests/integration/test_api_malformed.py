"""Malformed requests against a real uvicorn process: each gets a 4xx JSON error with a clear message,
and the server keeps answering (it is checked alive after every request)."""

from __future__ import annotations

import io
import struct
import zlib

import httpx
import numpy as np
import pytest
from PIL import Image

from tests.integration.test_api_support import (
    LiveServer,
    intrinsics_form,
    npy_bytes,
    png_upload,
    register_lite,
)

MIB = 1024 * 1024


def _png(arr: np.ndarray, mode: str | None = None) -> bytes:
    buf = io.BytesIO()
    (Image.fromarray(arr, mode) if mode else Image.fromarray(arr)).save(buf, format="PNG")
    return buf.getvalue()


def _header_only_png(width: int, height: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
    crc = struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    return b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + b"IHDR" + ihdr + crc


GOOD = png_upload()
F = intrinsics_form()
PNG = "image/png"
S = (200, 200)


def _file(data: bytes, name: str = "d.png", ctype: str = PNG) -> dict:
    return {"depth": (name, data, ctype)}


def up(data: bytes, name: str = "d.png", ctype: str = PNG) -> dict:
    """A request uploading ``data`` with good intrinsics."""
    return dict(files=_file(data, name, ctype), data=F)


def npy(arr: np.ndarray) -> dict:
    return up(npy_bytes(arr), "d.npy", "application/octet-stream")


def form(**fields) -> dict:
    """The good depth image with these form fields changed."""
    return dict(files=_file(GOOD), data={**F, **fields})


def _chunked_oversize():
    for _ in range(17):
        yield b"\0" * MIB


CHUNKED = {"content-type": "multipart/form-data; boundary=b"}
NOT_RIGID = "2 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1"

# (id, request kwargs, expected status, words the message must contain)
CASES = [
    ("no-file", dict(data=F), 422, "depth"),
    ("file-as-text-field", dict(data={**F, "depth": "not a file"}), 422, "depth"),
    ("empty-file", up(b""), 422, "empty"),
    ("text-file", up(b"hello, world", "d.txt", "text/plain"), 422, "16-bit PNG"),
    ("jpeg", up(b"\xff\xd8\xff\xe0" + b"\0" * 200, "d.jpg", "image/jpeg"), 422, "JPEG"),
    ("zip-npz", up(b"PK\x03\x04" + b"\0" * 100, "d.npz"), 422, "zip"),
    ("png-8-bit", up(_png(np.full(S, 90, np.uint8))), 422, "8-bit"),
    ("png-rgb", up(_png(np.zeros((200, 200, 3), np.uint8))), 422, "RGB"),
    ("png-rgba", up(_png(np.zeros((200, 200, 4), np.uint8))), 422, "RGBA"),
    ("png-palette", up(_png(np.zeros(S, np.uint8), "P")), 422, "palette"),
    ("png-1-bit", up(_png(np.zeros(S, bool))), 422, "1-bit"),
    ("png-truncated", up(GOOD[: len(GOOD) // 2]), 422, "truncated"),
    ("png-zero-size", up(_header_only_png(0, 200)), 422, "zero size"),
    ("png-huge-header", up(_header_only_png(60000, 60000)), 422, "larger than the limit"),
    ("png-bomb-5000x4000", up(_png(np.zeros((4000, 5000), np.uint16))), 422, "larger than the limit"),
    ("png-all-zero", up(_png(np.zeros(S, np.uint16))), 422, "no valid"),
    ("npy-nan", npy(np.full(S, np.nan, np.float32)), 422, "NaN"),
    ("npy-inf", npy(np.full(S, np.inf, np.float32)), 422, "infinite"),
    ("npy-negative", npy(np.full(S, -0.4, np.float32)), 422, "negative"),
    ("npy-int16", npy(np.zeros(S, np.int16)), 422, "float32"),
    ("npy-3d", npy(np.zeros((2, 200, 200), np.float32)), 422, "2-D"),
    ("npy-truncated", up(npy_bytes(np.ones(S, np.float32))[:5000], "d.npy"), 422, "truncated"),
    ("missing-intrinsics", dict(files=_file(GOOD)), 422, "missing fx, fy, cx, cy"),
    ("missing-cy", dict(files=_file(GOOD), data={k: F[k] for k in ("fx", "fy", "cx")}), 422, "missing cy"),
    ("negative-focal", form(fx="-241.4"), 422, "positive"),
    ("zero-focal", form(fy="0"), 422, "positive"),
    ("focal-not-a-number", form(fx="abc"), 422, "fx"),
    ("focal-nan", form(fx="nan"), 422, "fx"),
    ("mismatched-intrinsics", form(cx="319.5", cy="239.5"), 422, "do not match the image size"),
    ("K-8-numbers", dict(files=_file(GOOD), data={"K": "1 0 1 0 1 1 0 0"}), 422, "9 numbers"),
    ("K-and-fx", form(K="241 0 99.5 0 241 99.5 0 0 1"), 422, "not both"),
    ("depth-scale-zero", form(depth_scale="0"), 422, "depth_scale"),
    ("depth-scale-negative", form(depth_scale="-1000"), 422, "depth_scale"),
    ("unknown-hand", form(hand="octopus"), 404, "unknown hand"),
    ("hand-path", form(hand="../../etc/passwd"), 422, "name of an installed hand"),
    ("unknown-model", form(model="lite-missing"), 404, "lite-missing"),
    ("model-with-slash", form(model="a/b"), 422, "bad model id"),
    ("table-not-rigid", form(table_transform=NOT_RIGID), 422, "rigid"),
    ("table-above-all", form(table_height="5"), 422, "above the table"),
    ("avpp-method", form(avpp_method="magic"), 422, "avpp_method"),
    ("avpp-step-zero", form(avpp_step="0"), 422, "avpp_step"),
    ("visualize-not-bool", dict(**up(GOOD), params={"visualize": "maybe"}), 422, "visualize"),
    ("json-body", dict(json={"depth": "x"}), 422, "depth"),
    ("oversize-content-length", up(b"\x89PNG\r\n\x1a\n" + b"\0" * (17 * MIB)), 413, "upload limit"),
    ("oversize-chunked", dict(content=_chunked_oversize, headers=CHUNKED), 413, "upload limit"),
]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    home = tmp_path_factory.mktemp("api_home")
    register_lite(home / "models")
    srv = LiveServer(home)
    yield srv
    srv.stop()


def test_at_least_30_cases():
    assert len(CASES) >= 30
    assert len({c[0] for c in CASES}) == len(CASES)


@pytest.mark.parametrize("name, kwargs, status, needle", CASES, ids=[c[0] for c in CASES])
def test_malformed_request(server, name, kwargs, status, needle):
    kwargs = dict(kwargs)
    if callable(kwargs.get("content")):
        kwargs["content"] = kwargs["content"]()  # a generator: sent chunked, without Content-Length
    with httpx.Client(base_url=server.url, timeout=30) as client:
        try:
            r = client.post("/grasp", **kwargs)
        except (
            httpx.RemoteProtocolError,
            httpx.WriteError,
        ) as exc:  # pragma: no cover - server cut the upload
            pytest.fail(f"{name}: no response ({exc}); server log: {server.read_log()}")
        assert r.status_code == status, f"{name}: {r.status_code} {r.text[:300]}"
        body = r.json()
        assert set(body) == {"error"} and set(body["error"]) >= {"code", "message"}, body
        assert needle.lower() in body["error"]["message"].lower(), body
    # the server keeps answering
    assert server.alive(), server.read_log()
    assert httpx.get(server.url + "/healthz", timeout=10).status_code == 200


def test_still_serving_after_the_malformed_requests(server):
    r = httpx.post(server.url + "/grasp", timeout=30, **up(GOOD))
    assert r.status_code == 200, r.text
    assert r.json()["avpp"]["collision_free"]
    metrics = httpx.get(server.url + "/metrics", timeout=10).text
    assert 'route="/grasp",status="422"' in metrics
    assert server.alive()
