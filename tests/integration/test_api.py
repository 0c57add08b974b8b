"""The API in-process (TestClient): POST /grasp on real renders with a real (untrained) LiteNet, readiness,
metrics, per-request models, and the no-model state."""

from __future__ import annotations

import base64

import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.api import create_app
from services.api.schemas import GraspPublic
from services.api.settings import ApiSettings
from tests.integration.test_api_support import (
    KINECT,
    intrinsics_form,
    npy_bytes,
    png_upload,
    register_lite,
    render_depth,
)


@pytest.fixture(scope="module")
def registry_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("registry")
    register_lite(root, seed=0)
    return root


@pytest.fixture(scope="module")
def client(registry_root):
    with TestClient(create_app(ApiSettings(registry_root=str(registry_root)))) as c:
        yield c


@pytest.fixture(scope="module")
def png200():
    return png_upload()


def test_grasp_png_200(client, png200):
    r = client.post("/grasp", files={"depth": ("d.png", png200, "image/png")}, data=intrinsics_form())
    assert r.status_code == 200, r.text
    body = GraspPublic.model_validate(r.json())
    T = np.array(body.pose.matrix)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(T[:3, 3], body.pose.position)
    assert body.pose.rpy_convention == "extrinsic-xyz" and body.hand == "panda"
    assert body.avpp.method == "exact" and body.avpp.collision_free
    # the reported pose is the network's pose moved back by shift_m along its -Z
    N = np.array(body.network_pose.matrix)
    np.testing.assert_allclose(T[:3, 3], N[:3, 3] - body.avpp.shift_m * N[:3, 2], atol=1e-9)
    depth = render_depth()
    assert body.object_pixels == int((depth > 0).sum())
    assert body.z_compensation_m == pytest.approx(depth[depth > 0].mean() - 0.42, abs=1e-3)  # mm rounding
    assert {"decode", "segmentation", "resample", "zcomp", "predict", "avpp", "total"} <= set(body.timings_ms)
    assert body.visualization_png_base64 is None


def test_grasp_npy_kinect_K_iterative_visualize(client):
    depth = render_depth(KINECT)
    K = [KINECT.fx, 0, KINECT.cx, 0, KINECT.fy, KINECT.cy, 0, 0, 1]
    r = client.post(
        "/grasp", params={"visualize": "true"},
        files={"depth": ("d.npy", npy_bytes(depth), "application/octet-stream")},
        data={"K": ",".join(map(str, K)), "avpp_method": "iterative", "avpp_step": "0.002"},
    )
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["camera"]["width"] == 640 and body["avpp"]["method"] == "iterative"
    png = base64.b64decode(body["visualization_png_base64"])
    assert png.startswith(b"\x89PNG")


def test_table_height_segmentation(client):
    # a box standing on a table seen from 45 degrees above; the table is removed by its transform
    from tests.unit.test_segmentation import _scene

    scene, alone, T_cam_table = _scene(elevation_deg=45.0)
    from shared.inference.depth_io import encode_png16

    T_table_cam = np.linalg.inv(T_cam_table)
    r = client.post("/grasp", files={"depth": ("s.png", encode_png16(scene), "image/png")},
                    data={**intrinsics_form(), "table_transform": " ".join(map(str, T_table_cam.ravel()))})
    assert r.status_code == 200, r.text
    assert abs(r.json()["object_pixels"] - int((alone > 0).sum())) < 0.15 * (alone > 0).sum()


def test_per_request_model(client, registry_root, png200):
    # started as training starts a network (at a grasp by the object): a raw random output can lie behind
    # the camera, which the API refuses as physically impossible
    other = register_lite(registry_root, seed=1, label_mean=(0.0, 0.0, 0.42, 0.0, 0.0, 0.0))
    r = client.post("/grasp", files={"depth": ("d.png", png200, "image/png")},
                    data={**intrinsics_form(), "model": other})
    assert r.status_code == 200, r.text
    assert r.json()["model"] == other
    r = client.post("/grasp", files={"depth": ("d.png", png200, "image/png")},
                    data={**intrinsics_form(), "model": "lite-nope"})
    assert r.status_code == 404 and "lite-nope" in r.json()["error"]["message"]


