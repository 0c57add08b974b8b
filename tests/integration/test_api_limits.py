"""Request bounds of the API (issue 12): pixel cap checked from the header, requests in flight, load
shedding, /healthz outside the inference pool, body-read timeout, no filesystem paths in errors,
bounded /readyz, bounded metric labels. In-process through httpx's ASGI transport with the real app."""

from __future__ import annotations

import asyncio
import io
import socket
import threading
import time

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from services.api import create_app
from services.api.errors import redact_paths
from services.api.settings import ApiSettings
from shared.errors import InvalidInput
from shared.inference.depth_io import DepthLimits, check_upload_header, encode_png16
from tests.integration.test_api_support import intrinsics_form, png_upload, register_lite

GOOD = png_upload()
MULTIPART = {"content-type": "multipart/form-data; boundary=b"}
FORM = intrinsics_form()


@pytest.fixture(scope="module")
def registry_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("limits_registry")
    register_lite(root, seed=0)
    return root


def _settings(registry_root, **kw) -> ApiSettings:
    return ApiSettings(registry_root=str(registry_root), **kw)


def _big_png(side: int = 4096) -> bytes:
    depth = np.full((side, side), 0.6, np.float32)
    depth[side // 3: 2 * side // 3, side // 3: 2 * side // 3] = 0.5
    return encode_png16(depth)


def _npy_header_only(shape) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f4", "fortran_order": False, "shape": shape})
    return buf.getvalue()


def _inference_threads(app) -> int:
    """Threads started by ``app``'s inference executor (0 when it has none)."""
    executor = app.state.depthgrasp.executor
    return 0 if executor is None else len(executor._threads)


# ------------------------------------------------------------------------- pixel limits
def test_default_pixel_cap_is_a_depth_camera_frame():
    assert ApiSettings().max_pixels == DepthLimits().max_pixels
    assert 1920 * 1080 <= DepthLimits().max_pixels <= 2_500_000
    assert ApiSettings().max_side == DepthLimits().max_side <= 4096


def test_header_check_rejects_large_png_and_npy_without_decoding():
    limits = DepthLimits()
    with pytest.raises(InvalidInput, match="larger than the limit"):
        check_upload_header(_big_png(), limits)
    with pytest.raises(InvalidInput, match="larger than the limit"):
        check_upload_header(_npy_header_only((4096, 4096)), limits)  # header only: no pixel data at all
    check_upload_header(GOOD, limits)
    for other in (b"", b"hello", _npy_header_only((2, 3, 4)), GOOD[:20]):
        check_upload_header(other, limits)  # left to the decoder, which explains what is wrong


def test_4096_square_upload_is_refused_before_any_inference_work(registry_root):
    app = create_app(_settings(registry_root, inference_workers=1))
    with TestClient(app) as client:
        r = client.post("/grasp", files={"depth": ("d.png", _big_png(), "image/png")},
                        data={"fx": "3360", "fy": "3360", "cx": "2047.5", "cy": "2047.5"})
        assert r.status_code == 422, r.text
        assert "larger than the limit" in r.json()["error"]["message"]
        assert _inference_threads(app) == 0  # answered from the header on the event loop, no pool thread
        r = client.post("/grasp", files={"depth": ("d.png", GOOD, "image/png")}, data=FORM)
        assert r.status_code == 200, r.text
        executor = app.state.depthgrasp.executor
        assert _inference_threads(app) == 1 and executor._max_workers == 1
    assert app.state.depthgrasp.executor is None and executor._shutdown  # the lifespan shut it down


def test_pixel_cap_is_configurable(registry_root):
    with TestClient(create_app(_settings(registry_root, max_pixels=100 * 100))) as client:
        r = client.post("/grasp", files={"depth": ("d.png", GOOD, "image/png")}, data=FORM)
        assert r.status_code == 422 and "10000 pixels" in r.json()["error"]["message"], r.text


# ------------------------------------------------------------------------- in flight, shedding
def _multipart(fields: dict, depth: bytes) -> bytes:
    parts = [f'--b\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode()
             for k, v in fields.items()]
    parts.append(b'--b\r\nContent-Disposition: form-data; name="depth"; filename="d.png"\r\n'
                 b"Content-Type: image/png\r\n\r\n" + depth + b"\r\n--b--\r\n")
    return b"".join(parts)


class _SlowBody:
    """A good /grasp body sent in two halves, the second once ``release`` (an asyncio.Event) is set."""

    def __init__(self, release: asyncio.Event):
        self.release = release
        self.started = asyncio.Event()
        self.data = _multipart(FORM, GOOD)

    async def __aiter__(self):
        half = len(self.data) // 2
        yield self.data[:half]
        self.started.set()
        await self.release.wait()
        yield self.data[half:]


async def _shed_scenario(app, slow_release_after: float | None = None):
    release = asyncio.Event()
    body = _SlowBody(release)
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://api") as client:
        slow = asyncio.create_task(client.post("/grasp", content=body, headers=MULTIPART))
        await asyncio.wait_for(body.started.wait(), 10)
        shed = await client.post("/grasp", files={"depth": ("d.png", GOOD, "image/png")}, data=FORM)
        health = await client.get("/healthz")
        metrics = await client.get("/metrics")
        release.set()
        first = await slow
    return first, shed, health, metrics


def test_requests_beyond_max_in_flight_get_503_with_retry_after_and_healthz_still_answers(registry_root):
    app = create_app(_settings(registry_root, max_in_flight=1, retry_after_s=3, load_model_on_startup=False))
    first, shed, health, metrics = asyncio.run(_shed_scenario(app))
    assert shed.status_code == 503, shed.text
    assert shed.headers["retry-after"] == "3"
    assert shed.json()["error"]["code"] == "overloaded"
    assert health.status_code == 200 and health.json() == {"status": "ok"}
    assert first.status_code == 200, first.text  # the request in flight was served
    assert "depthgrasp_http_requests_shed_total 1.0" in metrics.text


def test_defaults_come_from_the_core_count():
    import os

    s = ApiSettings()
    cores = len(os.sched_getaffinity(0))
    assert s.resolved_inference_workers() == cores
    assert s.resolved_max_in_flight() == 2 * cores
    assert ApiSettings(inference_workers=3, max_in_flight=5).resolved_max_in_flight() == 5


# ------------------------------------------------------------------------- body timeout
async def _stalled_post(app, stall_s: float, drip: bool):
    async def body():
        yield b"--b\r\n"
        if drip:  # one byte every 50 ms, forever: only a total deadline stops it
            while True:
                await asyncio.sleep(0.05)
                yield b"x"
        await asyncio.sleep(stall_s)
        yield b"--b--\r\n"

    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://api") as client:
        t0 = time.perf_counter()
        r = await client.post("/grasp", content=body(), headers=MULTIPART)
        return r, time.perf_counter() - t0


@pytest.mark.parametrize("drip", [False, True], ids=["stall", "drip"])
def test_a_body_not_received_within_the_timeout_gets_408(registry_root, drip):
    app = create_app(_settings(registry_root, body_timeout_s=0.3, load_model_on_startup=False))
    r, elapsed = asyncio.run(_stalled_post(app, 5.0, drip))
    assert r.status_code == 408, r.text
    assert r.json()["error"]["code"] == "request_timeout" and "0.3 s" in r.json()["error"]["message"]
    assert r.headers["connection"] == "close"
    assert elapsed < 4.0  # the stall is 5 s (a drip never ends): the deadline, not the client, ended it


# ------------------------------------------------------------------------- errors, readiness
def test_redact_paths():
    assert redact_paths("no model 'x' in the registry at /srv/dg/home/models") == \
        "no model 'x' in the registry at <server path>"
    assert redact_paths("cannot read '/etc/passwd': denied") == "cannot read '<server path>': denied"
    for keep in ("s3://bucket/prefix", "units/metre", "bad model id 'a/b'", "POST /grasp", "1/2 m"):
        assert redact_paths(keep) == keep


def test_errors_and_readyz_name_no_filesystem_path(registry_root, tmp_path):
    with TestClient(create_app(_settings(registry_root))) as client:
        r = client.post("/grasp", files={"depth": ("d.png", GOOD, "image/png")},
                        data={**FORM, "model": "lite-nope"})
        assert r.status_code == 404
        message = r.json()["error"]["message"]
        assert "lite-nope" in message and str(registry_root) not in message and "/" not in message, message
    missing = _settings(registry_root, default_model="lite-nope", store_url=str(tmp_path / "no-store"))
    with TestClient(create_app(missing)) as client:
        r = client.get("/readyz")
        assert r.status_code == 503
        text = r.text
        assert "lite-nope" in text and str(tmp_path) not in text and str(registry_root) not in text, text


def _hung_listener():
    """A TCP listener that accepts (kernel backlog) and never answers: a hung S3 endpoint or broker."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(16)
    return s, s.getsockname()[1]


def test_readyz_against_hung_s3_and_broker_times_out_and_leaves_no_thread(registry_root, monkeypatch):
    hung, port = _hung_listener()
    monkeypatch.setenv("DEPTHGRASP_S3_ENDPOINT", f"http://127.0.0.1:{port}")
    monkeypatch.setenv("DEPTHGRASP_S3_KEY", "k")
    monkeypatch.setenv("DEPTHGRASP_S3_SECRET", "s")
    monkeypatch.setenv("AWS_EC2_METADATA_DISABLED", "true")
    settings = _settings(registry_root, store_url="s3://bucket/store", broker_url=f"redis://127.0.0.1:{port}/0",
                         readiness_timeout_s=0.5)
    try:
        with TestClient(create_app(settings)) as client:
            client.get("/readyz")  # the first check may start the loop's pooled resolver thread
            before = threading.active_count()
            for _ in range(3):
                t0 = time.perf_counter()
                r = client.get("/readyz")
                elapsed = time.perf_counter() - t0
                assert r.status_code == 503
                checks = r.json()["error"]["checks"]
                assert checks["store"].startswith("timed out"), checks
                assert checks["broker"].startswith("timed out"), checks
                assert elapsed < 2.0, elapsed  # both checks run at once, each bounded by 0.5 s
            assert threading.active_count() <= before  # no thread per check left blocked (others may end)
    finally:
        hung.close()


# ------------------------------------------------------------------------- metrics labels
def test_metric_labels_are_bounded_and_a_disconnect_is_not_a_500(registry_root):
    app = create_app(_settings(registry_root, load_model_on_startup=False))

    async def scenario():
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://api") as client:
            for i in range(20):
                await client.request(f"BREW{i}", "/grasp")

            # a client that disconnects in the middle of its upload
            messages = [{"type": "http.request", "body": b"--b\r\n", "more_body": True},
                        {"type": "http.disconnect"}]

            async def receive():
                return messages.pop(0) if messages else {"type": "http.disconnect"}

            async def send(message):
                pass

            scope = {"type": "http", "method": "POST", "path": "/grasp", "raw_path": b"/grasp",
                     "query_string": b"", "headers": [(b"content-type", b"multipart/form-data; boundary=b")],
                     "http_version": "1.1", "scheme": "http", "server": ("api", 80), "client": ("c", 1),
                     "root_path": "", "asgi": {"version": "3.0"}}
            await app(scope, receive, send)
            return (await client.get("/metrics")).text

    text = asyncio.run(scenario())
    assert "BREW" not in text
    assert 'method="other"' in text
    assert 'status="500"' not in text
    assert 'status="499"' in text


# ------------------------------------------------------------------------- hostile request text
@pytest.mark.parametrize("field", ["table_transform", "K", "roi", "seed_pixel"])
def test_deeply_nested_lists_in_text_fields_are_422_not_500(registry_root, field):
    nested = "[" * 400 + "1" + "]" * 400
    data = {"K": nested} if field == "K" else {**FORM, field: nested}
    with TestClient(create_app(_settings(registry_root))) as client:
        r = client.post("/grasp", files={"depth": ("d.png", GOOD, "image/png")}, data=data)
    assert r.status_code == 422, r.text
    assert field in r.json()["error"]["message"], r.text


@pytest.mark.parametrize("text", ["[" * 5000, "{" * 5000, "a: " * 2000 + "1", "- " * 3000 + "1"],
                         ids=["json-list", "json-object", "yaml-maps", "yaml-seq"])
def test_deeply_nested_camera_files_are_422_not_500(registry_root, text):
    with TestClient(create_app(_settings(registry_root))) as client:
        r = client.post("/grasp", files={"depth": ("d.png", GOOD, "image/png"),
                                         "camera": ("camera.yaml", text.encode(), "text/yaml")})
    assert r.status_code == 422, r.text


def test_retry_after_spreads_a_crowd_and_stays_short_for_one_client():
    from services.api.middleware import RetryAfter

    advice = RetryAfter(min_s=1, max_s=30, max_in_flight=4)
    assert advice.advise(0.0) == 1  # nothing admitted has finished yet: the shortest advice
    advice.observe(0.5)
    assert advice.advise(0.1) == 1  # two clients shed: they come back within the capacity
    crowd = [advice.advise(0.2 + i * 1e-3) for i in range(94)]
    assert crowd[-1] == 12  # 96 waiting x 0.5 s / 4 in flight
    assert RetryAfter(1, 5, 4).advise(0.0) == 1
    capped = RetryAfter(1, 5, 4)
    capped.observe(10.0)
    assert max(capped.advise(i * 1e-3) for i in range(100)) == 5
    later = advice.advise(100.0)  # the crowd is gone: back to the shortest advice
    assert later == 1
