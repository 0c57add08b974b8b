"""Slow and abusive clients against a real ``depthgrasp serve`` (issue 12): half-sent headers are timed
out with 408, connections beyond the cap are refused at once with 503, keep-alive and pipelining still
work, and the server keeps answering."""

from __future__ import annotations

import os
import socket
import time

import httpx
import pytest

from tests.integration.service_support import Server

HEADER_TIMEOUT_S = 1.0
MAX_CONNECTIONS = 8


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    env = {"DEPTHGRASP_API_HEADER_TIMEOUT_S": str(HEADER_TIMEOUT_S),
           "DEPTHGRASP_API_MAX_CONNECTIONS": str(MAX_CONNECTIONS),
           "DEPTHGRASP_API_MAX_IN_FLIGHT": "1",
           "DEPTHGRASP_API_LOAD_MODEL_ON_STARTUP": "false"}
    home = tmp_path_factory.mktemp("slow_home")
    srv = Server(dict(os.environ, DEPTHGRASP_HOME=str(home), **env), home / "serve.log", workers=0)
    srv.client.close()  # its idle keep-alive connection would count against the connection cap
    yield srv
    srv.stop()


def _connect(port: int) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    return s


def _read_all(s: socket.socket) -> bytes:
    """Everything until the server closes the connection (the socket's timeout bounds the wait)."""
    data = b""
    while True:
        chunk = s.recv(65536)
        if not chunk:
            return data
        data += chunk


def test_half_sent_headers_get_408_and_are_closed(server):
    socks = [_connect(server.port) for _ in range(4)]
    t0 = time.monotonic()
    for s in socks:
        s.sendall(b"POST /grasp HTTP/1.1\r\nHost: x\r\nContent-Type: multip")
    answers = [_read_all(s) for s in socks]
    elapsed = time.monotonic() - t0
    for s in socks:
        s.close()
    for a in answers:
        assert a.startswith(b"HTTP/1.1 408"), a
        assert b"request_timeout" in a
    assert elapsed < HEADER_TIMEOUT_S + 5  # closed by the server's deadline, not the test's socket timeout
    assert httpx.get(server.url + "/healthz", timeout=5).status_code == 200


def test_a_header_drip_is_cut_at_the_deadline(server):
    s = _connect(server.port)
    s.settimeout(0.2)
    t0 = time.monotonic()
    answer = b""
    try:
        for byte in b"GET /healthz HTTP/1.1\r\nHost: x\r\n" + b"X-Pad: " + b"a" * 500:
            s.sendall(bytes([byte]))  # one byte every 20 ms: each one resets no timer
            try:
                answer += s.recv(65536)
                if answer:
                    break
            except TimeoutError:
                pass
            time.sleep(0.02)
            if time.monotonic() - t0 > HEADER_TIMEOUT_S + 8:
                break
    except OSError:
        pass
    finally:
        s.close()
    assert answer.startswith(b"HTTP/1.1 408"), answer
    assert time.monotonic() - t0 < HEADER_TIMEOUT_S + 5


def test_connections_beyond_the_cap_are_refused_at_once_and_freed(server):
    idle = [_connect(server.port) for _ in range(MAX_CONNECTIONS)]
    time.sleep(0.3)
    extra = _connect(server.port)
    t0 = time.monotonic()
    answer = _read_all(extra)
    extra.close()
    assert answer.startswith(b"HTTP/1.1 503"), answer
    assert b"too_many_connections" in answer and b"retry-after: 1" in answer.lower()
    assert time.monotonic() - t0 < 2.0
    for s in idle:
        s.close()
    time.sleep(0.3)
    assert httpx.get(server.url + "/healthz", timeout=5).status_code == 200


def test_keep_alive_and_pipelined_requests_still_work(server):
    with httpx.Client(base_url=server.url, timeout=5) as client:
        for _ in range(3):
            assert client.get("/healthz").status_code == 200
            time.sleep(HEADER_TIMEOUT_S * 0.6)  # idle between requests: longer than half the header deadline
        assert client.get("/healthz").status_code == 200
    s = _connect(server.port)
    s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n"
              b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
    answer = _read_all(s)
    s.close()
    assert answer.count(b"HTTP/1.1 200") == 2, answer


def test_a_shed_upload_sees_the_503_not_a_reset_connection(server):
    slow = _connect(server.port)  # holds the only in-flight slot: headers sent, body half sent
    slow.sendall(b"POST /grasp HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
                 b"Content-Length: 100000\r\n\r\n" + b"\0" * 50_000)
    time.sleep(0.3)
    try:
        body = b"\0" * (2 * 1024 * 1024)  # larger than the socket buffers: unread, it would be reset
        for _ in range(3):
            r = httpx.post(server.url + "/grasp", files={"depth": ("d.png", body, "image/png")}, timeout=10)
            assert r.status_code == 503, r.text
            assert r.headers["retry-after"] == "1" and r.json()["error"]["code"] == "overloaded"
        assert httpx.get(server.url + "/healthz", timeout=5).status_code == 200
    finally:
        slow.close()