def test_health_ready_metrics(client, png200):
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz")
    assert ready.status_code == 200 and ready.json()["checks"]["model"] == "ok"
    client.post("/grasp", files={"depth": ("d.png", png200, "image/png")}, data=intrinsics_form())
    text = client.get("/metrics").text
    assert 'depthgrasp_http_requests_total{method="POST",route="/grasp",status="200"}' in text
    assert 'depthgrasp_grasp_stage_duration_seconds_count{stage="avpp"}' in text
    assert "depthgrasp_model_loaded 1.0" in text


def test_not_ready_without_model_or_broker(tmp_path, png200):
    empty = tmp_path / "empty-registry"
    # a configured default model that does not exist (also holds once a bundled model ships)
    with TestClient(create_app(ApiSettings(registry_root=str(empty), default_model="lite-missing"))) as c:
        r = c.get("/readyz")
        assert r.status_code == 503 and "lite-missing" in r.json()["error"]["message"]
        r = c.post("/grasp", files={"depth": ("d.png", png200, "image/png")}, data=intrinsics_form())
        assert r.status_code == 503 and r.json()["error"]["code"] == "model_unavailable"
        assert c.get("/healthz").status_code == 200
    root = tmp_path / "reg"
    register_lite(root)
    settings = ApiSettings(registry_root=str(root), broker_url="redis://127.0.0.1:1/0",
                           readiness_timeout_s=1.0, store_url=str(tmp_path / "no-such-store"))
    with TestClient(create_app(settings)) as c:
        r = c.get("/readyz")
        assert r.status_code == 503
        checks = r.json()["error"]["checks"]
        assert checks["model"] == "ok" and checks["broker"] != "ok" and checks["store"] != "ok"


def test_upload_limit_default_16_mib(client):
    big = b"\x89PNG\r\n\x1a\n" + b"\0" * (16 * 1024 * 1024)
    r = client.post("/grasp", files={"depth": ("big.png", big, "image/png")}, data=intrinsics_form())
    assert r.status_code == 413 and r.json()["error"]["code"] == "payload_too_large"

    def chunks():
        for _ in range(17):
            yield b"\0" * (1024 * 1024)

    r = client.post("/grasp", content=chunks(), headers={"content-type": "multipart/form-data; boundary=x"})
    assert r.status_code == 413
    assert client.get("/healthz").status_code == 200


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    w=st.integers(1, 48),
    h=st.integers(1, 48),
    fill=st.floats(0.0, 1.0),
    near=st.floats(0.05, 3.0),
    spread=st.floats(0.0, 1.0),
    f=st.floats(1.0, 2000.0),
    cxf=st.floats(0.0, 1.0),
    cyf=st.floats(0.0, 1.0),
    seed=st.integers(0, 10_000),
    method=st.sampled_from(["exact", "iterative"]),
)
def test_odd_but_valid_images_never_500(client, w, h, fill, near, spread, f, cxf, cyf, seed, method):
    """Random 16-bit depth images of any small size and odd intrinsics: a grasp (200) or a clear 4xx."""
    rng = np.random.default_rng(seed)
    depth = near + spread * rng.random((h, w))
    depth[rng.random((h, w)) > fill] = 0
    from shared.inference.depth_io import encode_png16

    form = {"fx": str(f), "fy": str(f * 1.1), "cx": str(cxf * (w - 1)), "cy": str(cyf * (h - 1)),
            "avpp_method": method}
    r = client.post("/grasp", files={"depth": ("d.png", encode_png16(depth), "image/png")}, data=form)
    assert r.status_code in (200, 422), r.text
    if r.status_code == 422:
        assert r.json()["error"]["message"]
    else:
        assert r.json()["avpp"]["collision_free"] or method == "iterative"
